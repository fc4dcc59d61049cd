//! Per-joint grouped bars on a log axis (fig. 3) and a line with markers (fig. 4).

use super::*;

/// A group of bars: one value per joint (fig. 3: one group per disturbance amplitude).
#[derive(Clone, Debug)]
pub struct BarGroup {
    /// Legend label.
    pub label: String,
    /// Bar colour.
    pub color: RGBColor,
    /// One value per joint.
    pub values: [f64; NJ],
}

pub(super) fn draw_joint_bars<DB: Backend>(root: &DrawingArea<DB, Shift>, title: &str, y_desc: &str, groups: &[BarGroup], threshold: Option<(f64, &str)>) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let mut legend: Vec<(String, RGBColor, LineKind)> = groups.iter().map(|g| (g.label.clone(), g.color, LineKind::Solid)).collect();
    if let Some((_, name)) = threshold {
        legend.push((name.to_string(), BLACK, LineKind::Dashed));
    }
    let body = frame(root, title, &legend)?;
    let mut lo = f64::INFINITY;
    let mut hi = threshold.map(|t| t.0).unwrap_or(0.0);
    for g in groups {
        for &v in &g.values {
            lo = lo.min(v.max(LOG_FLOOR));
            hi = hi.max(v);
        }
    }
    let (a, b) = log_range(lo, hi);
    let mut chart = ChartBuilder::on(&body).margin(20).x_label_area_size(50).y_label_area_size(100).build_cartesian_2d(0f64..NJ as f64, (a..b).log_scale())?;
    labelled(&mut chart.configure_mesh(), "joint", y_desc, (19, 21), &|v| log_tick(*v))
        .disable_x_mesh()
        .x_labels(NJ * 2 + 1)
        .x_label_formatter(&|v| {
            let f = v.fract();
            if (f - 0.5).abs() < 1e-6 {
                format!("J{}", v.floor() as usize + 1)
            } else {
                String::new()
            }
        })
        .draw()?;
    let n = groups.len().max(1) as f64;
    let width = 0.8 / n;
    for (gi, g) in groups.iter().enumerate() {
        chart.draw_series(g.values.iter().enumerate().map(|(j, &v)| {
            let x0 = j as f64 + 0.1 + gi as f64 * width;
            Rectangle::new([(x0, a), (x0 + width * 0.92, v.max(a))], g.color.filled())
        }))?;
    }
    if let Some((t, _)) = threshold {
        line(chart.plotting_area(), &[(0.0, t), (NJ as f64, t)], BLACK, LineKind::Dashed, 2)?;
    }
    Ok(())
}

/// Per-joint grouped bars on a log axis (fig. 3: RMSE per joint for each disturbance
/// amplitude), with an optional dashed threshold line. Writes `dir/STEM.{svg,png}`.
pub fn joint_bars(dir: &Path, stem: &str, title: &str, y_desc: &str, groups: &[BarGroup], threshold: Option<(f64, &str)>) -> Result<Vec<PathBuf>> {
    save_both(dir, stem, SINGLE_SIZE, |r| draw_joint_bars(r, title, y_desc, groups, threshold), |r| draw_joint_bars(r, title, y_desc, groups, threshold))
}

pub(super) fn draw_xy<DB: Backend>(root: &DrawingArea<DB, Shift>, title: &str, x_desc: &str, y_desc: &str, label: &str, points: &[(f64, f64)], reference: Option<(f64, &str)>) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let color = RGBColor(214, 39, 40);
    let mut legend = vec![(label.to_string(), color, LineKind::Solid)];
    if let Some((_, name)) = reference {
        legend.push((name.to_string(), BLACK, LineKind::Dashed));
    }
    let body = frame(root, title, &legend)?;
    let (mut x0, mut x1, mut hi) = (f64::INFINITY, f64::NEG_INFINITY, reference.map(|r| r.0).unwrap_or(0.0));
    for &(x, y) in points {
        x0 = x0.min(x);
        x1 = x1.max(x);
        hi = hi.max(y);
    }
    if !x0.is_finite() || x1 <= x0 {
        (x0, x1) = (0.0, 1.0);
    }
    let pad = 0.06 * (x1 - x0);
    let top = if hi > 0.0 { hi * 1.35 } else { 1.0 };
    let mut chart = ChartBuilder::on(&body).margin(20).x_label_area_size(50).y_label_area_size(110).build_cartesian_2d((x0 - pad)..(x1 + pad), 0.0..top)?;
    labelled(&mut chart.configure_mesh(), x_desc.to_string(), y_desc.to_string(), (19, 21), &|v| tick(*v, top)).draw()?;
    line(chart.plotting_area(), points, color, LineKind::Solid, 3)?;
    chart.draw_series(points.iter().map(|&p| Circle::new(p, 7, color.filled())))?;
    if let Some((r, _)) = reference {
        line(chart.plotting_area(), &[(x0 - pad, r), (x1 + pad, r)], BLACK, LineKind::Dashed, 2)?;
    }
    Ok(())
}

/// A line with markers on a linear axis starting at 0 (fig. 4: mean RMSE against W_max),
/// with an optional dashed reference level (the paper's value). Writes `dir/STEM.{svg,png}`.
pub fn xy_markers(dir: &Path, stem: &str, title: &str, x_desc: &str, y_desc: &str, label: &str, points: &[(f64, f64)], reference: Option<(f64, &str)>) -> Result<Vec<PathBuf>> {
    save_both(dir, stem, SINGLE_SIZE, |r| draw_xy(r, title, x_desc, y_desc, label, points, reference), |r| draw_xy(r, title, x_desc, y_desc, label, points, reference))
}
