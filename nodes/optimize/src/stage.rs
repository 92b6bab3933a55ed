//! The stages `optimize` and the picture `priorities_image`.

use std::sync::Arc;

use regionink_core::stage::{outputs, typed_input};
use regionink_core::{
    Context, Inputs, Outputs, Params, PlanarMap, PortSpec, PriorityIndex, Stage, StageError, Value, ValueKind,
};
use regionink_planar::correspond::{between_keyframes, need_lines};
use regionink_planar::debug::stroke_curves;
use regionink_planar::simplified::{opaque_image, priorities_in, white_pixmap};
use regionink_planar::threshold::kept_curves;
use serde::{Deserialize, Serialize};

use crate::objective::Objective;
use crate::optimizer::{OptimizeParams, run_with_prior};
use crate::temporal::{self, Temporal};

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
        6
    }
    fn doc(&self) -> &'static str {
        "Optimizes a keep-priority z per variable of a prefiltered planar map (SPEC 5): S = w1 R + w2 P + w3 D, \
         R the cost of merging regions (max-product closure, path subgradient), P a perceptual distance to the \
         original drawing (normalized Laplacian pyramid), D the density of oriented, blurred strokes; Adam (or \
         gradient descent), rounds x steps, intermittent thresholding after each round. Outputs the final z and \
         the terms per round. Over a shot, `keyframe_stride` keeps it coherent (SPEC 9): frame 0 is optimized \
         alone, every other keyframe keeps what the keyframe before it drew (`hold_at_keyframes`), and a frame \
         between two keyframes what they drew (`hold_between_keyframes`), on the same mesh edges, matched \
         through the lines the curves lie on (the `lines` input); only the rest is optimized there. What a \
         keyframe drew is read as the `threshold` after it keeps it (`keyframe_tau`, silhouettes before details)."
    }
    fn inputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![
            PortSpec::new("map", ValueKind::PlanarMap, "the prefiltered planar map, with its initial z"),
            regionink_planar::correspond::lines_port(),
        ]
    }
    fn keyframes(&self, p: &Self::Params, frame: i64) -> Vec<i64> {
        keyframes_of(p, frame)
    }
    fn outputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("priorities", ValueKind::Priorities, "the final z and the terms per round")]
    }
    fn run(&self, ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let map = map_in(inputs)?;
        if map.z.is_empty() && !map.variables.is_empty() && p.ablation != crate::objective::Ablation::NoRegionGrouping {
            ctx.warn("the map carries no initial z (was it prefiltered?): drawing one from `seed`");
        }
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
        let objective = Objective::new(map, p.settings_for(map)?);
        let (prior, curve_prior) = priors_of(ctx, inputs, map, p)?;
        if !prior.prior.is_empty() {
            ctx.progress_message(&format!("{} of {} priorities have a prior", prior.covered(), prior.prior.len()));
        }
        // A frame that holds its keyframes' decisions optimizes only what they do not cover, on a
        // shorter schedule of the same shape.
        let between = OptimizeParams { rounds: p.rounds_between_keyframes.min(p.rounds), ..p.clone() };
        let schedule = if prior.hold { &between } else { p };
        ctx.progress_length(u64::from(schedule.rounds));
        let mut priorities = run_with_prior(map, &objective, schedule, &prior, &mut on_round)?;
        priorities.prior = nan_for_none(&prior.prior);
        priorities.curve_prior = nan_for_none(&curve_prior);
        Ok(outputs([("priorities", Value::Priorities(Arc::new(priorities)))]))
    }
}

/// The keyframes `optimize` reads at `frame`: chained from frame 0 every `keyframe_stride` frames.
fn keyframes_of(p: &OptimizeParams, frame: i64) -> Vec<i64> {
    if p.keyframe_stride == 0 { Vec::new() } else { regionink_core::chained_keyframes(frame, p.keyframe_stride) }
}

/// The priors of this frame from the keyframes the engine handed over, per priority (the
/// temporal term's) and per curve; none at frame 0 or without `keyframe_stride`.
fn priors_of(
    ctx: &Context,
    inputs: &Inputs,
    map: &PlanarMap,
    p: &OptimizeParams,
) -> Result<(Temporal, Vec<Option<f32>>), StageError> {
    let keyframes = ctx.keyframes();
    let frame = ctx.frame().frame;
    let asked = keyframes_of(p, frame);
    if asked.is_empty() {
        return Ok((Temporal::default(), Vec::new()));
    }
    let lines: &Arc<regionink_core::Lines> = typed_input(inputs, "lines").map_err(|_| need_lines())?;
    let handed: Vec<i64> = keyframes.iter().map(|k| k.frame).collect();
    let t = between_keyframes(frame, &asked, &handed)?;
    let curve_pieces = temporal::curve_pieces(map, lines);
    let pieces = match p.ablation.index() {
        PriorityIndex::Variables => temporal::by_variable(map, &curve_pieces),
        PriorityIndex::Curves => curve_pieces.clone(),
    };
    let (mut priors, mut curve_priors) = (Vec::with_capacity(2), Vec::with_capacity(2));
    for k in keyframes {
        let (Ok(key_map), Ok(key_lines)) =
            (typed_input::<PlanarMap>(&k.inputs, "map"), typed_input::<regionink_core::Lines>(&k.inputs, "lines"))
        else {
            return Err(need_lines());
        };
        // What the keyframe decided, curve by curve (its own priors included), as the threshold
        // after it keeps them.
        let decided = temporal::kept_at_keyframe(key_map, priorities_in(&k.outputs)?, p.keyframe_tau)?;
        let key_pieces = temporal::curve_pieces(key_map, key_lines);
        priors.push(temporal::keyframe_prior(&pieces, &key_pieces, &decided));
        curve_priors.push(temporal::keyframe_prior(&curve_pieces, &key_pieces, &decided));
    }
    let between = |of: &[Vec<Option<f32>>]| match of {
        [first, second] => temporal::decided(&temporal::interpolate(first, second, t)),
        [previous] => temporal::decided(previous),
        _ => unreachable!("chained_keyframes asks for one or two"),
    };
    let hold = match handed.len() {
        1 => p.hold_at_keyframes,
        _ => p.hold_between_keyframes,
    };
    Ok((Temporal { prior: between(&priors), hold }, between(&curve_priors)))
}

fn nan_for_none(prior: &[Option<f32>]) -> Vec<f32> {
    prior.iter().map(|p| p.unwrap_or(f32::NAN)).collect()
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
