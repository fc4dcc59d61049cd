//! The drawing primitives every figure shares: axis ranges and ticks, the mesh style, the
//! legend and title frame, and solid or dashed lines on either backend.

use super::*;

/// A padded [lo, hi] range for the values (a unit range around a constant).
pub(super) fn padded_range(lo: f64, hi: f64) -> (f64, f64) {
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
pub(super) fn log_range(lo: f64, hi: f64) -> (f64, f64) {
    let lo = lo.max(LOG_FLOOR);
    let hi = hi.max(lo * 10.0);
    (10f64.powf(lo.log10().floor()), 10f64.powf(hi.log10().ceil()))
}

/// Tick label: plain numbers for ordinary spans, scientific for tiny or huge ones.
pub(super) fn tick(v: f64, span: f64) -> String {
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

pub(super) fn log_tick(v: f64) -> String {
    format!("{v:.0e}")
}

/// The axis titles, fonts (`sizes`: tick labels, axis titles) and light grid every chart uses.
pub(super) fn labelled<'m, 'a, 'b, X: Ranged, Y: Ranged, DB: DrawingBackend>(
    mesh: &'m mut MeshStyle<'a, 'b, X, Y, DB>,
    x_desc: impl Into<String>,
    y_desc: impl Into<String>,
    sizes: (u32, u32),
    y_format: &'b dyn Fn(&Y::ValueType) -> String,
) -> &'m mut MeshStyle<'a, 'b, X, Y, DB> {
    mesh.x_desc(x_desc).y_desc(y_desc).label_style((FONT, sizes.0)).axis_desc_style((FONT, sizes.1)).y_label_formatter(y_format).light_line_style(BLACK.mix(0.05))
}

pub(super) fn style_of(color: RGBColor, width: u32) -> ShapeStyle {
    ShapeStyle { color: color.to_rgba(), filled: false, stroke_width: width }
}

/// Draws one legend row (coloured line + label per entry) across `area`.
pub(super) fn legend_row<DB: Backend>(area: &DrawingArea<DB, Shift>, entries: &[(String, RGBColor, LineKind)]) -> DrawResult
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
pub(super) type Panel<'a> = (String, String, Vec<(Series<'a>, Vec<(f64, f64)>)>);

/// Splits `root` into a title band, a legend band and the plot area; fills white.
pub(super) fn frame<DB: Backend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    legend: &[(String, RGBColor, LineKind)],
) -> std::result::Result<DrawingArea<DB, Shift>, Box<dyn std::error::Error + Send + Sync>>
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

pub(super) fn legend_of(series: &[Series]) -> Vec<(String, RGBColor, LineKind)> {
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
pub(super) const DASH: (f64, f64) = (10.0, 6.0);

/// Splits a pixel polyline into dashes (each a polyline).
pub(super) fn dashes(px: &[(i32, i32)]) -> Vec<Vec<(i32, i32)>> {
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
pub(super) fn pixel_line<DB: Backend>(area: &DrawingArea<DB, Shift>, px: Vec<(i32, i32)>, color: RGBColor, kind: LineKind, width: u32) -> DrawResult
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
pub(super) fn line<DB: Backend, CT: CoordTranslate>(area: &DrawingArea<DB, CT>, points: &[CT::From], color: RGBColor, kind: LineKind, width: u32) -> DrawResult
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
