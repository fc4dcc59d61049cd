//! Figures (SVG and PNG) with plotters, in the paper's style: one subplot per joint where the
//! paper has one, axis labels with units, a legend naming each controller, white background.
//!
//! Every figure is written twice, `STEM.svg` ([`SVGBackend`]) and `STEM.png`
//! ([`BitMapBackend`]). The PNG's text is rendered by plotters' `ttf` feature (font-kit), which
//! finds the system's `sans-serif` font through fontconfig: the machine needs `fontconfig` and
//! a TrueType font (Debian: `fonts-dejavu-core`, present in the project's Rust image). Without
//! a font the PNG step fails with an error that says so; the SVGs need no font.
//!
//! Long time series are reduced for drawing only (never for metrics): each line keeps the
//! minimum and maximum of every bucket of samples, so chattering still shows as the band it
//! is, and a 10 s run at 1 kHz draws ~3000 points per line instead of 10001.
//!
//! Used by `rbfst sim --plots DIR` ([`run_figures`], one controller) and by
//! `rbfst reproduce` (the comparisons of figs. 3-10).

use crate::sim::Trace;
use anyhow::{anyhow, Context, Result};
use plotters::coord::{CoordTranslate, Shift};
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Result of drawing on one backend.
type DrawResult = std::result::Result<(), Box<dyn std::error::Error + Send + Sync>>;

use rbfst_controller::NJ;
const FONT: &str = "sans-serif";
/// Size of the per-joint grids (3 rows x 2 columns), px.
const GRID_SIZE: (u32, u32) = (1500, 1200);
/// Size of single-panel figures, px.
const SINGLE_SIZE: (u32, u32) = (1100, 700);
/// Buckets per line when reducing a time series for drawing (2 points each).
const BUCKETS: usize = 1500;
/// Floor of log-scale axes (|e| of exactly 0 would be -inf).
const LOG_FLOOR: f64 = 1e-9;

/// How a line is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LineKind {
    /// Solid.
    Solid,
    /// Dashed (used for a run that lies on top of another one, e.g. STSMC over RBF-STSMC).
    Dashed,
}

/// One run to draw: its legend label, colour, line kind and trace.
#[derive(Clone, Copy, Debug)]
pub struct Series<'a> {
    /// Legend label.
    pub label: &'a str,
    /// Line colour.
    pub color: RGBColor,
    /// Solid or dashed.
    pub kind: LineKind,
    /// The samples.
    pub trace: &'a Trace,
}

impl<'a> Series<'a> {
    /// A series with the controller's usual colour and line kind ([`controller_style`]).
    pub fn controller(label: &'a str, trace: &'a Trace) -> Self {
        let (color, kind) = controller_style(label);
        Series { label, color, kind, trace }
    }
}

/// The colour and line kind of a controller, the same in every figure: RBF-STSMC red, SMC
/// blue, RBF green, STSMC purple dashed (it lies on RBF-STSMC's line), anything else grey.
pub fn controller_style(name: &str) -> (RGBColor, LineKind) {
    match name.to_ascii_lowercase().as_str() {
        "rbf-stsmc" => (RGBColor(214, 39, 40), LineKind::Solid),
        "smc" => (RGBColor(31, 119, 180), LineKind::Solid),
        "rbf" => (RGBColor(44, 160, 44), LineKind::Solid),
        "stsmc" => (RGBColor(148, 103, 189), LineKind::Dashed),
        _ => (RGBColor(90, 90, 90), LineKind::Solid),
    }
}

/// Display name of a controller (the paper's spelling).
pub fn display_name(name: &str) -> String {
    match name {
        "rbf-stsmc" => "RBF-STSMC".into(),
        "smc" => "SMC".into(),
        "rbf" => "RBF".into(),
        "stsmc" => "STSMC".into(),
        other => other.to_string(),
    }
}

/// Which per-joint signal a grid shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Signal {
    /// e = q - q_d, rad, linear axis.
    Error,
    /// |e|, rad, log axis (max per bucket: the envelope).
    AbsErrorLog,
    /// Commanded torque, N m.
    Torque,
    /// Sliding variable s, rad/s.
    Sliding,
}

impl Signal {
    fn value(self, tr: &Trace, k: usize, j: usize) -> f64 {
        match self {
            Signal::Error | Signal::AbsErrorLog => tr.q[k][j] - tr.q_des[k][j],
            Signal::Torque => tr.tau[k][j],
            Signal::Sliding => tr.s[k][j],
        }
    }
    fn y_desc(self, j: usize) -> String {
        let j = j + 1;
        match self {
            Signal::Error => format!("e{j} [rad]"),
            Signal::AbsErrorLog => format!("|e{j}| [rad]"),
            Signal::Torque => format!("tau{j} [N m]"),
            Signal::Sliding => format!("s{j} [rad/s]"),
        }
    }
}

fn to_err(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow!("{e}")
}

/// Draws one figure with `svg` and `png` (the same drawing code, instantiated per backend)
/// and writes `dir/STEM.svg` and `dir/STEM.png`. Returns both paths.
fn save_both(
    dir: &Path,
    stem: &str,
    size: (u32, u32),
    svg: impl FnOnce(&DrawingArea<SVGBackend, Shift>) -> DrawResult,
    png: impl FnOnce(&DrawingArea<BitMapBackend, Shift>) -> DrawResult,
) -> Result<Vec<PathBuf>> {
    let svg_path = dir.join(format!("{stem}.svg"));
    let png_path = dir.join(format!("{stem}.png"));
    {
        let root = SVGBackend::new(&svg_path, size).into_drawing_area();
        svg(&root).map_err(to_err).with_context(|| format!("drawing {}", svg_path.display()))?;
        root.present().map_err(to_err).with_context(|| format!("writing {}", svg_path.display()))?;
    }
    {
        let root = BitMapBackend::new(&png_path, size).into_drawing_area();
        png(&root).map_err(to_err).with_context(|| format!("drawing {} (PNG text needs fontconfig and a TrueType font, e.g. Debian's fonts-dejavu-core)", png_path.display()))?;
        root.present().map_err(to_err).with_context(|| format!("writing {}", png_path.display()))?;
    }
    Ok(vec![svg_path, png_path])
}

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
fn reduce_max(t: &[f64], y: &[f64], buckets: usize) -> Vec<(f64, f64)> {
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
fn window_range(t: &[f64], window: Option<(f64, f64)>) -> std::ops::Range<usize> {
    match window {
        None => 0..t.len(),
        Some((a, b)) => t.partition_point(|&x| x < a)..t.partition_point(|&x| x <= b),
    }
}

/// A padded [lo, hi] range for the values (a unit range around a constant).
fn padded_range(lo: f64, hi: f64) -> (f64, f64) {
    if !lo.is_finite() || !hi.is_finite() {
        return (-1.0, 1.0);
    }
    let span = hi - lo;
    if span <= 1e-300 {
        let m = lo.abs().max(1e-12);
        return (lo - m, hi + m);
    }
    (lo - 0.05 * span, hi + 0.05 * span)
}

/// Decade range [10^a, 10^b] covering `lo..hi` (both > 0).
fn log_range(lo: f64, hi: f64) -> (f64, f64) {
    let lo = lo.max(LOG_FLOOR);
    let hi = hi.max(lo * 10.0);
    (10f64.powf(lo.log10().floor()), 10f64.powf(hi.log10().ceil()))
}

/// Tick label: plain numbers for ordinary spans, scientific for tiny or huge ones.
fn tick(v: f64, span: f64) -> String {
    if v == 0.0 || v.abs() < 1e-6 * span.abs() {
        return "0".into();
    }
    if !(1e-2..1e5).contains(&span) {
        format!("{v:.1e}")
    } else if span < 1.0 {
        format!("{v:.3}")
    } else if span < 10.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.0}")
    }
}

fn log_tick(v: f64) -> String {
    format!("{v:.0e}")
}

fn style_of(color: RGBColor, width: u32) -> ShapeStyle {
    ShapeStyle { color: color.to_rgba(), filled: false, stroke_width: width }
}

/// Draws one legend row (coloured line + label per entry) across `area`.
fn legend_row<DB: Backend>(area: &DrawingArea<DB, Shift>, entries: &[(String, RGBColor, LineKind)]) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let (w, h) = area.dim_in_pixel();
    let font = (FONT, 22).into_font();
    let widths: Vec<i32> = entries.iter().map(|(l, _, _)| area.estimate_text_size(l, &TextStyle::from(font.clone())).map(|(tw, _)| tw as i32).unwrap_or(11 * l.len() as i32) + 50 + 40).collect();
    let total: i32 = widths.iter().sum();
    let mut x = ((w as i32 - total) / 2).max(10);
    let y = h as i32 / 2;
    for ((label, color, kind), wd) in entries.iter().zip(&widths) {
        let st = style_of(*color, 3);
        match kind {
            LineKind::Solid => area.draw(&PathElement::new(vec![(x, y), (x + 40, y)], st))?,
            LineKind::Dashed => {
                for k in 0..3 {
                    area.draw(&PathElement::new(vec![(x + k * 15, y), (x + k * 15 + 9, y)], st))?;
                }
            }
        }
        area.draw(&Text::new(label.clone(), (x + 50, y - 11), font.clone()))?;
        x += wd;
    }
    Ok(())
}

/// One panel of a multi-panel figure: (title, y label, its series with their points).
type Panel<'a> = (String, String, Vec<(Series<'a>, Vec<(f64, f64)>)>);

/// Splits `root` into a title band, a legend band and the plot area; fills white.
fn frame<DB: Backend>(root: &DrawingArea<DB, Shift>, title: &str, legend: &[(String, RGBColor, LineKind)]) -> std::result::Result<DrawingArea<DB, Shift>, Box<dyn std::error::Error + Send + Sync>>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let (top, rest) = root.split_vertically(44);
    top.draw(&Text::new(title.to_string(), (20, 10), (FONT, 26).into_font().style(FontStyle::Bold)))?;
    if legend.is_empty() {
        return Ok(rest);
    }
    let (leg, body) = rest.split_vertically(40);
    legend_row(&leg, legend)?;
    Ok(body)
}

fn legend_of(series: &[Series]) -> Vec<(String, RGBColor, LineKind)> {
    series.iter().map(|s| (display_name(s.label), s.color, s.kind)).collect()
}

/// The two backends differ in how a thick line must be drawn: SVG takes one polyline, while
/// plotters' bitmap rasterizer turns a thick polyline into a polygon with mitred joins,
/// which spikes at the sharp turns of a chattering signal and breaks (NaN) on two points
/// in the same pixel. For the bitmap every line is therefore drawn as separate 2-point
/// segments between distinct pixels.
pub trait Backend: DrawingBackend {
    /// Draw thick lines as separate segments.
    const SEGMENTS: bool;
}

impl Backend for SVGBackend<'_> {
    const SEGMENTS: bool = false;
}

impl Backend for BitMapBackend<'_> {
    const SEGMENTS: bool = true;
}

/// Dash pattern in pixels: on, off.
const DASH: (f64, f64) = (10.0, 6.0);

/// Splits a pixel polyline into dashes (each a polyline).
fn dashes(px: &[(i32, i32)]) -> Vec<Vec<(i32, i32)>> {
    let mut out = Vec::new();
    let mut cur: Vec<(i32, i32)> = Vec::new();
    let (mut on, mut left) = (true, DASH.0);
    for w in px.windows(2) {
        let (a, b) = ((w[0].0 as f64, w[0].1 as f64), (w[1].0 as f64, w[1].1 as f64));
        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        let mut pos = 0.0;
        while pos < len {
            let step = left.min(len - pos);
            let p0 = (a.0 + (b.0 - a.0) * pos / len, a.1 + (b.1 - a.1) * pos / len);
            let p1 = (a.0 + (b.0 - a.0) * (pos + step) / len, a.1 + (b.1 - a.1) * (pos + step) / len);
            if on {
                let r0 = (p0.0.round() as i32, p0.1.round() as i32);
                let r1 = (p1.0.round() as i32, p1.1.round() as i32);
                if cur.last() != Some(&r0) {
                    cur.push(r0);
                }
                if cur.last() != Some(&r1) {
                    cur.push(r1);
                }
            }
            pos += step;
            left -= step;
            if left <= 1e-9 {
                if on && cur.len() >= 2 {
                    out.push(std::mem::take(&mut cur));
                }
                cur.clear();
                on = !on;
                left = if on { DASH.0 } else { DASH.1 };
            }
        }
    }
    if on && cur.len() >= 2 {
        out.push(cur);
    }
    out
}

/// Draws a pixel polyline (relative to `area`) solid or dashed, per the backend's mode.
fn pixel_line<DB: Backend>(area: &DrawingArea<DB, Shift>, px: Vec<(i32, i32)>, color: RGBColor, kind: LineKind, width: u32) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let st = style_of(color, width);
    let mut px = px;
    px.dedup();
    let parts = match kind {
        LineKind::Solid => vec![px],
        LineKind::Dashed => dashes(&px),
    };
    for part in parts {
        if part.len() < 2 {
            continue;
        }
        if DB::SEGMENTS && width > 1 {
            for w in part.windows(2) {
                area.draw(&PathElement::new(vec![w[0], w[1]], st))?;
            }
        } else {
            area.draw(&PathElement::new(part, st))?;
        }
    }
    Ok(())
}

/// Draws `points` (data coordinates of `area`, 2-D or 3-D) as a solid or dashed line.
fn line<DB: Backend, CT: CoordTranslate>(area: &DrawingArea<DB, CT>, points: &[CT::From], color: RGBColor, kind: LineKind, width: u32) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let base = area.get_base_pixel();
    let px: Vec<(i32, i32)> = points
        .iter()
        .map(|p| {
            let c = area.map_coordinate(p);
            (c.0 - base.0, c.1 - base.1)
        })
        .collect();
    pixel_line(&area.strip_coord_spec(), px, color, kind, width)
}

/// One subplot per joint (3 rows x 2 columns) of `signal` for every series, over `window`.
fn draw_joint_grid<DB: Backend>(root: &DrawingArea<DB, Shift>, title: &str, series: &[Series], signal: Signal, window: Option<(f64, f64)>) -> DrawResult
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
            chart
                .configure_mesh()
                .x_desc("t [s]")
                .y_desc(signal.y_desc(j))
                .label_style((FONT, 17))
                .axis_desc_style((FONT, 19))
                .y_label_formatter(&|v| log_tick(*v))
                .light_line_style(BLACK.mix(0.05))
                .draw()?;
            for (pts, c, k) in lines {
                line(chart.plotting_area(), &pts, c, k, 2)?;
            }
        } else {
            let (a, b) = padded_range(lo, hi);
            let span = b - a;
            let mut chart = builder.build_cartesian_2d(t0..t1, a..b)?;
            chart
                .configure_mesh()
                .x_desc("t [s]")
                .y_desc(signal.y_desc(j))
                .label_style((FONT, 17))
                .axis_desc_style((FONT, 19))
                .y_label_formatter(&|v| tick(*v, span))
                .light_line_style(BLACK.mix(0.05))
                .draw()?;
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
fn draw_panels<DB: Backend>(root: &DrawingArea<DB, Shift>, title: &str, legend: &[Series], panels: &[Panel<'_>], log_y: bool) -> DrawResult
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
            chart
                .configure_mesh()
                .x_desc("t [s]")
                .y_desc(y_desc.clone())
                .label_style((FONT, 17))
                .axis_desc_style((FONT, 19))
                .y_label_formatter(&|v| log_tick(*v))
                .light_line_style(BLACK.mix(0.05))
                .draw()?;
            for (s, pts) in lines {
                let p: Vec<(f64, f64)> = pts.iter().map(|&(t, v)| (t, v.max(LOG_FLOOR))).collect();
                line(chart.plotting_area(), &p, s.color, s.kind, 2)?;
            }
        } else {
            let (a, b) = padded_range(lo.min(0.0), hi);
            let span = b - a;
            let mut chart = builder.build_cartesian_2d(t0..t1, a..b)?;
            chart
                .configure_mesh()
                .x_desc("t [s]")
                .y_desc(y_desc.clone())
                .label_style((FONT, 17))
                .axis_desc_style((FONT, 19))
                .y_label_formatter(&|v| tick(*v, span))
                .light_line_style(BLACK.mix(0.05))
                .draw()?;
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

/// Bounds of the tool0 paths (measured and desired) of all series, per axis, padded.
fn path_bounds(series: &[Series]) -> [(f64, f64); 3] {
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

fn reduce_path(p: &[[f64; 3]], max_points: usize) -> Vec<[f64; 3]> {
    let step = p.len().div_ceil(max_points.max(1)).max(1);
    let mut v: Vec<[f64; 3]> = p.iter().step_by(step).copied().collect();
    if let (Some(last), Some(end)) = (v.last(), p.last()) {
        if last != end {
            v.push(*end);
        }
    }
    v
}

/// Fig. 9's path: a 3-D view and the x-y, x-z, y-z projections of tool0, each controller's
/// measured path and the desired one (black dashed); start green circle, end red triangle.
fn draw_tool0_path<DB: Backend>(root: &DrawingArea<DB, Shift>, title: &str, series: &[Series]) -> DrawResult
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

fn draw_joint_bars<DB: Backend>(root: &DrawingArea<DB, Shift>, title: &str, y_desc: &str, groups: &[BarGroup], threshold: Option<(f64, &str)>) -> DrawResult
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
    chart
        .configure_mesh()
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
        .x_desc("joint")
        .y_desc(y_desc.to_string())
        .label_style((FONT, 19))
        .axis_desc_style((FONT, 21))
        .y_label_formatter(&|v| log_tick(*v))
        .light_line_style(BLACK.mix(0.05))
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

fn draw_xy<DB: Backend>(root: &DrawingArea<DB, Shift>, title: &str, x_desc: &str, y_desc: &str, label: &str, points: &[(f64, f64)], reference: Option<(f64, &str)>) -> DrawResult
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
    chart
        .configure_mesh()
        .x_desc(x_desc.to_string())
        .y_desc(y_desc.to_string())
        .label_style((FONT, 19))
        .axis_desc_style((FONT, 21))
        .y_label_formatter(&|v| tick(*v, top))
        .light_line_style(BLACK.mix(0.05))
        .draw()?;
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

/// The figures of one run (`rbfst sim --plots DIR`): joint errors, |e| on a log axis,
/// torques, sliding variables, ||W||_F, tool0 error and tool0 path, as
/// `DIR/NAME_{errors,abs_errors_log,torques,s,weight_norm,ee_error,tool0_path}.{svg,png}`.
pub fn run_figures(dir: &Path, name: &str, trace: &Trace) -> Result<()> {
    run_figures_paths(dir, name, trace).map(|_| ())
}

/// [`run_figures`], returning the files written.
pub fn run_figures_paths(dir: &Path, name: &str, trace: &Trace) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let s = [Series::controller(name, trace)];
    let dn = display_name(name);
    let mut out = Vec::new();
    out.extend(joint_grid(dir, &format!("{name}_errors"), &format!("{dn}: joint tracking errors e = q - q_d"), &s, Signal::Error, None)?);
    out.extend(joint_grid(dir, &format!("{name}_abs_errors_log"), &format!("{dn}: |e| per joint (log axis, max envelope)"), &s, Signal::AbsErrorLog, None)?);
    out.extend(joint_grid(dir, &format!("{name}_torques"), &format!("{dn}: commanded joint torques"), &s, Signal::Torque, None)?);
    out.extend(joint_grid(dir, &format!("{name}_s"), &format!("{dn}: sliding variables s = de + Lambda e"), &s, Signal::Sliding, None)?);
    out.extend(weight_norm(dir, &format!("{name}_weight_norm"), &format!("{dn}: Frobenius norm of the RBF weights"), &s, false)?);
    out.extend(ee_error(dir, &format!("{name}_ee_error"), &format!("{dn}: end-effector position error"), &s)?);
    out.extend(tool0_path(dir, &format!("{name}_tool0_path"), &format!("{dn}: tool0 path (start: green circle, end: red triangle)"), &s)?);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minmax_keeps_extremes_in_order() {
        let t: Vec<f64> = (0..10_000).map(|k| k as f64).collect();
        let y: Vec<f64> = (0..10_000)
            .map(|k| {
                if k == 4321 {
                    9.0
                } else if k == 77 {
                    -5.0
                } else {
                    (k % 7) as f64 * 0.1
                }
            })
            .collect();
        let r = reduce_minmax(&t, &y, 100);
        assert!(r.len() <= 200);
        assert!(r.iter().any(|&(t, v)| t == 4321.0 && v == 9.0));
        assert!(r.iter().any(|&(t, v)| t == 77.0 && v == -5.0));
        assert!(r.windows(2).all(|w| w[0].0 < w[1].0));
    }

    #[test]
    fn short_series_untouched() {
        let t = [0.0, 1.0, 2.0];
        let y = [3.0, 1.0, 2.0];
        assert_eq!(reduce_minmax(&t, &y, 10), vec![(0.0, 3.0), (1.0, 1.0), (2.0, 2.0)]);
    }

    #[test]
    fn ranges_are_sane() {
        assert_eq!(log_range(2e-6, 3e-3), (1e-6, 1e-2));
        let (a, b) = padded_range(0.0, 0.0);
        assert!(a < 0.0 && b > 0.0);
    }
}
