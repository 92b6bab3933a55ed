//! The stages `optimize` and the picture `priorities_image`.

use std::sync::Arc;

use regionink_core::stage::{outputs, typed_input};
use regionink_core::{
    Context, Inputs, Outputs, Params, PlanarMap, PortSpec, PriorityIndex, Stage, StageError, Value, ValueKind,
};
use regionink_planar::debug::stroke_curves;
use regionink_planar::simplified::{opaque_image, priorities_in, white_pixmap};
use regionink_planar::threshold::kept_curves;
use serde::{Deserialize, Serialize};

use crate::optimizer::{OptimizeParams, optimize};

fn map_in(inputs: &Inputs) -> Result<&Arc<PlanarMap>, StageError> {
    typed_input(inputs, "map")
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
        // Rounds skipped or left out by `stop_when_done` advance the bar too.
        let mut shown = 0;
        let mut on_round = |r: &regionink_core::RoundRecord| {
            ctx.check_cancelled()?;
            ctx.progress_inc(u64::from(r.round.saturating_sub(shown)));
            shown = r.round;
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
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Params)]
#[serde(default, deny_unknown_fields)]
pub struct PrioritiesImageParams {
    /// stroke width in px
    #[param(min = 0.05, max = 100.0)]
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
