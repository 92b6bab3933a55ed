//! `plot_loss`: the sink that draws an optimization's history ([`Priorities::history`]) as a line
//! chart, to SVG and/or PNG.
//!
//! Owns what the chart shows: which series are drawn (the weighted terms w1 R, w2 P, w3 D and the
//! total S on one shared y axis, so the parts visibly add up to the total; a term whose weight is
//! 0 is left out), the small panel below them with the count of z below tau, and the layout. The
//! primitives, axes, ticks, font and both renderings are `regionink_draw::chart`'s: the chart is
//! laid out once and rendered twice, by [`loss_svg`] and [`loss_png`], so the two files show the
//! same picture. Both are deterministic.
//!
//! The y axis is linear by default: the weighted terms can be 0 or negative (an ablation, a
//! negative weight), which a log axis cannot show, and only on a linear axis do the parts
//! visibly sum to the total. `log_scale` is there for losses spanning decades; on it, values
//! <= 0 are skipped like NaN and infinities.

use regionink_core::stage::{typed_input, write_sink};
use regionink_core::{
    Context, Inputs, Outputs, ParamIssue, Params, PortSpec, Priorities, RoundRecord, Stage, StageError, ValueKind,
};
use regionink_draw::chart::{
    Anchor, Axis, Chart, INK, MUTED, Metrics, Panel, Rgb, Tick, linear_axis, short_number, usable, value_axis,
};
use serde::{Deserialize, Serialize};

/// The smallest width or height of a plot, in pixels.
pub const MIN_SIDE: u32 = 64;
/// The largest width or height of a plot, in pixels.
pub const MAX_SIDE: u32 = 8192;

/// Parameters of `plot_loss`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Params)]
#[serde(default, deny_unknown_fields)]
pub struct PlotLossParams {
    /// output SVG file, relative to the graph folder (empty: none; set svg or png)
    #[param(writes = "SVG")]
    pub svg: String,
    /// output PNG file, relative to the graph folder (empty: none; set svg or png)
    #[param(writes = "PNG")]
    pub png: String,
    /// plot width in pixels, 64 to 8192
    pub width: u32,
    /// plot height in pixels, 64 to 8192
    pub height: u32,
    /// logarithmic y axis for the objective; values <= 0 are not drawn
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
        "Plots an optimization's history against the round: the total S and the weighted terms w1 R, w2 P, w3 D \
         on one axis (a term with weight 0 is left out), with the count of z below tau in a panel below; as SVG \
         and/or PNG. An empty history gives a plot saying `no rounds`."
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
        vec![PortSpec::new("priorities", ValueKind::Priorities, "the optimization whose history to plot")]
    }
    fn run(&self, ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let priorities = typed_input::<regionink_core::Priorities>(inputs, "priorities")?;
        if priorities.history.is_empty() {
            ctx.warn("the optimization history is empty: the plot says `no rounds`");
        }
        let chart = LossChart::build(priorities, p.width, p.height, p.log_scale).chart;
        if !p.svg.trim().is_empty() {
            write_sink(ctx, &p.svg, || Ok(chart.svg().into_bytes()))?;
        }
        if !p.png.trim().is_empty() {
            write_sink(ctx, &p.png, || chart.png())?;
        }
        Ok(Outputs::new())
    }
}

/// The plot of `p`'s history as an SVG document, `width` x `height` pixels (each clamped to
/// [`MIN_SIDE`, `MAX_SIDE`]); `log_scale` makes the objective's axis logarithmic.
pub fn loss_svg(p: &Priorities, width: u32, height: u32, log_scale: bool) -> String {
    LossChart::build(p, width, height, log_scale).chart.svg()
}

/// The plot of [`loss_svg`] drawn as an opaque RGB PNG. Fails only when the picture cannot be
/// allocated or encoded.
pub fn loss_png(p: &Priorities, width: u32, height: u32, log_scale: bool) -> Result<Vec<u8>, String> {
    LossChart::build(p, width, height, log_scale).chart.png()
}

// Okabe-Ito colours: distinct for the common colour-vision deficiencies.
const TOTAL: Rgb = Rgb(0, 0, 0);
const REGION: Rgb = Rgb(0x00, 0x72, 0xb2);
const PERCEPTUAL: Rgb = Rgb(0xe6, 0x9f, 0x00);
const DENSITY: Rgb = Rgb(0x00, 0x9e, 0x73);
const BELOW_TAU: Rgb = Rgb(0xcc, 0x79, 0xa7);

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
struct LossChart {
    chart: Chart,
    /// The objective's panel (absent for an empty history; the tests check the series lie in it).
    #[cfg_attr(not(test), allow(dead_code))]
    main: Option<Panel>,
}

impl LossChart {
    fn build(p: &Priorities, width: u32, height: u32, log_scale: bool) -> Self {
        let (width, height) = (width.clamp(MIN_SIDE, MAX_SIDE), height.clamp(MIN_SIDE, MAX_SIDE));
        let scale = (width / 440).min(height / 250).clamp(1, 8);
        let m = Metrics::new(scale);
        let (w, h) = (width as f64, height as f64);
        let mut chart = Chart::new(width, height, scale);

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
            return Self { chart, main: None };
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
        Self { chart, main: Some(main) }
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
        Priorities { history, weights, ..Priorities::default() }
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
        let chart = LossChart::build(&p, 960, 540, false);
        let main = chart.main.unwrap();
        let svg = chart.chart.svg();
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
        let main = LossChart::build(&p, 960, 540, false).main.unwrap();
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
    fn the_font_covers_every_label() {
        let p = sample([1.0, 0.5, 2.0]);
        let chart = LossChart::build(&p, 960, 540, true).chart;
        for item in &chart.items {
            if let regionink_draw::chart::Item::Text { text, .. } = item {
                assert!(text.chars().all(|c| regionink_draw::font::glyph(c).is_some()), "{text}");
            }
        }
    }
}
