//! Reduction of long series for drawing only (never for metrics): min/max and max-envelope
//! buckets, time windows, and the thinning of tool0 paths.

/// Min/max reduction of `(t, y)` to at most `2 * buckets` points, in time order.
pub fn reduce_minmax(t: &[f64], y: &[f64], buckets: usize) -> Vec<(f64, f64)> {
    let n = t.len().min(y.len());
    if n <= 2 * buckets.max(1) {
        return (0..n).map(|k| (t[k], y[k])).collect();
    }
    let per = n.div_ceil(buckets);
    let mut out = Vec::with_capacity(2 * buckets + 2);
    let mut start = 0;
    while start < n {
        let end = (start + per).min(n);
        let (mut kmin, mut kmax) = (start, start);
        for k in start..end {
            if y[k] < y[kmin] {
                kmin = k;
            }
            if y[k] > y[kmax] {
                kmax = k;
            }
        }
        let (a, b) = if kmin <= kmax { (kmin, kmax) } else { (kmax, kmin) };
        out.push((t[a], y[a]));
        if b != a {
            out.push((t[b], y[b]));
        }
        start = end;
    }
    out
}

/// Max-envelope reduction (for |e| on a log axis): one point per bucket, its maximum.
pub(super) fn reduce_max(t: &[f64], y: &[f64], buckets: usize) -> Vec<(f64, f64)> {
    let n = t.len().min(y.len());
    if n <= 2 * buckets.max(1) {
        return (0..n).map(|k| (t[k], y[k])).collect();
    }
    let per = n.div_ceil(2 * buckets);
    (0..n)
        .step_by(per)
        .map(|s| {
            let e = (s + per).min(n);
            let k = (s..e).max_by(|&a, &b| y[a].total_cmp(&y[b])).unwrap_or(s);
            (t[k], y[k])
        })
        .collect()
}

/// Indices of the samples with `t` in `window` (all when `None`).
pub(super) fn window_range(t: &[f64], window: Option<(f64, f64)>) -> std::ops::Range<usize> {
    match window {
        None => 0..t.len(),
        Some((a, b)) => t.partition_point(|&x| x < a)..t.partition_point(|&x| x <= b),
    }
}
pub(super) fn reduce_path(p: &[[f64; 3]], max_points: usize) -> Vec<[f64; 3]> {
    let step = p.len().div_ceil(max_points.max(1)).max(1);
    let mut v: Vec<[f64; 3]> = p.iter().step_by(step).copied().collect();
    if let (Some(last), Some(end)) = (v.last(), p.last()) {
        if last != end {
            v.push(*end);
        }
    }
    v
}
