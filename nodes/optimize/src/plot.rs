//! `plot_loss`: the sink that draws an optimisation's history ([`Priorities::history`]) as a line
//! chart, to SVG and/or PNG.
//!
//! Owns the chart: which series are drawn (the weighted terms w1 R, w2 P, w3 D and the total S on
//! one shared y axis, so the parts visibly add up to the total; a term whose weight is 0 is left
//! out), the small panel below them with the count of z below tau, the nice-tick rules, and the
//! 5x7 bitmap font the PNG's labels are drawn with (tiny-skia draws no text). The chart is laid
//! out once as a list of primitives and rendered twice, by [`loss_svg`] and [`loss_png`], so the
//! two files show the same picture. Both are deterministic: fixed float precision in the SVG,
//! fixed PNG compression and filter.
//!
//! The y axis is linear by default: the weighted terms can be 0 or negative (an ablation, a
//! negative weight), which a log axis cannot show, and only on a linear axis do the parts
//! visibly sum to the total. `log_scale` is there for losses spanning decades; on it, values
//! <= 0 are skipped like NaN and infinities.

use std::fmt::Write as _;

use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{ExtendedColorType, ImageEncoder};
use regionink_core::stage::input;
use regionink_core::{
    Context, Inputs, Outputs, ParamDoc, ParamIssue, PortSpec, Priorities, RoundRecord, Stage, StageError, ValueKind,
};
use serde::{Deserialize, Serialize};
use tiny_skia::{FillRule, LineCap, LineJoin, Paint, PathBuilder, Pixmap, Rect, Stroke, Transform};

/// The smallest width or height of a plot, in pixels.
pub const MIN_SIDE: u32 = 64;
/// The largest width or height of a plot, in pixels.
pub const MAX_SIDE: u32 = 8192;

/// Parameters of `plot_loss`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct PlotLossParams {
    /// Output SVG file, relative to the graph folder; empty: no SVG.
    pub svg: String,
    /// Output PNG file, relative to the graph folder; empty: no PNG.
    pub png: String,
    /// Width of the plot in pixels, in [`MIN_SIDE`, `MAX_SIDE`].
    pub width: u32,
    /// Height of the plot in pixels, in [`MIN_SIDE`, `MAX_SIDE`].
    pub height: u32,
    /// Logarithmic y axis for the objective (values <= 0 are then not drawn).
    pub log_scale: bool,
}

impl Default for PlotLossParams {
    fn default() -> Self {
        Self { svg: String::new(), png: String::new(), width: 960, height: 540, log_scale: false }
    }
}

/// The `plot_loss` stage.
pub struct PlotLossStage;

impl Stage for PlotLossStage {
    type Params = PlotLossParams;

    fn name(&self) -> &'static str {
        "plot_loss"
    }
    fn version(&self) -> u32 {
        1
    }
    fn doc(&self) -> &'static str {
        "Plots an optimisation's history against the round: the total S and the weighted terms w1 R, w2 P, w3 D \
         on one axis (a term with weight 0 is left out), with the count of z below tau in a panel below; as SVG \
         and/or PNG. An empty history gives a plot saying `no rounds`."
    }
    fn param_docs(&self) -> Vec<ParamDoc> {
        vec![
            ParamDoc::opt("svg", "output SVG file, relative to the graph folder (empty: none; set svg or png)"),
            ParamDoc::opt("png", "output PNG file, relative to the graph folder (empty: none; set svg or png)"),
            ParamDoc::opt("width", "plot width in pixels, 64 to 8192 (default 960)"),
            ParamDoc::opt("height", "plot height in pixels, 64 to 8192 (default 540)"),
            ParamDoc::opt(
                "log_scale",
                "logarithmic y axis for the objective; values <= 0 are not drawn (default false)",
            ),
        ]
    }
    fn validate(&self, p: &Self::Params) -> Vec<ParamIssue> {
        let mut issues = Vec::new();
        let (svg, png) = (p.svg.trim(), p.png.trim());
        if svg.is_empty() && png.is_empty() {
            issues.push(ParamIssue::new("svg", "set svg or png (or both): the plot has nowhere to go"));
        } else if svg == png {
            issues.push(ParamIssue::new("png", format!("svg and png name the same file `{svg}`")));
        }
        for (name, side) in [("width", p.width), ("height", p.height)] {
            if !(MIN_SIDE..=MAX_SIDE).contains(&side) {
                issues.push(ParamIssue::new(name, format!("must be {MIN_SIDE} to {MAX_SIDE} pixels, got {side}")));
            }
        }
        issues
    }
    fn inputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("priorities", ValueKind::Priorities, "the optimisation whose history to plot")]
    }
    fn outputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![]
    }
    fn effects(&self, p: &Self::Params) -> regionink_core::Effects {
        regionink_core::Effects::writes(&[("svg", &p.svg), ("png", &p.png)])
    }
    fn run(&self, ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let priorities = input(inputs, "priorities")?
            .as_priorities()
            .ok_or_else(|| StageError::new("input `priorities` is not Priorities"))?;
        if priorities.history.is_empty() {
            ctx.warn("the optimisation history is empty: the plot says `no rounds`");
        }
        let chart = Chart::build(priorities, p.width, p.height, p.log_scale);
        if !p.svg.trim().is_empty() {
            ctx.write_file(&ctx.resolve(&p.svg), chart.svg().as_bytes())?;
        }
        if !p.png.trim().is_empty() {
            let path = ctx.resolve(&p.png);
            let bytes = chart.png().map_err(|e| StageError::file(&path, e))?;
            ctx.write_file(&path, &bytes)?;
        }
        Ok(Outputs::new())
    }
}

/// The plot of `p`'s history as an SVG document, `width` x `height` pixels (each clamped to
/// [`MIN_SIDE`, `MAX_SIDE`]); `log_scale` makes the objective's axis logarithmic.
pub fn loss_svg(p: &Priorities, width: u32, height: u32, log_scale: bool) -> String {
    Chart::build(p, width, height, log_scale).svg()
}

/// The plot of [`loss_svg`] drawn as an opaque RGB PNG. Fails only when the picture cannot be
/// allocated or encoded.
pub fn loss_png(p: &Priorities, width: u32, height: u32, log_scale: bool) -> Result<Vec<u8>, String> {
    Chart::build(p, width, height, log_scale).png()
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Rgb(u8, u8, u8);

impl Rgb {
    fn hex(self) -> String {
        format!("#{:02x}{:02x}{:02x}", self.0, self.1, self.2)
    }
}

const WHITE: Rgb = Rgb(255, 255, 255);
const INK: Rgb = Rgb(0x22, 0x22, 0x22);
const GRID: Rgb = Rgb(0xe2, 0xe2, 0xe2);
const MUTED: Rgb = Rgb(0x70, 0x70, 0x70);
// Okabe-Ito colours: distinct for the common colour-vision deficiencies.
const TOTAL: Rgb = Rgb(0, 0, 0);
const REGION: Rgb = Rgb(0x00, 0x72, 0xb2);
const PERCEPTUAL: Rgb = Rgb(0xe6, 0x9f, 0x00);
const DENSITY: Rgb = Rgb(0x00, 0x9e, 0x73);
const BELOW_TAU: Rgb = Rgb(0xcc, 0x79, 0xa7);

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Anchor {
    Start,
    Middle,
    End,
}

/// One drawing primitive, in pixels (y down). Text is placed by its baseline.
#[derive(Clone, Debug)]
enum Item {
    Rect { x: f64, y: f64, w: f64, h: f64, fill: Option<Rgb>, stroke: Option<(Rgb, f64)>, class: &'static str },
    Line { x1: f64, y1: f64, x2: f64, y2: f64, colour: Rgb, width: f64, class: &'static str },
    Series { key: &'static str, points: Vec<(f64, f64)>, colour: Rgb, width: f64 },
    Dot { key: &'static str, x: f64, y: f64, r: f64, colour: Rgb },
    Text { x: f64, y: f64, text: String, anchor: Anchor, vertical: bool, colour: Rgb, class: &'static str },
}

/// Sizes derived from the text scale `k`: a glyph is 5k x 7k pixels on a 6k advance.
#[derive(Clone, Copy, Debug)]
struct Metrics {
    k: f64,
    ch: f64,
    cw: f64,
    pad: f64,
    tick: f64,
    thin: f64,
}

impl Metrics {
    fn new(scale: u32) -> Self {
        let k = scale as f64;
        Self { k, ch: 7.0 * k, cw: 6.0 * k, pad: 4.0 * k, tick: 3.0 * k, thin: (k / 2.0).round().max(1.0) }
    }

    fn text_w(&self, s: &str) -> f64 {
        let n = s.chars().count() as f64;
        if n == 0.0 { 0.0 } else { n * self.cw - self.k }
    }

    /// A coordinate moved so that a `thin` axis-aligned line through it covers whole pixels.
    fn snap(&self, v: f64) -> f64 {
        if self.thin as i64 % 2 == 1 { v.floor() + 0.5 } else { v.round() }
    }
}

/// A panel's frame, by the centres of its frame lines; the axes span it less `inset` at either
/// end, so that data never runs along the frame.
#[derive(Clone, Copy, Debug)]
struct Panel {
    left: f64,
    top: f64,
    right: f64,
    bottom: f64,
    inset: f64,
}

impl Panel {
    fn x(&self, f: f64) -> f64 {
        let (left, right) = (self.left + self.inset, self.right - self.inset);
        left + f * (right - left)
    }
    fn y(&self, f: f64) -> f64 {
        let (top, bottom) = (self.top + self.inset, self.bottom - self.inset);
        bottom - f * (bottom - top)
    }
}

/// One labelled tick, at `pos` in axis space (log10 of the value on a log axis).
#[derive(Clone, Debug, PartialEq)]
struct Tick {
    pos: f64,
    label: String,
}

/// An axis: its range in axis space (log10 of the values on a log axis) and its ticks.
#[derive(Clone, Debug, PartialEq)]
struct Axis {
    lo: f64,
    hi: f64,
    log: bool,
    ticks: Vec<Tick>,
}

impl Axis {
    /// Where `pos` (in axis space) lies, 0 at `lo` and 1 at `hi`.
    fn frac_pos(&self, pos: f64) -> f64 {
        (pos - self.lo) / (self.hi - self.lo)
    }

    /// Where value `v` lies, or `None` when this axis cannot show it.
    fn frac(&self, v: f64) -> Option<f64> {
        let pos = if self.log { if v > 0.0 { v.log10() } else { return None } } else { v };
        let f = self.frac_pos(pos);
        f.is_finite().then_some(f)
    }
}

/// Values this large are treated like infinities: their differences would overflow.
const HUGE: f64 = 1e300;

fn usable(v: f64, log: bool) -> bool {
    v.is_finite() && v.abs() <= HUGE && (!log || v > 0.0)
}

/// The smallest of 1, 2, 5 times a power of ten that is at least `raw`.
fn nice_step(raw: f64) -> f64 {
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
fn linear_axis(lo: f64, hi: f64, target: usize, integer: bool) -> Axis {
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
fn log_axis(lo: f64, hi: f64, target: usize) -> Axis {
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
    let label = |m: f64, e: f64| if fixed { trimmed(m * 10f64.powi(e as i32), 6) } else { format!("{m}e{e}") };
    let ticks: Vec<Tick> = kept.iter().map(|&(m, e)| Tick { pos: pos((m, e)), label: label(m, e) }).collect();
    let lo_pos = ticks.first().map_or(e0, |t| t.pos);
    let hi_pos = ticks.last().map_or(e1, |t| t.pos).max(lo_pos + 0.1);
    Axis { lo: lo_pos, hi: hi_pos, log: true, ticks }
}

/// `v` with at most `decimals` decimals and no trailing zeros.
fn trimmed(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    let s = if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.') } else { &s };
    if s == "-0" { "0".into() } else { s.to_string() }
}

/// A number with four significant digits, for the weights in the title.
fn short_number(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let exp = v.abs().log10().floor();
    if (-3.0..6.0).contains(&exp) {
        return trimmed(v, (3.0 - exp).clamp(0.0, 6.0) as usize);
    }
    let s = format!("{v:.3e}");
    match s.split_once('e') {
        Some((mantissa, exp)) => format!("{}e{exp}", trimmed(mantissa.parse().unwrap_or(0.0), 3)),
        None => s,
    }
}

/// An axis for `values` (all usable), or for [0, 1] (a log axis: [1, 10]) when there are none.
fn value_axis(values: &[f64], log: bool, target: usize) -> Axis {
    let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    match (values.is_empty(), log) {
        (true, false) => linear_axis(0.0, 1.0, target, false),
        (true, true) => log_axis(1.0, 10.0, target),
        (false, false) => linear_axis(lo, hi, target, false),
        (false, true) => log_axis(lo, hi, target),
    }
}

/// One plotted series: its usable (round, value) points in round order.
struct Series {
    key: &'static str,
    label: &'static str,
    colour: Rgb,
    width: f64,
    points: Vec<(f64, f64)>,
}

type Term = (&'static str, &'static str, Rgb, f64, fn(&RoundRecord) -> f64);

/// The objective's series in drawing order (the terms, then the total on top); terms whose
/// weight is 0 (or not finite) are left out.
fn objective_series(p: &Priorities, records: &[&RoundRecord], log: bool, m: &Metrics) -> Vec<Series> {
    let [w1, w2, w3] = p.weights;
    let terms: [Term; 4] = [
        ("region", "w1 R (region)", REGION, w1, |r| r.region),
        ("perceptual", "w2 P (perceptual)", PERCEPTUAL, w2, |r| r.perceptual),
        ("density", "w3 D (density)", DENSITY, w3, |r| r.density),
        ("total", "total S", TOTAL, 1.0, |r| r.total),
    ];
    terms
        .into_iter()
        .filter(|t| t.3 != 0.0 && t.3.is_finite())
        .map(|(key, label, colour, weight, value)| Series {
            key,
            label,
            colour,
            width: if key == "total" { 1.5 * m.k } else { m.k },
            points: records
                .iter()
                .map(|r| (r.round as f64, weight * value(r)))
                .filter(|&(_, v)| usable(v, log))
                .collect(),
        })
        .collect()
}

/// The laid-out plot, ready to render.
struct Chart {
    width: u32,
    height: u32,
    scale: u32,
    items: Vec<Item>,
    /// The objective's panel (absent for an empty history).
    main: Option<Panel>,
}

impl Chart {
    fn build(p: &Priorities, width: u32, height: u32, log_scale: bool) -> Self {
        let (width, height) = (width.clamp(MIN_SIDE, MAX_SIDE), height.clamp(MIN_SIDE, MAX_SIDE));
        let scale = (width / 440).min(height / 250).clamp(1, 8);
        let m = Metrics::new(scale);
        let (w, h) = (width as f64, height as f64);
        let mut chart = Self { width, height, scale, items: Vec::new(), main: None };
        chart.items.push(Item::Rect { x: 0.0, y: 0.0, w, h, fill: Some(WHITE), stroke: None, class: "background" });

        let formula = "objective S = w1 R + w2 P + w3 D";
        let [w1, w2, w3] = p.weights.map(short_number);
        let full = format!("{formula}   (w1 = {w1}, w2 = {w2}, w3 = {w3})");
        let title = if m.text_w(&full) <= w - 2.0 * m.pad { full } else { formula.to_string() };
        let title_base = (m.pad + m.ch).round();
        chart.text(w / 2.0, title_base, title, Anchor::Middle, false, INK, "title");

        let x_title_base = (h - m.pad).round();
        let x_label_base = (x_title_base - m.ch - m.pad).round();
        let plot_bottom = (x_label_base - m.ch - m.pad / 2.0 - m.tick).round();
        let y_title_x = (m.pad + m.ch).round();

        let mut records: Vec<&RoundRecord> = p.history.iter().collect();
        records.sort_by_key(|r| r.round);
        let (Some(first), Some(last)) = (records.first(), records.last()) else {
            let top = (title_base + 1.5 * m.pad).round();
            let panel = Panel {
                left: m.snap(2.0 * m.pad),
                top: m.snap(top),
                right: m.snap(w - 2.0 * m.pad),
                bottom: m.snap(plot_bottom.max(top + 1.0)),
                inset: 0.0,
            };
            chart.frame(&m, &panel);
            let centre = ((panel.left + panel.right) / 2.0, ((panel.top + panel.bottom + m.ch) / 2.0).round());
            chart.text(centre.0, centre.1, "no rounds".into(), Anchor::Middle, false, MUTED, "message");
            return chart;
        };
        let (r0, r1) = (first.round as f64, last.round as f64);

        let series = objective_series(p, &records, log_scale, &m);
        let below: Vec<(f64, f64)> = records.iter().map(|r| (r.round as f64, r.below_tau as f64)).collect();
        // The total first, then the terms in weight order.
        let mut legend: Vec<(&str, Rgb, f64)> = series.iter().map(|s| (s.label, s.colour, s.width)).collect();
        legend.rotate_right(1);
        legend.push(("z below tau", BELOW_TAU, m.k));
        let plot_top = chart.legend(&m, &legend, title_base + m.pad, w).round();

        let avail = (plot_bottom - plot_top).max(2.0);
        let gap = 2.0 * m.pad;
        let lower_h = ((avail - gap) * 0.26).max(1.0);
        let main_h = (avail - gap - lower_h).max(1.0);
        let main_bottom = (plot_top + main_h).round();
        let lower_top = (main_bottom + gap).round();
        let lower_bottom = (lower_top + lower_h).round();

        let values: Vec<f64> = series.iter().flat_map(|s| s.points.iter().map(|p| p.1)).collect();
        let y_axis = value_axis(&values, log_scale, ((main_h / (3.5 * m.ch)) as usize).clamp(2, 8));
        let count_max = below.iter().map(|p| p.1).fold(0.0, f64::max).max(1.0);
        let count_axis = linear_axis(0.0, count_max, ((lower_h / (2.0 * m.ch)) as usize).clamp(2, 5), true);

        let label_w = y_axis.ticks.iter().chain(&count_axis.ticks).map(|t| m.text_w(&t.label)).fold(0.0, f64::max);
        let left = (y_title_x + m.pad + label_w + m.pad / 2.0 + m.tick).round();
        let x_label_w = m.text_w(&format!("{}", r1 + 1.0));
        let right = (w - m.pad - (x_label_w / 2.0).max(m.pad)).round().max(left + 1.0);
        let x_target = ((right - left) / (x_label_w + 4.0 * m.cw)) as usize;
        let x_axis = if r1 > r0 {
            linear_axis(r0, r1, x_target.clamp(2, 10), true)
        } else {
            // A single round: in the middle, its only tick.
            Axis { lo: r0 - 1.0, hi: r0 + 1.0, log: false, ticks: vec![Tick { pos: r0, label: format!("{r0}") }] }
        };

        let inset = (2.0 * m.k + 1.0).round();
        let (left, right) = (m.snap(left), m.snap(right));
        let main = Panel { left, top: m.snap(plot_top), right, bottom: m.snap(main_bottom), inset };
        let lower = Panel { left, top: m.snap(lower_top), right, bottom: m.snap(lower_bottom), inset };
        chart.main = Some(main);

        chart.grid(&m, &main, &x_axis, &y_axis);
        chart.grid(&m, &lower, &x_axis, &count_axis);
        for s in &series {
            chart.series(s.key, &s.points, s.colour, s.width, &main, &x_axis, &y_axis);
        }
        chart.series("below_tau", &below, BELOW_TAU, m.k, &lower, &x_axis, &count_axis);
        chart.frame(&m, &main);
        chart.frame(&m, &lower);
        chart.y_labels(&m, &main, &y_axis);
        chart.y_labels(&m, &lower, &count_axis);
        chart.x_labels(&m, &lower, &x_axis, x_label_base);

        let x_centre = (main.left + main.right) / 2.0;
        chart.text(x_centre, x_title_base, "round".into(), Anchor::Middle, false, INK, "axis-title");
        let y_title = if log_scale { "objective (log)" } else { "objective" };
        let main_mid = ((main.top + main.bottom) / 2.0).round();
        chart.text(y_title_x, main_mid, y_title.into(), Anchor::Middle, true, INK, "axis-title");
        let lower_mid = ((lower.top + lower.bottom) / 2.0).round();
        chart.text(y_title_x, lower_mid, "count".into(), Anchor::Middle, true, INK, "axis-title");
        chart
    }

    #[allow(clippy::too_many_arguments)]
    fn text(&mut self, x: f64, y: f64, text: String, anchor: Anchor, vertical: bool, colour: Rgb, class: &'static str) {
        self.items.push(Item::Text { x, y, text, anchor, vertical, colour, class });
    }

    fn line(&mut self, (x1, y1): (f64, f64), (x2, y2): (f64, f64), colour: Rgb, width: f64, class: &'static str) {
        self.items.push(Item::Line { x1, y1, x2, y2, colour, width, class });
    }

    /// Lays the legend out in centred rows below `top`; returns where the rows end.
    fn legend(&mut self, m: &Metrics, entries: &[(&str, Rgb, f64)], top: f64, width: f64) -> f64 {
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

    fn frame(&mut self, m: &Metrics, p: &Panel) {
        let (x, y, w, h) = (p.left, p.top, (p.right - p.left).max(0.0), (p.bottom - p.top).max(0.0));
        self.items.push(Item::Rect { x, y, w, h, fill: None, stroke: Some((INK, m.thin)), class: "frame" });
    }

    /// Grid lines at the ticks of both axes, but for those on the frame.
    fn grid(&mut self, m: &Metrics, p: &Panel, x_axis: &Axis, y_axis: &Axis) {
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

    fn y_labels(&mut self, m: &Metrics, p: &Panel, axis: &Axis) {
        for t in &axis.ticks {
            let y = m.snap(p.y(axis.frac_pos(t.pos)));
            self.line((p.left - m.tick, y), (p.left, y), INK, m.thin, "tick");
            let (x, base) = ((p.left - m.tick - m.pad / 2.0).round(), (y + m.ch / 2.0).round());
            self.text(x, base, t.label.clone(), Anchor::End, false, INK, "tick-label");
        }
    }

    fn x_labels(&mut self, m: &Metrics, p: &Panel, axis: &Axis, base: f64) {
        for t in &axis.ticks {
            let x = m.snap(p.x(axis.frac_pos(t.pos)));
            self.line((x, p.bottom), (x, p.bottom + m.tick), INK, m.thin, "tick");
            self.text(x.round(), base, t.label.clone(), Anchor::Middle, false, INK, "tick-label");
        }
    }

    /// One polyline (always emitted, even empty), and a dot when it has a single point.
    #[allow(clippy::too_many_arguments)]
    fn series(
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

    fn svg(&self) -> String {
        let (w, h) = (self.width, self.height);
        let font_size = 9 * self.scale;
        let mut svg = String::new();
        let _ = writeln!(svg, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
        let _ = writeln!(
            svg,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="{font_size}">"#
        );
        for item in &self.items {
            match item {
                Item::Rect { x, y, w, h, fill, stroke, class } => {
                    let fill = fill.map_or("none".into(), Rgb::hex);
                    let stroke = stroke.map_or(String::new(), |(c, sw)| {
                        format!(r#" stroke="{}" stroke-width="{}""#, c.hex(), num(sw))
                    });
                    let _ = writeln!(
                        svg,
                        r#"<rect class="{class}" x="{}" y="{}" width="{}" height="{}" fill="{fill}"{stroke}/>"#,
                        num(*x),
                        num(*y),
                        num(*w),
                        num(*h)
                    );
                }
                Item::Line { x1, y1, x2, y2, colour, width, class } => {
                    let _ = writeln!(
                        svg,
                        r#"<line class="{class}" x1="{}" y1="{}" x2="{}" y2="{}" stroke="{}" stroke-width="{}"/>"#,
                        num(*x1),
                        num(*y1),
                        num(*x2),
                        num(*y2),
                        colour.hex(),
                        num(*width)
                    );
                }
                Item::Series { key, points, colour, width } => {
                    let mut pts = String::new();
                    for (i, (x, y)) in points.iter().enumerate() {
                        let _ = write!(pts, "{}{},{}", if i == 0 { "" } else { " " }, num(*x), num(*y));
                    }
                    let _ = writeln!(
                        svg,
                        r#"<polyline class="series" data-series="{key}" fill="none" stroke="{}" stroke-width="{}" stroke-linejoin="round" stroke-linecap="round" points="{pts}"/>"#,
                        colour.hex(),
                        num(*width)
                    );
                }
                Item::Dot { key, x, y, r, colour } => {
                    let _ = writeln!(
                        svg,
                        r#"<circle class="point" data-series="{key}" cx="{}" cy="{}" r="{}" fill="{}"/>"#,
                        num(*x),
                        num(*y),
                        num(*r),
                        colour.hex()
                    );
                }
                Item::Text { x, y, text, anchor, vertical, colour, class } => {
                    let anchor = match anchor {
                        Anchor::Start => "",
                        Anchor::Middle => r#" text-anchor="middle""#,
                        Anchor::End => r#" text-anchor="end""#,
                    };
                    let (x, y) = (num(*x), num(*y));
                    let rotate = if *vertical { format!(r#" transform="rotate(-90 {x} {y})""#) } else { String::new() };
                    let _ = writeln!(
                        svg,
                        r#"<text class="{class}" x="{x}" y="{y}"{anchor}{rotate} fill="{}">{}</text>"#,
                        colour.hex(),
                        escape(text)
                    );
                }
            }
        }
        svg.push_str("</svg>\n");
        svg
    }

    fn png(&self) -> Result<Vec<u8>, String> {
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
        let mut out = Vec::new();
        let encoder = PngEncoder::new_with_quality(&mut out, CompressionType::Default, FilterType::Adaptive);
        encoder.write_image(&rgb, w, h, ExtendedColorType::Rgb8).map_err(|e| format!("cannot encode PNG: {e}"))?;
        Ok(out)
    }
}

fn paint(colour: Rgb, anti_alias: bool) -> Paint<'static> {
    let mut paint = Paint::default();
    paint.set_color_rgba8(colour.0, colour.1, colour.2, 255);
    paint.anti_alias = anti_alias;
    paint
}

/// A coordinate with at most 2 decimals and no trailing zeros.
fn num(v: f64) -> String {
    trimmed(v, 2)
}

fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

/// The 5x7 font: eight rows of a glyph, top row in the high byte, the leftmost column in bit 4
/// of each row. Rows 0 to 6 stand on the baseline; row 7 is the descender of g, j, p, q, y, ','.
const FONT: &[(char, u64)] = &[
    (' ', 0),
    ('0', 0x0E11_1315_1911_0E00),
    ('1', 0x040C_0404_0404_0E00),
    ('2', 0x0E11_0102_0408_1F00),
    ('3', 0x1F02_0402_0111_0E00),
    ('4', 0x0206_0A12_1F02_0200),
    ('5', 0x1F10_1E01_0111_0E00),
    ('6', 0x0608_101E_1111_0E00),
    ('7', 0x1F01_0204_0808_0800),
    ('8', 0x0E11_110E_1111_0E00),
    ('9', 0x0E11_110F_0102_0C00),
    ('A', 0x0E11_1111_1F11_1100),
    ('B', 0x1E11_111E_1111_1E00),
    ('C', 0x0E11_1010_1011_0E00),
    ('D', 0x1C12_1111_1112_1C00),
    ('E', 0x1F10_101E_1010_1F00),
    ('F', 0x1F10_101E_1010_1000),
    ('G', 0x0E11_1017_1111_0F00),
    ('H', 0x1111_111F_1111_1100),
    ('I', 0x0E04_0404_0404_0E00),
    ('J', 0x0702_0202_0212_0C00),
    ('K', 0x1112_1418_1412_1100),
    ('L', 0x1010_1010_1010_1F00),
    ('M', 0x111B_1515_1111_1100),
    ('N', 0x1111_1915_1311_1100),
    ('O', 0x0E11_1111_1111_0E00),
    ('P', 0x1E11_111E_1010_1000),
    ('Q', 0x0E11_1111_1512_0D00),
    ('R', 0x1E11_111E_1412_1100),
    ('S', 0x0F10_100E_0101_1E00),
    ('T', 0x1F04_0404_0404_0400),
    ('U', 0x1111_1111_1111_0E00),
    ('V', 0x1111_1111_110A_0400),
    ('W', 0x1111_1115_1515_0A00),
    ('X', 0x1111_0A04_0A11_1100),
    ('Y', 0x1111_110A_0404_0400),
    ('Z', 0x1F01_0204_0810_1F00),
    ('a', 0x0000_0E01_0F11_0F00),
    ('b', 0x1010_1619_1111_1E00),
    ('c', 0x0000_0E10_1011_0E00),
    ('d', 0x0101_0D13_1111_0F00),
    ('e', 0x0000_0E11_1F10_0E00),
    ('f', 0x0609_081C_0808_0800),
    ('g', 0x0000_0F11_110F_010E),
    ('h', 0x1010_1619_1111_1100),
    ('i', 0x0400_0C04_0404_0E00),
    ('j', 0x0200_0602_0202_120C),
    ('k', 0x1010_1214_1814_1200),
    ('l', 0x0C04_0404_0404_0E00),
    ('m', 0x0000_1A15_1511_1100),
    ('n', 0x0000_1619_1111_1100),
    ('o', 0x0000_0E11_1111_0E00),
    ('p', 0x0000_1E11_111E_1010),
    ('q', 0x0000_0F11_110F_0101),
    ('r', 0x0000_1619_1010_1000),
    ('s', 0x0000_0E10_0E01_1E00),
    ('t', 0x0808_1C08_0809_0600),
    ('u', 0x0000_1111_1113_0D00),
    ('v', 0x0000_1111_110A_0400),
    ('w', 0x0000_1111_1515_0A00),
    ('x', 0x0000_110A_040A_1100),
    ('y', 0x0000_1111_110F_010E),
    ('z', 0x0000_1F02_0408_1F00),
    ('.', 0x0000_0000_000C_0C00),
    (',', 0x0000_0000_000C_0408),
    ('-', 0x0000_001F_0000_0000),
    ('+', 0x0004_041F_0404_0000),
    ('=', 0x0000_1F00_1F00_0000),
    ('(', 0x0204_0808_0804_0200),
    (')', 0x0804_0202_0204_0800),
    (':', 0x000C_0C00_0C0C_0000),
    ('/', 0x0001_0204_0810_0000),
    ('<', 0x0204_0810_0804_0200),
    ('>', 0x0804_0201_0204_0800),
    ('_', 0x0000_0000_0000_1F00),
    ('%', 0x1819_0204_0813_0300),
    ('\'', 0x0C04_0800_0000_0000),
    ('*', 0x0004_150E_1504_0000),
    ('?', 0x0E11_0102_0400_0400),
];

fn glyph(c: char) -> Option<u64> {
    FONT.iter().find(|g| g.0 == c).map(|g| g.1)
}

/// Draws `text` in the 5x7 font at `scale` pixels per font pixel, its baseline through `at`
/// (or, `vertical`, turned a quarter counter-clockwise about `at`, reading upwards).
fn draw_text(pixmap: &mut Pixmap, at: (f64, f64), text: &str, anchor: Anchor, vertical: bool, colour: Rgb, scale: u32) {
    let k = scale as i64;
    let n = text.chars().count() as i64;
    let width = if n == 0 { 0 } else { n * 6 * k - k };
    let shift = match anchor {
        Anchor::Start => 0,
        Anchor::Middle => -(width / 2),
        Anchor::End => -width,
    };
    let (ox, oy) = (at.0.round() as i64, at.1.round() as i64);
    let paint = paint(colour, false);
    for (i, c) in text.chars().enumerate() {
        let bits = glyph(c).or_else(|| glyph('?')).unwrap_or(0);
        let pen = shift + i as i64 * 6 * k;
        for row in 0..8i64 {
            let line = (bits >> (56 - 8 * row)) & 0x1F;
            let mut col = 0;
            while col < 5 {
                if line & (0x10 >> col) == 0 {
                    col += 1;
                    continue;
                }
                let start = col;
                while col < 5 && line & (0x10 >> col) != 0 {
                    col += 1;
                }
                // The run, as offsets from the pen on the baseline, before any turn.
                let (dx, dy, run) = (pen + start * k, (row - 7) * k, (col - start) * k);
                let (x, y, w, h) = if vertical { (ox + dy, oy - dx - run, k, run) } else { (ox + dx, oy + dy, run, k) };
                if let Some(rect) = Rect::from_xywh(x as f32, y as f32, w as f32, h as f32) {
                    pixmap.fill_rect(rect, &paint, Transform::identity(), None);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use regionink_core::Value;

    use super::*;

    /// A record of the unweighted `terms` (R, P, D), its total computed with `weights`.
    fn record(round: u32, terms: [f64; 3], weights: [f64; 3], below_tau: u32) -> RoundRecord {
        let [region, perceptual, density] = terms;
        let total = weights[0] * region + weights[1] * perceptual + weights[2] * density;
        RoundRecord { round, total, region, perceptual, density, zeros: 0, ones: 0, below_tau }
    }

    /// Total from 50 down to about 10 over 80 rounds, density falling fast, region rising slowly.
    fn sample(weights: [f64; 3]) -> Priorities {
        let history = (0..=80)
            .map(|r| {
                let t = r as f64;
                let wr = 5.0 + 3.0 * t / 80.0;
                let wd = 2.0 + 30.0 * (-t / 8.0).exp();
                let wp = (10.0 + 40.0 * (-t / 20.0).exp() - wr - wd).max(0.0);
                let below = (300.0 / (1.0 + (-(t - 30.0) / 8.0).exp())).round() as u32;
                let weighted = [wr, wp, wd];
                let terms = [0, 1, 2].map(|i| if weights[i] == 0.0 { 0.0 } else { weighted[i] / weights[i] });
                record(r, terms, weights, below)
            })
            .collect();
        Priorities { history, weights, alpha: 1.0, ..Priorities::default() }
    }

    fn attr<'a>(element: &'a str, name: &str) -> Option<&'a str> {
        let start = element.find(&format!(" {name}=\""))? + name.len() + 3;
        element[start..].split('"').next()
    }

    fn polylines(svg: &str) -> Vec<&str> {
        svg.match_indices("<polyline").filter_map(|(i, _)| svg[i..].split("/>").next()).collect()
    }

    fn points(element: &str) -> Vec<(f64, f64)> {
        attr(element, "points")
            .unwrap_or("")
            .split_whitespace()
            .filter_map(|p| p.split_once(','))
            .map(|(x, y)| (x.parse().unwrap(), y.parse().unwrap()))
            .collect()
    }

    /// A structural XML check: balanced, properly nested tags and no raw `&` or `<` in text.
    fn check_xml(svg: &str) {
        let body = svg.strip_prefix(r#"<?xml version="1.0" encoding="UTF-8"?>"#).expect("XML declaration");
        let mut stack: Vec<String> = Vec::new();
        let mut rest = body;
        while let Some(open) = rest.find('<') {
            let text = &rest[..open];
            assert!(!text.contains('>'), "stray > in {text:?}");
            for (i, _) in text.match_indices('&') {
                let entity = &text[i..];
                assert!(
                    ["&amp;", "&lt;", "&gt;", "&quot;", "&apos;"].iter().any(|e| entity.starts_with(e)),
                    "raw & in {text:?}"
                );
            }
            let close = rest[open..].find('>').expect("unclosed tag") + open;
            let tag = &rest[open + 1..close];
            assert!(!tag.contains('<'), "< inside tag {tag:?}");
            assert_eq!(tag.matches('"').count() % 2, 0, "unbalanced quotes in {tag:?}");
            if let Some(name) = tag.strip_prefix('/') {
                assert_eq!(stack.pop().as_deref(), Some(name), "mismatched </{name}>");
            } else if !tag.ends_with('/') {
                stack.push(tag.split_whitespace().next().unwrap_or("").to_string());
            }
            rest = &rest[close + 1..];
        }
        assert!(rest.trim().is_empty());
        assert!(stack.is_empty(), "unclosed {stack:?}");
        assert!(body.trim_start().starts_with("<svg "));
    }

    #[test]
    fn svg_is_xml_with_one_polyline_per_series() {
        let svg = loss_svg(&sample([1.0, 0.5, 2.0]), 960, 540, false);
        check_xml(&svg);
        assert!(svg.contains(r#"viewBox="0 0 960 540""#) && svg.contains(r#"font-family="sans-serif""#));
        let keys: Vec<_> = polylines(&svg).iter().filter_map(|p| attr(p, "data-series")).collect();
        assert_eq!(keys, ["region", "perceptual", "density", "total", "below_tau"]);
        for label in ["total S", "w1 R (region)", "w2 P (perceptual)", "w3 D (density)", "z below tau", ">round<"] {
            assert!(svg.contains(label), "{label}");
        }
        assert!(svg.contains(">objective</text>") && svg.contains(">count</text>"));

        let svg = loss_svg(&sample([1.0, 0.0, 2.0]), 960, 540, false);
        check_xml(&svg);
        let keys: Vec<_> = polylines(&svg).iter().filter_map(|p| attr(p, "data-series")).collect();
        assert_eq!(keys, ["region", "density", "total", "below_tau"]);
        assert!(!svg.contains("w2 P (perceptual)"));
    }

    #[test]
    fn series_points_are_monotone_in_round_and_inside_their_panel() {
        let mut p = sample([1.0, 0.5, 2.0]);
        p.history.reverse();
        let chart = Chart::build(&p, 960, 540, false);
        let main = chart.main.unwrap();
        let svg = chart.svg();
        for line in polylines(&svg) {
            let pts = points(line);
            assert_eq!(pts.len(), 81, "{line}");
            assert!(pts.windows(2).all(|w| w[0].0 < w[1].0), "x increasing: {line}");
            if attr(line, "data-series") != Some("below_tau") {
                let inside = |&(x, y): &(f64, f64)| {
                    (main.left..=main.right).contains(&x) && (main.top - 0.01..=main.bottom + 0.01).contains(&y)
                };
                assert!(pts.iter().all(inside), "{line}");
            }
        }
        let total = polylines(&svg).into_iter().find(|l| attr(l, "data-series") == Some("total")).unwrap();
        let pts = points(total);
        assert!(pts[0].1 < pts[80].1, "the falling total is drawn falling (y down)");
    }

    #[test]
    fn png_decodes_to_its_size_with_the_series_drawn() {
        let p = sample([1.0, 0.5, 2.0]);
        let bytes = loss_png(&p, 960, 540, false).unwrap();
        let img = image::load_from_memory_with_format(&bytes, image::ImageFormat::Png).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (960, 540));
        let main = Chart::build(&p, 960, 540, false).main.unwrap();
        let (mut ink, mut blue, mut green) = (0, 0, 0);
        for y in (main.top as u32 + 2)..(main.bottom as u32 - 1) {
            for x in (main.left as u32 + 2)..(main.right as u32 - 1) {
                let [r, g, b] = img.get_pixel(x, y).0;
                ink += usize::from(r < 60 && g < 60 && b < 60);
                blue += usize::from(b > 150 && r < 60);
                green += usize::from(g > 120 && r < 60 && b < 140);
            }
        }
        assert!(ink > 200 && blue > 200 && green > 200, "ink {ink}, blue {blue}, green {green}");
        let small = loss_png(&p, 64, 64, true).unwrap();
        let small = image::load_from_memory_with_format(&small, image::ImageFormat::Png).unwrap();
        assert_eq!((small.width(), small.height()), (64, 64));
    }

    #[test]
    fn awkward_histories_do_not_panic() {
        let empty = Priorities { weights: [1.0, 1.0, 1.0], ..Priorities::default() };
        let svg = loss_svg(&empty, 960, 540, false);
        check_xml(&svg);
        assert!(svg.contains(">no rounds</text>") && !svg.contains("<polyline"));
        assert!(loss_png(&empty, 960, 540, true).is_ok());

        let w = [1.0, 1.0, 1.0];
        let one = Priorities { history: vec![record(0, [1.0, 2.0, 3.0], w, 0)], weights: w, ..Priorities::default() };
        let svg = loss_svg(&one, 960, 540, false);
        check_xml(&svg);
        assert_eq!(svg.matches("<polyline").count(), 5);
        assert_eq!(svg.matches("<circle").count(), 5, "a lone point is drawn as a dot");
        assert!(loss_png(&one, 960, 540, false).is_ok());

        let mut nan = sample(w);
        nan.history[3].total = f64::NAN;
        nan.history[4].density = f64::INFINITY;
        nan.history[5].region = -f64::INFINITY;
        nan.history[6].perceptual = 1e305;
        for log in [false, true] {
            let svg = loss_svg(&nan, 960, 540, log);
            check_xml(&svg);
            assert!(!svg.to_lowercase().contains("nan") && !svg.contains("inf"), "{svg}");
            let lens: Vec<_> = polylines(&svg).iter().map(|l| points(l).len()).collect();
            assert_eq!(lens, [80, 80, 80, 80, 81]);
            assert!(loss_png(&nan, 960, 540, log).is_ok());
        }

        let constant = Priorities {
            history: (0..5).map(|r| record(r, [2.0; 3], w, 7)).collect(),
            weights: w,
            ..Priorities::default()
        };
        let svg = loss_svg(&constant, 960, 540, false);
        let ys: Vec<f64> = points(polylines(&svg)[3]).iter().map(|p| p.1).collect();
        assert!(ys.iter().all(|y| y.is_finite()));

        let negative = Priorities {
            history: (0..10).map(|r| record(r, [-(r as f64), 1.0, 0.5 * r as f64], [2.0, -1.0, 1.0], r)).collect(),
            weights: [2.0, -1.0, 1.0],
            ..Priorities::default()
        };
        let svg = loss_svg(&negative, 300, 200, false);
        check_xml(&svg);
        assert!(svg.contains(">-"), "negative tick labels");
        let log = loss_svg(&negative, 300, 200, true);
        check_xml(&log);
        assert!(loss_png(&negative, 64, 8192, true).is_ok());

        let nan_weights = Priorities { weights: [f64::NAN, 0.0, 1.0], ..sample(w) };
        assert_eq!(loss_svg(&nan_weights, 960, 540, false).matches("<polyline").count(), 3);
    }

    #[test]
    fn output_is_byte_identical_across_calls() {
        let p = sample([1.0, 0.5, 2.0]);
        assert_eq!(loss_svg(&p, 800, 400, true), loss_svg(&p, 800, 400, true));
        assert_eq!(loss_png(&p, 800, 400, false).unwrap(), loss_png(&p, 800, 400, false).unwrap());
    }

    #[test]
    fn validate_needs_an_output_and_sane_sizes() {
        let stage = PlotLossStage;
        let issues = stage.validate(&PlotLossParams::default());
        assert_eq!(issues.len(), 1);
        assert_eq!(issues[0].param, "svg");
        let ok = PlotLossParams { png: "loss.png".into(), ..PlotLossParams::default() };
        assert!(stage.validate(&ok).is_empty());
        let bad = PlotLossParams { svg: "a.svg".into(), width: 10, height: 9000, ..PlotLossParams::default() };
        let params: Vec<_> = stage.validate(&bad).into_iter().map(|i| i.param).collect();
        assert_eq!(params, ["width", "height"]);
        let same = PlotLossParams { svg: "a".into(), png: "a".into(), ..PlotLossParams::default() };
        assert_eq!(stage.validate(&same)[0].param, "png");
        assert!(stage.outputs(&ok).is_empty());
        assert_eq!(stage.inputs(&ok)[0].kinds, [ValueKind::Priorities]);
    }

    #[test]
    fn run_writes_both_files() {
        let dir = std::env::temp_dir().join(format!("regionink-plot-loss-{}", std::process::id()));
        let ctx = Context::detached("plot", &dir);
        let params =
            PlotLossParams { svg: "out/loss.svg".into(), png: "out/loss.png".into(), ..PlotLossParams::default() };
        let p = sample([1.0, 0.5, 2.0]);
        let inputs: Inputs = [("priorities".to_string(), Value::Priorities(Arc::new(p.clone())))].into();
        PlotLossStage.run(&ctx, &inputs, &params).unwrap();
        assert_eq!(std::fs::read_to_string(dir.join("out/loss.svg")).unwrap(), loss_svg(&p, 960, 540, false));
        assert_eq!(std::fs::read(dir.join("out/loss.png")).unwrap(), loss_png(&p, 960, 540, false).unwrap());
        assert_eq!(ctx.records().writes.len(), 2);
        let _ = std::fs::remove_dir_all(&dir);
    }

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

    #[test]
    fn the_font_covers_every_label() {
        let p = sample([1.0, 0.5, 2.0]);
        let chart = Chart::build(&p, 960, 540, true);
        for item in &chart.items {
            if let Item::Text { text, .. } = item {
                assert!(text.chars().all(|c| glyph(c).is_some()), "{text}");
            }
        }
        assert!(FONT.iter().all(|g| g.1 & 0xE0E0_E0E0_E0E0_E0E0 == 0), "5 columns only");
    }
}
