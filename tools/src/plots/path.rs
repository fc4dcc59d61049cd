//! Fig. 9's tool0 path: a 3-D view and its three projections.

use super::*;

/// Bounds of the tool0 paths (measured and desired) of all series, per axis, padded.
pub(super) fn path_bounds(series: &[Series]) -> [(f64, f64); 3] {
    let mut b = [(f64::INFINITY, f64::NEG_INFINITY); 3];
    for s in series {
        for p in s.trace.ee.iter().chain(&s.trace.ee_des) {
            for a in 0..3 {
                b[a].0 = b[a].0.min(p[a]);
                b[a].1 = b[a].1.max(p[a]);
            }
        }
    }
    // Equal spans on every axis (a true-shape path), at least 0.1 m.
    let span = b.iter().map(|(l, h)| h - l).fold(0.1f64, f64::max) * 1.1;
    b.map(|(l, h)| {
        let m = if l.is_finite() { 0.5 * (l + h) } else { 0.0 };
        (m - 0.5 * span, m + 0.5 * span)
    })
}
/// Fig. 9's path: a 3-D view and the x-y, x-z, y-z projections of tool0, each controller's
/// measured path and the desired one (black dashed); start green circle, end red triangle.
pub(super) fn draw_tool0_path<DB: Backend>(root: &DrawingArea<DB, Shift>, title: &str, series: &[Series]) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let mut legend = legend_of(series);
    legend.push(("desired".into(), BLACK, LineKind::Dashed));
    let body = frame(root, title, &legend)?;
    let cells = body.split_evenly((2, 2));
    let bounds = path_bounds(series);
    let desired = series.first().map(|s| reduce_path(&s.trace.ee_des, 2000)).unwrap_or_default();
    let paths: Vec<(Vec<[f64; 3]>, RGBColor, LineKind)> = series.iter().map(|s| (reduce_path(&s.trace.ee, 2000), s.color, s.kind)).collect();
    let (start, end) = match (desired.first(), desired.last()) {
        (Some(a), Some(b)) => (*a, *b),
        _ => ([0.0; 3], [0.0; 3]),
    };
    // 3-D view.
    {
        let mut chart =
            ChartBuilder::on(&cells[0]).caption("3-D view (x, y, z in m)", (FONT, 22)).margin(20).build_cartesian_3d(bounds[0].0..bounds[0].1, bounds[2].0..bounds[2].1, bounds[1].0..bounds[1].1)?;
        chart.with_projection(|mut pb| {
            pb.yaw = 0.7;
            pb.pitch = 0.35;
            pb.scale = 0.85;
            pb.into_matrix()
        });
        chart.configure_axes().label_style((FONT, 15)).light_grid_style(BLACK.mix(0.08)).max_light_lines(3).draw()?;
        // Plotters' 3-D y axis is vertical: map (x, y, z) -> (x, z, y).
        let d3: Vec<(f64, f64, f64)> = desired.iter().map(|p| (p[0], p[2], p[1])).collect();
        line(chart.plotting_area(), &d3, BLACK, LineKind::Dashed, 2)?;
        for (p, c, k) in &paths {
            let pts: Vec<(f64, f64, f64)> = p.iter().map(|p| (p[0], p[2], p[1])).collect();
            line(chart.plotting_area(), &pts, *c, *k, 2)?;
        }
        chart.draw_series(std::iter::once(Circle::new((start[0], start[2], start[1]), 8, GREEN.filled())))?;
        chart.draw_series(std::iter::once(TriangleMarker::new((end[0], end[2], end[1]), 10, RED.filled())))?;
    }
    // Projections.
    for (cell, (a, b, name_a, name_b)) in cells[1..].iter().zip([(0usize, 1usize, "x", "y"), (0, 2, "x", "z"), (1, 2, "y", "z")]) {
        let mut chart = ChartBuilder::on(cell)
            .caption(format!("{name_a}-{name_b} projection"), (FONT, 22))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(80)
            .build_cartesian_2d(bounds[a].0..bounds[a].1, bounds[b].0..bounds[b].1)?;
        chart
            .configure_mesh()
            .x_desc(format!("{name_a} [m]"))
            .y_desc(format!("{name_b} [m]"))
            .label_style((FONT, 17))
            .axis_desc_style((FONT, 19))
            .x_label_formatter(&|v| format!("{v:.2}"))
            .y_label_formatter(&|v| format!("{v:.2}"))
            .light_line_style(BLACK.mix(0.05))
            .draw()?;
        line(chart.plotting_area(), &desired.iter().map(|p| (p[a], p[b])).collect::<Vec<_>>(), BLACK, LineKind::Dashed, 2)?;
        for (p, c, k) in &paths {
            line(chart.plotting_area(), &p.iter().map(|p| (p[a], p[b])).collect::<Vec<_>>(), *c, *k, 2)?;
        }
        chart.draw_series(std::iter::once(Circle::new((start[a], start[b]), 8, GREEN.filled())))?;
        chart.draw_series(std::iter::once(TriangleMarker::new((end[a], end[b]), 10, RED.filled())))?;
    }
    Ok(())
}

/// Fig. 9: tool0 path in 3-D and its three projections. Writes `dir/STEM.{svg,png}`.
pub fn tool0_path(dir: &Path, stem: &str, title: &str, series: &[Series]) -> Result<Vec<PathBuf>> {
    save_both(dir, stem, GRID_SIZE, |r| draw_tool0_path(r, title, series), |r| draw_tool0_path(r, title, series))
}
