//! Chart primitives, laid out once and rendered twice — as SVG ([`Chart::svg`], through the
//! [`crate::svg`] writer) and as a tiny-skia raster ([`Chart::png`], its labels in the
//! [`crate::font`] bitmap font) — so the two files show the same picture.
//!
//! Owns the primitives ([`Item`]), the text metrics of the font at an integer scale
//! ([`Metrics`]), panels and axes (nice 1-2-5 ticks, linear and log axes and their labels), and
//! the layout helpers a chart is built with (legend rows, frames, grids, tick labels, series
//! clipped to what an axis can show). What a chart shows is its caller's business.

use tiny_skia::{FillRule, LineCap, LineJoin, Paint, PathBuilder, Pixmap, Rect, Stroke, Transform};

use crate::font::draw_text;
use crate::png::{PngColour, encode_png};
use crate::svg::{Svg, number, points};

/// SVG coordinates of a chart: 1/100 px.
const DECIMALS: usize = 2;

/// An opaque sRGB colour.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rgb(pub u8, pub u8, pub u8);

impl Rgb {
    /// As `#rrggbb`.
    pub fn hex(self) -> String {
        crate::svg::hex([self.0, self.1, self.2])
    }
}

/// The background.
pub const WHITE: Rgb = Rgb(255, 255, 255);
/// Text, frames and ticks.
pub const INK: Rgb = Rgb(0x22, 0x22, 0x22);
/// Grid lines.
pub const GRID: Rgb = Rgb(0xe2, 0xe2, 0xe2);
/// Secondary text.
pub const MUTED: Rgb = Rgb(0x70, 0x70, 0x70);

/// Where a text's position is along it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Anchor {
    /// Its start.
    Start,
    /// Its middle.
    Middle,
    /// Its end.
    End,
}

/// One drawing primitive, in pixels (y down). Text is placed by its baseline.
#[derive(Clone, Debug)]
pub enum Item {
    /// A rectangle, filled and/or stroked.
    Rect { x: f64, y: f64, w: f64, h: f64, fill: Option<Rgb>, stroke: Option<(Rgb, f64)>, class: &'static str },
    /// A straight line.
    Line { x1: f64, y1: f64, x2: f64, y2: f64, colour: Rgb, width: f64, class: &'static str },
    /// A polyline of data, `key` naming its series.
    Series { key: &'static str, points: Vec<(f64, f64)>, colour: Rgb, width: f64 },
    /// A filled circle (a series of one point).
    Dot { key: &'static str, x: f64, y: f64, r: f64, colour: Rgb },
    /// A label, placed by its baseline (turned a quarter counter-clockwise when `vertical`).
    Text { x: f64, y: f64, text: String, anchor: Anchor, vertical: bool, colour: Rgb, class: &'static str },
}

/// Sizes derived from the text scale `k`: a glyph is 5k x 7k pixels on a 6k advance.
#[derive(Clone, Copy, Debug)]
pub struct Metrics {
    /// Pixels per font pixel.
    pub k: f64,
    /// Glyph height.
    pub ch: f64,
    /// Glyph advance.
    pub cw: f64,
    /// Padding between parts.
    pub pad: f64,
    /// Tick length.
    pub tick: f64,
    /// Width of thin lines (frames, grid, ticks).
    pub thin: f64,
}

impl Metrics {
    /// The metrics at `scale` pixels per font pixel.
    pub fn new(scale: u32) -> Self {
        let k = scale as f64;
        Self { k, ch: 7.0 * k, cw: 6.0 * k, pad: 4.0 * k, tick: 3.0 * k, thin: (k / 2.0).round().max(1.0) }
    }

    /// Width of `s` in pixels.
    pub fn text_w(&self, s: &str) -> f64 {
        let n = s.chars().count() as f64;
        if n == 0.0 { 0.0 } else { n * self.cw - self.k }
    }

    /// A coordinate moved so that a `thin` axis-aligned line through it covers whole pixels.
    pub fn snap(&self, v: f64) -> f64 {
        if self.thin as i64 % 2 == 1 { v.floor() + 0.5 } else { v.round() }
    }
}

/// A panel's frame, by the centres of its frame lines; the axes span it less `inset` at either
/// end, so that data never runs along the frame.
#[derive(Clone, Copy, Debug)]
pub struct Panel {
    /// Left frame line.
    pub left: f64,
    /// Top frame line.
    pub top: f64,
    /// Right frame line.
    pub right: f64,
    /// Bottom frame line.
    pub bottom: f64,
    /// Distance of the axes' ends from the frame.
    pub inset: f64,
}

impl Panel {
    /// The x of fraction `f` along the x axis.
    pub fn x(&self, f: f64) -> f64 {
        let (left, right) = (self.left + self.inset, self.right - self.inset);
        left + f * (right - left)
    }
    /// The y of fraction `f` up the y axis.
    pub fn y(&self, f: f64) -> f64 {
        let (top, bottom) = (self.top + self.inset, self.bottom - self.inset);
        bottom - f * (bottom - top)
    }
}

/// One labelled tick, at `pos` in axis space (log10 of the value on a log axis).
#[derive(Clone, Debug, PartialEq)]
pub struct Tick {
    /// Position in axis space.
    pub pos: f64,
    /// Its label.
    pub label: String,
}

/// An axis: its range in axis space (log10 of the values on a log axis) and its ticks.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// Start, in axis space.
    pub lo: f64,
    /// End, in axis space.
    pub hi: f64,
    /// Logarithmic.
    pub log: bool,
    /// The labelled ticks.
    pub ticks: Vec<Tick>,
}

impl Axis {
    /// Where `pos` (in axis space) lies, 0 at `lo` and 1 at `hi`.
    pub fn frac_pos(&self, pos: f64) -> f64 {
        (pos - self.lo) / (self.hi - self.lo)
    }

    /// Where value `v` lies, or `None` when this axis cannot show it.
    pub fn frac(&self, v: f64) -> Option<f64> {
        let pos = if self.log { if v > 0.0 { v.log10() } else { return None } } else { v };
        let f = self.frac_pos(pos);
        f.is_finite().then_some(f)
    }
}

/// Values this large are treated like infinities: their differences would overflow.
pub const HUGE: f64 = 1e300;

/// Whether `v` can be drawn on an axis (`log`: a log axis).
pub fn usable(v: f64, log: bool) -> bool {
    v.is_finite() && v.abs() <= HUGE && (!log || v > 0.0)
}

/// The smallest of 1, 2, 5 times a power of ten that is at least `raw`.
pub fn nice_step(raw: f64) -> f64 {
    if !(raw.is_finite() && raw > 0.0) {
        return 1.0;
    }
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    let nice = if f <= 1.0 + 1e-9 {
        1.0
    } else if f <= 2.0 + 1e-9 {
        2.0
    } else if f <= 5.0 + 1e-9 {
        5.0
    } else {
        10.0
    };
    nice * mag
}

/// A linear axis covering [lo, hi] with about `target` ticks at nice round values, its range
/// widened to the outer ticks. A constant range is widened first; `integer` keeps steps >= 1.
pub fn linear_axis(lo: f64, hi: f64, target: usize, integer: bool) -> Axis {
    let (mut lo, mut hi) = if lo <= hi { (lo, hi) } else { (hi, lo) };
    if hi - lo <= lo.abs().max(hi.abs()) * 1e-12 {
        let mid = (lo + hi) / 2.0;
        let half = if mid == 0.0 { 1.0 } else { mid.abs() * 0.1 };
        let half = if integer { half.max(1.0) } else { half };
        (lo, hi) = (mid - half, mid + half);
    }
    let step = nice_step((hi - lo) / target.max(1) as f64);
    let step = if integer { step.max(1.0) } else { step };
    let i0 = (lo / step + 1e-9).floor();
    let i1 = (hi / step - 1e-9).ceil().max(i0 + 1.0);
    let count = ((i1 - i0) as usize).min(200);
    let max_abs = (i0 * step).abs().max((i1 * step).abs());
    let ticks = (0..=count)
        .map(|i| {
            let v = (i0 + i as f64) * step;
            let v = if v.abs() < step * 1e-9 { 0.0 } else { v };
            Tick { pos: v, label: linear_label(v, step, max_abs) }
        })
        .collect();
    Axis { lo: i0 * step, hi: (i0 + count as f64) * step, log: false, ticks }
}

/// A tick label precise enough to tell ticks `step` apart: fixed decimals, or `1.5e6` style
/// for very large or very small values.
fn linear_label(v: f64, step: f64, max_abs: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    if max_abs >= 1e6 || step < 1e-3 {
        let digits = (v.abs().log10().floor() - (step.log10() + 1e-9).floor()).clamp(0.0, 6.0) as usize;
        return format!("{v:.digits$e}");
    }
    let decimals = (-(step.log10() + 1e-9).floor()).max(0.0) as usize;
    let s = format!("{v:.decimals$}");
    if s.trim_start_matches('-').chars().all(|c| c == '0' || c == '.') { "0".into() } else { s }
}

/// A log axis covering [lo, hi] (both > 0): ticks at 1, 2, 5 times powers of ten when the data
/// span at most two decades, at powers of ten (every n-th when there are many) otherwise; the
/// range is trimmed to the ticks just outside the data. Labels are all plain numbers (0.001 to
/// 50000) or all in the `2e-5` style.
pub fn log_axis(lo: f64, hi: f64, target: usize) -> Axis {
    let (a, b) = (lo.log10(), hi.log10());
    let e0 = (a + 1e-9).floor();
    let decades = ((b - 1e-9).ceil() - e0).max(1.0);
    let (mantissas, every): (&[f64], f64) =
        if b - a <= 2.0 { (&[1.0, 2.0, 5.0], 1.0) } else { (&[1.0], (decades / target.max(1) as f64).ceil()) };
    let e1 = e0 + every * (decades / every).ceil();
    let mut candidates = Vec::new();
    let mut e = e0;
    while e < e1 {
        for &m in mantissas {
            candidates.push((m, e));
        }
        e += every;
    }
    candidates.push((1.0, e1));
    let pos = |(m, e): (f64, f64)| m.log10() + e;
    let first = candidates.iter().rposition(|&c| pos(c) <= a + 1e-9).unwrap_or(0);
    let last = candidates.iter().position(|&c| pos(c) >= b - 1e-9).unwrap_or(candidates.len() - 1).max(first + 1);
    let kept = &candidates[first..=last.min(candidates.len() - 1)];
    let fixed = kept.iter().all(|&(_, e)| (-3.0..=4.0).contains(&e));
    let label = |m: f64, e: f64| if fixed { number(m * 10f64.powi(e as i32), 6) } else { format!("{m}e{e}") };
    let ticks: Vec<Tick> = kept.iter().map(|&(m, e)| Tick { pos: pos((m, e)), label: label(m, e) }).collect();
    let lo_pos = ticks.first().map_or(e0, |t| t.pos);
    let hi_pos = ticks.last().map_or(e1, |t| t.pos).max(lo_pos + 0.1);
    Axis { lo: lo_pos, hi: hi_pos, log: true, ticks }
}

/// A number with four significant digits, for the weights in the title.
pub fn short_number(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let exp = v.abs().log10().floor();
    if (-3.0..6.0).contains(&exp) {
        return number(v, (3.0 - exp).clamp(0.0, 6.0) as usize);
    }
    let s = format!("{v:.3e}");
    match s.split_once('e') {
        Some((mantissa, exp)) => format!("{}e{exp}", number(mantissa.parse().unwrap_or(0.0), 3)),
        None => s,
    }
}

/// An axis for `values` (all usable), or for [0, 1] (a log axis: [1, 10]) when there are none.
pub fn value_axis(values: &[f64], log: bool, target: usize) -> Axis {
    let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    match (values.is_empty(), log) {
        (true, false) => linear_axis(0.0, 1.0, target, false),
        (true, true) => log_axis(1.0, 10.0, target),
        (false, false) => linear_axis(lo, hi, target, false),
        (false, true) => log_axis(lo, hi, target),
    }
}

/// A chart being laid out: its size, the text scale, and its primitives in drawing order.
pub struct Chart {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Pixels per font pixel.
    pub scale: u32,
    /// The primitives, in drawing order.
    pub items: Vec<Item>,
}

impl Chart {
    /// An empty chart of `width` x `height` with text at `scale`, on a white background.
    pub fn new(width: u32, height: u32, scale: u32) -> Self {
        let (w, h) = (f64::from(width), f64::from(height));
        let background = Item::Rect { x: 0.0, y: 0.0, w, h, fill: Some(WHITE), stroke: None, class: "background" };
        Self { width, height, scale, items: vec![background] }
    }

    #[allow(clippy::too_many_arguments)]
    /// A label.
    pub fn text(
        &mut self,
        x: f64,
        y: f64,
        text: String,
        anchor: Anchor,
        vertical: bool,
        colour: Rgb,
        class: &'static str,
    ) {
        self.items.push(Item::Text { x, y, text, anchor, vertical, colour, class });
    }

    /// A straight line.
    pub fn line(&mut self, (x1, y1): (f64, f64), (x2, y2): (f64, f64), colour: Rgb, width: f64, class: &'static str) {
        self.items.push(Item::Line { x1, y1, x2, y2, colour, width, class });
    }

    /// Lays the legend out in centred rows below `top`; returns where the rows end.
    pub fn legend(&mut self, m: &Metrics, entries: &[(&str, Rgb, f64)], top: f64, width: f64) -> f64 {
        let sample = 3.0 * m.cw;
        let gap = 2.5 * m.cw;
        let widths: Vec<f64> = entries.iter().map(|e| sample + m.cw + m.text_w(e.0)).collect();
        let mut rows: Vec<Vec<usize>> = Vec::new();
        let mut row_w = 0.0;
        for (i, &entry_w) in widths.iter().enumerate() {
            match rows.last_mut() {
                Some(row) if row_w + gap + entry_w <= width - 2.0 * m.pad => {
                    row.push(i);
                    row_w += gap + entry_w;
                }
                _ => {
                    rows.push(vec![i]);
                    row_w = entry_w;
                }
            }
        }
        let row_h = m.ch + m.pad;
        for (r, row) in rows.iter().enumerate() {
            let base = (top + m.pad + m.ch + r as f64 * row_h).round();
            let total: f64 = row.iter().map(|&i| widths[i]).sum::<f64>() + gap * (row.len() - 1) as f64;
            let mut x = ((width - total) / 2.0).round();
            for &i in row {
                let (label, colour, line_w) = entries[i];
                let y = (base - 3.5 * m.k).round();
                self.line((x, y), (x + sample, y), colour, line_w, "legend");
                self.text(x + sample + m.cw, base, label.to_string(), Anchor::Start, false, INK, "legend");
                x += widths[i] + gap;
            }
        }
        top + m.pad + rows.len() as f64 * row_h + m.pad
    }

    /// The frame of `p`.
    pub fn frame(&mut self, m: &Metrics, p: &Panel) {
        let (x, y, w, h) = (p.left, p.top, (p.right - p.left).max(0.0), (p.bottom - p.top).max(0.0));
        self.items.push(Item::Rect { x, y, w, h, fill: None, stroke: Some((INK, m.thin)), class: "frame" });
    }

    /// Grid lines at the ticks of both axes, but for those on the frame.
    pub fn grid(&mut self, m: &Metrics, p: &Panel, x_axis: &Axis, y_axis: &Axis) {
        for t in &x_axis.ticks {
            let x = m.snap(p.x(x_axis.frac_pos(t.pos)));
            if x > p.left + 0.5 && x < p.right - 0.5 {
                self.line((x, p.top), (x, p.bottom), GRID, m.thin, "grid");
            }
        }
        for t in &y_axis.ticks {
            let y = m.snap(p.y(y_axis.frac_pos(t.pos)));
            if y > p.top + 0.5 && y < p.bottom - 0.5 {
                self.line((p.left, y), (p.right, y), GRID, m.thin, "grid");
            }
        }
    }

    /// Ticks and labels left of `p`.
    pub fn y_labels(&mut self, m: &Metrics, p: &Panel, axis: &Axis) {
        for t in &axis.ticks {
            let y = m.snap(p.y(axis.frac_pos(t.pos)));
            self.line((p.left - m.tick, y), (p.left, y), INK, m.thin, "tick");
            let (x, base) = ((p.left - m.tick - m.pad / 2.0).round(), (y + m.ch / 2.0).round());
            self.text(x, base, t.label.clone(), Anchor::End, false, INK, "tick-label");
        }
    }

    /// Ticks below `p`, labels on the baseline `base`.
    pub fn x_labels(&mut self, m: &Metrics, p: &Panel, axis: &Axis, base: f64) {
        for t in &axis.ticks {
            let x = m.snap(p.x(axis.frac_pos(t.pos)));
            self.line((x, p.bottom), (x, p.bottom + m.tick), INK, m.thin, "tick");
            self.text(x.round(), base, t.label.clone(), Anchor::Middle, false, INK, "tick-label");
        }
    }

    /// One polyline (always emitted, even empty), and a dot when it has a single point.
    #[allow(clippy::too_many_arguments)]
    pub fn series(
        &mut self,
        key: &'static str,
        data: &[(f64, f64)],
        colour: Rgb,
        width: f64,
        p: &Panel,
        x_axis: &Axis,
        y_axis: &Axis,
    ) {
        let points: Vec<(f64, f64)> =
            data.iter().filter_map(|&(x, y)| Some((p.x(x_axis.frac(x)?), p.y(y_axis.frac(y)?)))).collect();
        if let [(x, y)] = points[..] {
            self.items.push(Item::Dot { key, x, y, r: 2.0 * width + 1.0, colour });
        }
        self.items.push(Item::Series { key, points, colour, width });
    }

    /// The chart as an SVG document.
    pub fn svg(&self) -> String {
        let font_size = (9 * self.scale).to_string();
        let root = [("font-family", "sans-serif"), ("font-size", font_size.as_str())];
        let mut svg = Svg::with_root(self.width, self.height, &root, DECIMALS);
        for item in &self.items {
            match item {
                Item::Rect { x, y, w, h, fill, stroke, class } => {
                    svg.element("rect")
                        .attr("class", class)
                        .num("x", *x)
                        .num("y", *y)
                        .num("width", *w)
                        .num("height", *h)
                        .attr("fill", fill.map_or("none".into(), Rgb::hex))
                        .attr_opt("stroke", stroke.map(|(c, _)| c.hex()))
                        .attr_opt("stroke-width", stroke.map(|(_, sw)| number(sw, DECIMALS)))
                        .end();
                }
                Item::Line { x1, y1, x2, y2, colour, width, class } => {
                    svg.element("line")
                        .attr("class", class)
                        .num("x1", *x1)
                        .num("y1", *y1)
                        .num("x2", *x2)
                        .num("y2", *y2)
                        .attr("stroke", colour.hex())
                        .num("stroke-width", *width)
                        .end();
                }
                Item::Series { key, points: pts, colour, width } => {
                    svg.element("polyline")
                        .attr("class", "series")
                        .attr("data-series", key)
                        .attr("fill", "none")
                        .attr("stroke", colour.hex())
                        .num("stroke-width", *width)
                        .attr("stroke-linejoin", "round")
                        .attr("stroke-linecap", "round")
                        .attr("points", points(pts.iter().copied(), DECIMALS))
                        .end();
                }
                Item::Dot { key, x, y, r, colour } => {
                    svg.element("circle")
                        .attr("class", "point")
                        .attr("data-series", key)
                        .num("cx", *x)
                        .num("cy", *y)
                        .num("r", *r)
                        .attr("fill", colour.hex())
                        .end();
                }
                Item::Text { x, y, text, anchor, vertical, colour, class } => {
                    let anchor = match anchor {
                        Anchor::Start => None,
                        Anchor::Middle => Some("middle"),
                        Anchor::End => Some("end"),
                    };
                    let (x, y) = (number(*x, DECIMALS), number(*y, DECIMALS));
                    let rotate = vertical.then(|| format!("rotate(-90 {x} {y})"));
                    svg.element("text")
                        .attr("class", class)
                        .attr("x", &x)
                        .attr("y", &y)
                        .attr_opt("text-anchor", anchor)
                        .attr_opt("transform", rotate)
                        .attr("fill", colour.hex())
                        .text(text);
                }
            }
        }
        svg.finish()
    }

    /// The chart drawn as an opaque RGB PNG. Fails only when the picture cannot be allocated or
    /// encoded.
    pub fn png(&self) -> Result<Vec<u8>, String> {
        let (w, h) = (self.width, self.height);
        let mut pixmap = Pixmap::new(w, h).ok_or_else(|| format!("cannot allocate a {w} x {h} picture"))?;
        pixmap.fill(tiny_skia::Color::WHITE);
        let id = Transform::identity();
        for item in &self.items {
            match item {
                Item::Rect { x, y, w, h, fill, stroke, .. } => {
                    let Some(rect) = Rect::from_xywh(*x as f32, *y as f32, *w as f32, *h as f32) else { continue };
                    if let Some(colour) = fill {
                        pixmap.fill_rect(rect, &paint(*colour, false), id, None);
                    }
                    if let Some((colour, width)) = stroke {
                        let path = PathBuilder::from_rect(rect);
                        let stroke = Stroke { width: *width as f32, line_join: LineJoin::Miter, ..Stroke::default() };
                        pixmap.stroke_path(&path, &paint(*colour, true), &stroke, id, None);
                    }
                }
                Item::Line { x1, y1, x2, y2, colour, width, .. } => {
                    let mut pb = PathBuilder::new();
                    pb.move_to(*x1 as f32, *y1 as f32);
                    pb.line_to(*x2 as f32, *y2 as f32);
                    if let Some(path) = pb.finish() {
                        let stroke = Stroke { width: *width as f32, ..Stroke::default() };
                        pixmap.stroke_path(&path, &paint(*colour, true), &stroke, id, None);
                    }
                }
                Item::Series { points, colour, width, .. } => {
                    let mut pb = PathBuilder::new();
                    for (i, &(x, y)) in points.iter().enumerate() {
                        if i == 0 {
                            pb.move_to(x as f32, y as f32);
                        } else {
                            pb.line_to(x as f32, y as f32);
                        }
                    }
                    if let Some(path) = pb.finish() {
                        let stroke = Stroke {
                            width: *width as f32,
                            line_cap: LineCap::Round,
                            line_join: LineJoin::Round,
                            ..Stroke::default()
                        };
                        pixmap.stroke_path(&path, &paint(*colour, true), &stroke, id, None);
                    }
                }
                Item::Dot { x, y, r, colour, .. } => {
                    if let Some(path) = PathBuilder::from_circle(*x as f32, *y as f32, *r as f32) {
                        pixmap.fill_path(&path, &paint(*colour, true), FillRule::Winding, id, None);
                    }
                }
                Item::Text { x, y, text, anchor, vertical, colour, .. } => {
                    draw_text(&mut pixmap, (*x, *y), text, *anchor, *vertical, *colour, self.scale);
                }
            }
        }
        // Opaque everywhere (white background), so premultiplied equals straight RGB.
        let rgb: Vec<u8> = pixmap.data().chunks_exact(4).flat_map(|px| [px[0], px[1], px[2]]).collect();
        encode_png(w, h, &rgb, PngColour::Rgb8)
    }
}

/// A solid paint of `colour`.
pub(crate) fn paint(colour: Rgb, anti_alias: bool) -> Paint<'static> {
    let mut paint = Paint::default();
    paint.set_color_rgba8(colour.0, colour.1, colour.2, 255);
    paint.anti_alias = anti_alias;
    paint
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_numbers_covering_the_data() {
        let axis = linear_axis(10.3, 49.7, 5, false);
        let labels: Vec<_> = axis.ticks.iter().map(|t| t.label.as_str()).collect();
        assert_eq!(labels, ["10", "20", "30", "40", "50"]);
        let axis = linear_axis(0.013, 0.0172, 4, false);
        assert!(axis.ticks.iter().all(|t| t.label.starts_with("0.01")), "{:?}", axis.ticks);
        let axis = linear_axis(3.0, 3.0, 5, false);
        assert!(axis.hi > axis.lo && axis.lo <= 3.0 && axis.hi >= 3.0);
        assert_eq!(linear_axis(0.0, 2e7, 4, false).ticks[1].label, "5e6");
        assert_eq!(linear_axis(-1e-5, 1e-5, 2, false).ticks[0].label, "-1e-5");
        let rounds = linear_axis(0.0, 1.0, 8, true);
        assert!(rounds.ticks.iter().all(|t| t.pos.fract() == 0.0));
        let log = log_axis(10.0, 50.0, 5);
        let labels: Vec<_> = log.ticks.iter().map(|t| t.label.as_str()).collect();
        assert_eq!(labels, ["10", "20", "50"]);
        let log = log_axis(1e-9, 1e3, 4);
        assert_eq!(log.ticks.first().map(|t| t.label.as_str()), Some("1e-9"));
        assert!(log.ticks.len() <= 7 && log.hi >= 3.0 - 1e-9);
        assert_eq!(short_number(0.5), "0.5");
        assert_eq!(short_number(2.5e-7), "2.5e-7");
    }
}
