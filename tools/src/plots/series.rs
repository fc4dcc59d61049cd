//! Time-series figures: the per-joint grid (e, |e|, tau, s), and panels of ||W||_F and the
//! tool0 error.

use super::*;

/// One subplot per joint (3 rows x 2 columns) of `signal` for every series, over `window`.
pub(super) fn draw_joint_grid<DB: Backend>(root: &DrawingArea<DB, Shift>, title: &str, series: &[Series], signal: Signal, window: Option<(f64, f64)>) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let body = frame(root, title, &legend_of(series))?;
    let cells = body.split_evenly((3, 2));
    for (j, cell) in cells.iter().enumerate().take(NJ) {
        // Data, reduced.
        let mut lines = Vec::new();
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let (mut t0, mut t1) = (f64::INFINITY, f64::NEG_INFINITY);
        for s in series {
            let tr = s.trace;
            let r = window_range(&tr.t, window);
            let t = &tr.t[r.clone()];
            let y: Vec<f64> = r.clone().map(|k| signal.value(tr, k, j)).collect();
            if let (Some(&a), Some(&b)) = (t.first(), t.last()) {
                t0 = t0.min(a);
                t1 = t1.max(b);
            }
            let pts = if signal == Signal::AbsErrorLog {
                let ya: Vec<f64> = y.iter().map(|v| v.abs().max(LOG_FLOOR)).collect();
                reduce_max(t, &ya, BUCKETS)
            } else {
                reduce_minmax(t, &y, BUCKETS)
            };
            for &(_, v) in &pts {
                lo = lo.min(v);
                hi = hi.max(v);
            }
            lines.push((pts, s.color, s.kind));
        }
        if !t0.is_finite() {
            (t0, t1) = (0.0, 1.0);
        }
        if t1 <= t0 {
            t1 = t0 + 1.0;
        }
        let mut builder = ChartBuilder::on(cell);
        builder.caption(format!("Joint {}", j + 1), (FONT, 22)).margin(10).margin_right(30).x_label_area_size(45).y_label_area_size(95);
        if signal == Signal::AbsErrorLog {
            let (a, b) = log_range(lo, hi);
            let mut chart = builder.build_cartesian_2d(t0..t1, (a..b).log_scale())?;
            labelled(&mut chart.configure_mesh(), "t [s]", signal.y_desc(j), (17, 19), &|v| log_tick(*v)).draw()?;
            for (pts, c, k) in lines {
                line(chart.plotting_area(), &pts, c, k, 2)?;
            }
        } else {
            let (a, b) = padded_range(lo, hi);
            let span = b - a;
            let mut chart = builder.build_cartesian_2d(t0..t1, a..b)?;
            labelled(&mut chart.configure_mesh(), "t [s]", signal.y_desc(j), (17, 19), &|v| tick(*v, span)).draw()?;
            for (pts, c, k) in lines {
                line(chart.plotting_area(), &pts, c, k, 2)?;
            }
        }
    }
    Ok(())
}

/// A per-joint grid of `signal` (e, |e| log, tau or s) for several runs, optionally over a
/// time window (e.g. a zoom that shows chattering). Writes `dir/STEM.{svg,png}`.
pub fn joint_grid(dir: &Path, stem: &str, title: &str, series: &[Series], signal: Signal, window: Option<(f64, f64)>) -> Result<Vec<PathBuf>> {
    save_both(dir, stem, GRID_SIZE, |r| draw_joint_grid(r, title, series, signal, window), |r| draw_joint_grid(r, title, series, signal, window))
}

/// One time-series panel per entry of `panels` (side by side), each with its own y range.
pub(super) fn draw_panels<DB: Backend>(root: &DrawingArea<DB, Shift>, title: &str, legend: &[Series], panels: &[Panel<'_>], log_y: bool) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let body = frame(root, title, &legend_of(legend))?;
    let cells = body.split_evenly((1, panels.len().max(1)));
    for (cell, (caption, y_desc, lines)) in cells.iter().zip(panels) {
        let (mut lo, mut hi, mut t0, mut t1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for (_, pts) in lines {
            for &(t, v) in pts {
                lo = lo.min(v);
                hi = hi.max(v);
                t0 = t0.min(t);
                t1 = t1.max(t);
            }
        }
        if !t0.is_finite() || t1 <= t0 {
            (t0, t1) = (0.0, 1.0);
        }
        let mut builder = ChartBuilder::on(cell);
        builder.caption(caption.clone(), (FONT, 22)).margin(12).margin_right(30).x_label_area_size(45).y_label_area_size(95);
        if log_y {
            let (a, b) = log_range(lo, hi);
            let mut chart = builder.build_cartesian_2d(t0..t1, (a..b).log_scale())?;
            labelled(&mut chart.configure_mesh(), "t [s]", y_desc.clone(), (17, 19), &|v| log_tick(*v)).draw()?;
            for (s, pts) in lines {
                let p: Vec<(f64, f64)> = pts.iter().map(|&(t, v)| (t, v.max(LOG_FLOOR))).collect();
                line(chart.plotting_area(), &p, s.color, s.kind, 2)?;
            }
        } else {
            let (a, b) = padded_range(lo.min(0.0), hi);
            let span = b - a;
            let mut chart = builder.build_cartesian_2d(t0..t1, a..b)?;
            labelled(&mut chart.configure_mesh(), "t [s]", y_desc.clone(), (17, 19), &|v| tick(*v, span)).draw()?;
            for (s, pts) in lines {
                line(chart.plotting_area(), pts, s.color, s.kind, 2)?;
            }
        }
    }
    Ok(())
}

/// ||W||_F over time. With `separate`, one panel per run, each with its own scale (fig. 8:
/// pure RBF and RBF-STSMC differ by orders of magnitude); otherwise one panel.
pub fn weight_norm(dir: &Path, stem: &str, title: &str, series: &[Series], separate: bool) -> Result<Vec<PathBuf>> {
    let pts = |s: &Series| reduce_minmax(&s.trace.t, &s.trace.weight_norm, BUCKETS);
    let panels: Vec<Panel<'_>> = if separate {
        series.iter().enumerate().map(|(i, s)| (format!("({}) {}", (b'a' + i as u8) as char, display_name(s.label)), "||W||_F".to_string(), vec![(*s, pts(s))])).collect()
    } else {
        vec![("Frobenius norm of the RBF weights".to_string(), "||W||_F".to_string(), series.iter().map(|s| (*s, pts(s))).collect())]
    };
    let size = if separate && series.len() > 1 { (1500, 650) } else { SINGLE_SIZE };
    save_both(dir, stem, size, |r| draw_panels(r, title, series, &panels, false), |r| draw_panels(r, title, series, &panels, false))
}

/// End-effector (tool0) position error ||p - p_d|| over time, m, log axis.
pub fn ee_error(dir: &Path, stem: &str, title: &str, series: &[Series]) -> Result<Vec<PathBuf>> {
    let lines: Vec<(Series, Vec<(f64, f64)>)> = series
        .iter()
        .map(|s| {
            let tr = s.trace;
            let y: Vec<f64> = tr.ee.iter().zip(&tr.ee_des).map(|(p, d)| ((p[0] - d[0]).powi(2) + (p[1] - d[1]).powi(2) + (p[2] - d[2]).powi(2)).sqrt().max(LOG_FLOOR)).collect();
            (*s, reduce_max(&tr.t, &y, BUCKETS))
        })
        .collect();
    let panels = vec![("tool0 position error (max envelope)".to_string(), "||p - p_d|| [m]".to_string(), lines)];
    save_both(dir, stem, SINGLE_SIZE, |r| draw_panels(r, title, series, &panels, true), |r| draw_panels(r, title, series, &panels, true))
}
