//! The stages `optimize` and the picture `priorities_image`.

use std::sync::Arc;

use regionink_core::stage::{input, outputs, require_in_range};
use regionink_core::{
    Context, Inputs, Outputs, ParamDoc, ParamIssue, PlanarMap, PortSpec, PriorityIndex, Stage, StageError, Value,
    ValueKind,
};
use regionink_planar::debug::stroke_curves;
use regionink_planar::simplified::{opaque_image, priorities_in, white_pixmap};
use regionink_planar::threshold::kept_curves;
use serde::{Deserialize, Serialize};

use crate::optimizer::{OptimizeParams, optimize};

fn map_in(inputs: &Inputs) -> Result<&Arc<PlanarMap>, StageError> {
    input(inputs, "map")?.as_planar_map().ok_or_else(|| StageError::new("input `map` is not a PlanarMap"))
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
        "Optimizes a keep-priority z per variable of a prefiltered planar map (SPEC 5): S = w1 R + w2 P + w3 D, \
         R the cost of merging regions (max-product closure, path subgradient), P a perceptual distance to the \
         original drawing (normalized Laplacian pyramid), D the density of oriented, blurred strokes; Adam (or \
         gradient descent), rounds x steps, intermittent thresholding after each round. Outputs the final z and \
         the terms per round."
    }
    fn param_docs(&self) -> Vec<ParamDoc> {
        vec![
            ParamDoc::opt(
                "alpha",
                "scale in px (default: the prefilter's, carried in the map; 35 for a map not prefiltered; a value \
                 that contradicts the map's is an error)",
            ),
            ParamDoc::opt("v", "stroke-width threshold of D in px: a lone line this wide costs nothing (default 1)"),
            ParamDoc::opt("w1", "weight of R, the region-merging cost (default 1000)"),
            ParamDoc::opt("w2", "weight of P, the perceptual distance (default 0.1)"),
            ParamDoc::opt("w3", "weight of D, the density cost (default 10)"),
            ParamDoc::opt("b", "normalized depth of the background in R (default 1; objects span 0 to 1)"),
            ParamDoc::opt("rounds", "rounds, each ended by intermittent thresholding (default 80)"),
            ParamDoc::opt("steps", "steps per round (default 5)"),
            ParamDoc::opt("optimizer", "Adam | GradientDescent (default Adam)"),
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
        if let Some(alpha) = p.alpha {
            require_in_range(&mut issues, "alpha", alpha, 0.5, 1e4);
        }
        require_in_range(&mut issues, "v", p.v, 1e-3, 1e3);
        for (name, w) in [("w1", p.w1), ("w2", p.w2), ("w3", p.w3)] {
            require_in_range(&mut issues, name, w, 0.0, 1e12);
        }
        require_in_range(&mut issues, "b", p.b, -10.0, 10.0);
        require_in_range(&mut issues, "learning_rate", p.learning_rate, 0.0, 1e6);
        require_in_range(&mut issues, "stroke_width", p.stroke_width, 0.05, 100.0);
        require_in_range(&mut issues, "decide_from", p.decide_from, 0.0, 1.0);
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
        "Draws a planar map's curves with their optimized priorities as opacity, black on white (paper figure \
         10's way of showing z before thresholding)."
    }
    fn param_docs(&self) -> Vec<ParamDoc> {
        vec![ParamDoc::opt("width", "stroke width in px (default 1)")]
    }
    fn validate(&self, p: &Self::Params) -> Vec<ParamIssue> {
        let mut issues = Vec::new();
        require_in_range(&mut issues, "width", f64::from(p.width), 0.05, 100.0);
        issues
    }
    fn inputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![
            PortSpec::new("map", ValueKind::PlanarMap, "the map the priorities were optimized on"),
            PortSpec::new("priorities", ValueKind::Priorities, "the priorities"),
        ]
    }
    fn outputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("image", ValueKind::Image, "the picture, RGBA")]
    }
    fn run(&self, _ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let (map, pr) = (map_in(inputs)?, priorities_in(inputs)?);
        kept_curves(map, pr, 0.0)?;
        let mut pixmap = white_pixmap(map.width, map.height)?;
        let z = |i: usize| match pr.index {
            PriorityIndex::Variables => pr.z[map.curves[i].variable as usize],
            PriorityIndex::Curves => pr.z[i],
        };
        let ink = |i: usize| {
            let a = z(i).clamp(0.0, 1.0);
            (a > 0.0).then(|| [0, 0, 0, (a * 255.0).round() as u8])
        };
        stroke_curves(&mut pixmap, map, p.width, &ink);
        Ok(outputs([("image", opaque_image(pixmap))]))
    }
}
