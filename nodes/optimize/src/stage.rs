//! The stages: `optimize`, `threshold`, and the pictures `simplified_image` and
//! `priorities_image`.

use std::sync::Arc;

use regionink_core::stage::{input, outputs};
use regionink_core::{
    Buffers, Context, Image, ImageData, Inputs, Outputs, ParamDoc, ParamIssue, PlanarMap, PortSpec, Priorities,
    PriorityIndex, Simplified, Stage, StageError, Value, ValueKind,
};
use serde::{Deserialize, Serialize};
use tiny_skia::{LineCap, LineJoin, Paint, PathBuilder, Pixmap, Stroke, Transform};

use crate::optimizer::{LOW, OptimizeParams, optimize};
use crate::threshold::threshold;

fn map_in(inputs: &Inputs) -> Result<&Arc<PlanarMap>, StageError> {
    input(inputs, "map")?.as_planar_map().ok_or_else(|| StageError::new("input `map` is not a PlanarMap"))
}
fn priorities_in(inputs: &Inputs) -> Result<&Arc<Priorities>, StageError> {
    input(inputs, "priorities")?.as_priorities().ok_or_else(|| StageError::new("input `priorities` is not Priorities"))
}
fn buffers_in(inputs: &Inputs) -> Result<&Arc<Buffers>, StageError> {
    input(inputs, "buffers")?.as_buffers().ok_or_else(|| StageError::new("input `buffers` is not Buffers"))
}
fn simplified_in(inputs: &Inputs) -> Result<&Arc<Simplified>, StageError> {
    input(inputs, "simplified")?.as_simplified().ok_or_else(|| StageError::new("input `simplified` is not Simplified"))
}

fn in_range(issues: &mut Vec<ParamIssue>, name: &str, v: f64, lo: f64, hi: f64) {
    if !(v.is_finite() && v >= lo && v <= hi) {
        issues.push(ParamIssue::new(name, format!("must be a finite number in [{lo}, {hi}], got {v}")));
    }
}

/// The `optimize` stage.
pub struct OptimizeStage;

impl Stage for OptimizeStage {
    type Params = OptimizeParams;
    fn name(&self) -> &'static str {
        "optimize"
    }
    fn version(&self) -> u32 {
        1
    }
    fn doc(&self) -> &'static str {
        "Optimises a keep-priority z per variable of a prefiltered planar map (SPEC 5): S = w1 R + w2 P + w3 D, \
         R the cost of merging regions (max-product closure, path subgradient), P a perceptual distance to the \
         original drawing (normalised Laplacian pyramid), D the density of oriented, blurred strokes; Adam (or \
         gradient descent), rounds x steps, intermittent thresholding after each round. Outputs the final z and \
         the terms per round."
    }
    fn param_docs(&self) -> Vec<ParamDoc> {
        vec![
            ParamDoc::opt("alpha", "scale in px, as the prefilter's (default 35)"),
            ParamDoc::opt("v", "stroke-width threshold of D in px: a lone line this wide costs nothing (default 1)"),
            ParamDoc::opt("w1", "weight of R, the region-merging cost (default 1000)"),
            ParamDoc::opt("w2", "weight of P, the perceptual distance (default 0.1)"),
            ParamDoc::opt("w3", "weight of D, the density cost (default 10)"),
            ParamDoc::opt("b", "normalised depth of the background in R (default 1; objects span 0 to 1)"),
            ParamDoc::opt("rounds", "rounds, each ended by intermittent thresholding (default 80)"),
            ParamDoc::opt("steps", "steps per round (default 5)"),
            ParamDoc::opt("optimiser", "Adam | GradientDescent (default Adam)"),
            ParamDoc::opt("learning_rate", "step size (default 0.1)"),
            ParamDoc::opt("seed", "seed of the initial z when the map carries none (default 0)"),
            ParamDoc::opt(
                "ablation",
                "All | NoRegionGrouping (one z per curve, P + D) | PdOnly | DepthOnlyR (R without areas, + D) | \
                 AreaOnlyR (R without depths, + D) (default All; paper figure 9)",
            ),
            ParamDoc::opt("region_gradient", "Path (exact subgradient) | Direct (adjacent pairs only) (default Path)"),
            ParamDoc::opt("stroke_width", "px; width of the strokes P and D see (default 1)"),
            ParamDoc::opt(
                "decide",
                "extension: from decide_from x rounds on, the intermittent thresholds move to 0.5 and what they set \
                 stays set, so lines sharing a dense cluster end at 0 or 1 (default true; false is SPEC 5 exactly)",
            ),
            ParamDoc::opt("decide_from", "fraction of the rounds before the thresholds start moving (default 0.5)"),
        ]
    }
    fn validate(&self, p: &Self::Params) -> Vec<ParamIssue> {
        let mut issues = Vec::new();
        in_range(&mut issues, "alpha", p.alpha, 0.5, 1e4);
        in_range(&mut issues, "v", p.v, 1e-3, 1e3);
        for (name, w) in [("w1", p.w1), ("w2", p.w2), ("w3", p.w3)] {
            in_range(&mut issues, name, w, 0.0, 1e12);
        }
        in_range(&mut issues, "b", p.b, -10.0, 10.0);
        in_range(&mut issues, "learning_rate", p.learning_rate, 0.0, 1e6);
        in_range(&mut issues, "stroke_width", p.stroke_width, 0.05, 100.0);
        in_range(&mut issues, "decide_from", p.decide_from, 0.0, 1.0);
        if p.rounds > 100_000 {
            issues.push(ParamIssue::new("rounds", format!("must be at most 100000, got {}", p.rounds)));
        }
        if p.steps == 0 || p.steps > 10_000 {
            issues.push(ParamIssue::new("steps", format!("must be in [1, 10000], got {}", p.steps)));
        }
        issues
    }
    fn inputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("map", ValueKind::PlanarMap, "the prefiltered planar map, with its initial z")]
    }
    fn outputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("priorities", ValueKind::Priorities, "the final z and the terms per round")]
    }
    fn run(&self, ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let map = map_in(inputs)?;
        if map.z.is_empty() && !map.variables.is_empty() && p.ablation != crate::objective::Ablation::NoRegionGrouping {
            ctx.warn("the map carries no initial z (was it prefiltered?): drawing one from `seed`");
        }
        ctx.progress_length(u64::from(p.rounds));
        let mut on_round = |r: &regionink_core::RoundRecord| {
            ctx.check_cancelled()?;
            ctx.progress_inc(1);
            ctx.progress_message(&format!(
                "S {:.4}  R {:.4}  P {:.4}  D {:.4}  below tau {}",
                r.total, r.region, r.perceptual, r.density, r.below_tau
            ));
            Ok(())
        };
        let priorities = optimize(map, p, &mut on_round)?;
        Ok(outputs([("priorities", Value::Priorities(Arc::new(priorities)))]))
    }
}

/// Parameters of `threshold`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ThresholdParams {
    /// Priorities below this are deleted.
    pub tau: f32,
    /// Seed of the original regions' colours (as `planar_image`'s).
    pub colour_seed: u64,
}

impl Default for ThresholdParams {
    fn default() -> Self {
        Self { tau: LOW, colour_seed: 0 }
    }
}

/// The `threshold` stage.
pub struct ThresholdStage;

impl Stage for ThresholdStage {
    type Params = ThresholdParams;
    fn name(&self) -> &'static str {
        "threshold"
    }
    fn version(&self) -> u32 {
        1
    }
    fn doc(&self) -> &'static str {
        "Thresholds optimised priorities (SPEC 6): deletes every variable below tau, merges the regions a deleted \
         curve separated (transitively), rebuilds the planar map from the kept curves alone and checks that its \
         regions are exactly the merged ones; per region: its original parts, area, depth range, mean normal and \
         the colour of its largest part."
    }
    fn param_docs(&self) -> Vec<ParamDoc> {
        vec![
            ParamDoc::opt("tau", "priorities below this are deleted (default 0.1)"),
            ParamDoc::opt("colour_seed", "seed of the original regions' colours, as planar_image's seed (default 0)"),
        ]
    }
    fn validate(&self, p: &Self::Params) -> Vec<ParamIssue> {
        let mut issues = Vec::new();
        in_range(&mut issues, "tau", f64::from(p.tau), 0.0, 1.0);
        issues
    }
    fn inputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![
            PortSpec::new("map", ValueKind::PlanarMap, "the map the priorities were optimised on"),
            PortSpec::new("priorities", ValueKind::Priorities, "the optimised priorities"),
            PortSpec::new("buffers", ValueKind::Buffers, "the buffers the map was built with (depths, normals)"),
        ]
    }
    fn outputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("simplified", ValueKind::Simplified, "kept curves and merged regions")]
    }
    fn run(&self, _ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let (map, priorities, buffers) = (map_in(inputs)?, priorities_in(inputs)?, buffers_in(inputs)?);
        let s = threshold(map, priorities, buffers, p.tau, p.colour_seed)?;
        Ok(outputs([("simplified", Value::Simplified(Arc::new(s)))]))
    }
}

/// What `simplified_image` draws.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum SimplifiedPicture {
    /// Merged regions in their transferred colours, kept curves in black (paper figure 6c).
    #[default]
    RegionsAndLines,
    /// Merged regions only.
    Regions,
    /// Kept curves, black on white.
    Lines,
}

/// Parameters of `simplified_image`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimplifiedImageParams {
    /// What to draw.
    pub picture: SimplifiedPicture,
}

fn stroke_curves(pixmap: &mut Pixmap, map: &PlanarMap, opacity: &dyn Fn(usize) -> f32, width: f32) {
    let stroke = Stroke { width, line_cap: LineCap::Round, line_join: LineJoin::Round, ..Default::default() };
    for (i, c) in map.curves.iter().enumerate() {
        let a = opacity(i).clamp(0.0, 1.0);
        if a <= 0.0 {
            continue;
        }
        let pts = map.curve_points(c);
        let mut pb = PathBuilder::new();
        pb.move_to(pts[0].x as f32, pts[0].y as f32);
        for q in &pts[1..] {
            pb.line_to(q.x as f32, q.y as f32);
        }
        if c.closed {
            pb.close();
        }
        let Some(path) = pb.finish() else { continue };
        let mut paint = Paint::default();
        paint.set_color_rgba8(0, 0, 0, (a * 255.0).round() as u8);
        paint.anti_alias = true;
        pixmap.stroke_path(&path, &paint, &stroke, Transform::identity(), None);
    }
}

fn to_image(pixmap: Pixmap) -> Value {
    let (w, h) = (pixmap.width(), pixmap.height());
    // Opaque background: premultiplied equals straight alpha.
    Value::Image(Arc::new(Image { width: w, height: h, data: ImageData::Rgba8(pixmap.take()) }))
}

/// Draws a simplified drawing at image resolution.
pub fn simplified_picture(s: &Simplified, which: SimplifiedPicture) -> Result<Pixmap, StageError> {
    let map = &s.map;
    let mut pixmap = Pixmap::new(map.width.max(1), map.height.max(1))
        .ok_or_else(|| StageError::new(format!("cannot allocate a {} x {} picture", map.width, map.height)))?;
    pixmap.fill(tiny_skia::Color::WHITE);
    if which != SimplifiedPicture::Lines {
        let l = &map.labels;
        if !l.labels.is_empty() {
            let (w, h) = (map.width as usize, map.height as usize);
            let scale = f64::from(l.scale);
            let data = pixmap.data_mut();
            for y in 0..h {
                let ly = (((y as f64 + 0.5) * scale) as usize).min(l.height as usize - 1);
                for x in 0..w {
                    let lx = (((x as f64 + 0.5) * scale) as usize).min(l.width as usize - 1);
                    let region = l.labels[ly * l.width as usize + lx] as usize;
                    let [r, g, b] = s.regions.get(region).map_or([255; 3], |r| r.colour);
                    data[(y * w + x) * 4..(y * w + x) * 4 + 4].copy_from_slice(&[r, g, b, 255]);
                }
            }
        }
    }
    if which != SimplifiedPicture::Regions {
        stroke_curves(&mut pixmap, map, &|_| 1.0, 1.0);
    }
    Ok(pixmap)
}

/// The `simplified_image` stage.
pub struct SimplifiedImageStage;

impl Stage for SimplifiedImageStage {
    type Params = SimplifiedImageParams;
    fn name(&self) -> &'static str {
        "simplified_image"
    }
    fn version(&self) -> u32 {
        1
    }
    fn doc(&self) -> &'static str {
        "Draws a simplified drawing at image resolution (paper figure 6c): the merged regions in the colours \
         transferred from their largest original region (the colours planar_image draws the original map in \
         with the same seed) and the kept curves as 1 px black lines."
    }
    fn param_docs(&self) -> Vec<ParamDoc> {
        vec![ParamDoc::opt("picture", "RegionsAndLines | Regions | Lines (default RegionsAndLines)")]
    }
    fn inputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("simplified", ValueKind::Simplified, "the simplified drawing")]
    }
    fn outputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("image", ValueKind::Image, "the picture, RGBA")]
    }
    fn run(&self, _ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let s = simplified_in(inputs)?;
        Ok(outputs([("image", to_image(simplified_picture(s, p.picture)?))]))
    }
}

/// Parameters of `priorities_image`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PrioritiesImageParams {
    /// Stroke width in px.
    pub width: f32,
}

impl Default for PrioritiesImageParams {
    fn default() -> Self {
        Self { width: 1.0 }
    }
}

/// The `priorities_image` stage.
pub struct PrioritiesImageStage;

impl Stage for PrioritiesImageStage {
    type Params = PrioritiesImageParams;
    fn name(&self) -> &'static str {
        "priorities_image"
    }
    fn version(&self) -> u32 {
        1
    }
    fn doc(&self) -> &'static str {
        "Draws a planar map's curves with their optimised priorities as opacity, black on white (paper figure \
         10's way of showing z before thresholding)."
    }
    fn param_docs(&self) -> Vec<ParamDoc> {
        vec![ParamDoc::opt("width", "stroke width in px (default 1)")]
    }
    fn validate(&self, p: &Self::Params) -> Vec<ParamIssue> {
        let mut issues = Vec::new();
        in_range(&mut issues, "width", f64::from(p.width), 0.05, 100.0);
        issues
    }
    fn inputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![
            PortSpec::new("map", ValueKind::PlanarMap, "the map the priorities were optimised on"),
            PortSpec::new("priorities", ValueKind::Priorities, "the priorities"),
        ]
    }
    fn outputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("image", ValueKind::Image, "the picture, RGBA")]
    }
    fn run(&self, _ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let (map, pr) = (map_in(inputs)?, priorities_in(inputs)?);
        crate::threshold::kept_curves(map, pr, 0.0)?;
        let mut pixmap = Pixmap::new(map.width.max(1), map.height.max(1))
            .ok_or_else(|| StageError::new(format!("cannot allocate a {} x {} picture", map.width, map.height)))?;
        pixmap.fill(tiny_skia::Color::WHITE);
        let z = |i: usize| match pr.index {
            PriorityIndex::Variables => pr.z[map.curves[i].variable as usize],
            PriorityIndex::Curves => pr.z[i],
        };
        stroke_curves(&mut pixmap, map, &z, p.width);
        Ok(outputs([("image", to_image(pixmap))]))
    }
}
