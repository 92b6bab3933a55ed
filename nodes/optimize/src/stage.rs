//! The stages `optimize` and the picture `priorities_image`.

use std::sync::Arc;

use regionink_core::stage::{outputs, typed_input};
use regionink_core::{
    Context, Inputs, Outputs, Params, PlanarMap, PortSpec, PriorityIndex, Stage, StageError, Value, ValueKind,
};
use regionink_planar::correspond::{MIXED_PX, SegmentGrid, between_keyframes, need_lines, segment_pieces};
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
    // 9: keyframes read segment by segment, as their threshold draws them.
    fn version(&self) -> u32 {
        9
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
        let Priors { temporal: prior, curve: curve_prior, part: part_prior } = priors_of(ctx, inputs, map, p)?;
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
        priorities.part_prior = part_prior;
        Ok(outputs([("priorities", Value::Priorities(Arc::new(priorities)))]))
    }
}

/// The keyframes `optimize` reads at `frame`: chained from frame 0 every `keyframe_stride` frames.
fn keyframes_of(p: &OptimizeParams, frame: i64) -> Vec<i64> {
    if p.keyframe_stride == 0 { Vec::new() } else { regionink_core::chained_keyframes(frame, p.keyframe_stride) }
}

/// The priors of this frame from the keyframes the engine handed over, per priority (the
/// temporal term's) and per curve; none at frame 0 or without `keyframe_stride`.
fn priors_of(ctx: &Context, inputs: &Inputs, map: &PlanarMap, p: &OptimizeParams) -> Result<Priors, StageError> {
    let keyframes = ctx.keyframes();
    let frame = ctx.frame().frame;
    let asked = keyframes_of(p, frame);
    if asked.is_empty() {
        return Ok(Priors::default());
    }
    let lines: &Arc<regionink_core::Lines> = typed_input(inputs, "lines").map_err(|_| need_lines())?;
    let handed: Vec<i64> = keyframes.iter().map(|k| k.frame).collect();
    let t = between_keyframes(frame, &asked, &handed)?;
    // Each curve's pieces looked up once, segment by segment: the per-segment bags give the
    // priors of curves' parts, and flattened per curve the curves' own.
    let grid = SegmentGrid::new(lines);
    let segment_bags: Vec<Vec<Vec<temporal::Piece>>> =
        map.curves.iter().map(|c| segment_pieces(&grid, &map.vertices, c)).collect();
    let curve_pieces: Vec<Vec<temporal::Piece>> = segment_bags.iter().map(|s| s.concat()).collect();
    let flat_bags: Vec<Vec<temporal::Piece>> = segment_bags.into_iter().flatten().collect();
    let pieces = match p.ablation.index() {
        PriorityIndex::Variables => temporal::by_variable(map, &curve_pieces),
        PriorityIndex::Curves => curve_pieces.clone(),
    };
    let (mut priors, mut curve_priors) = (Vec::with_capacity(2), Vec::with_capacity(2));
    let mut segment_priors = Vec::with_capacity(2);
    for k in keyframes {
        let (Ok(key_map), Ok(key_lines)) =
            (typed_input::<PlanarMap>(&k.inputs, "map"), typed_input::<regionink_core::Lines>(&k.inputs, "lines"))
        else {
            return Err(need_lines());
        };
        // What the keyframe drew, segment by segment (its own priors included), as the threshold
        // after it draws them.
        let (key_pieces, decided) =
            temporal::drawn_at_keyframe(key_map, key_lines, priorities_in(&k.outputs)?, p.keyframe_tau)?;
        priors.push(temporal::keyframe_prior(&pieces, &key_pieces, &decided));
        curve_priors.push(temporal::keyframe_prior(&curve_pieces, &key_pieces, &decided));
        segment_priors.push(temporal::keyframe_prior(&flat_bags, &key_pieces, &decided));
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
    Ok(Priors {
        temporal: Temporal { prior: between(&priors), hold },
        curve: between(&curve_priors),
        part: part_priors(map, &between(&segment_priors)),
    })
}

/// What the keyframes say of this frame: per priority (the temporal term's), per curve, and per
/// segment of the curves whose keyframes kept part and deleted part.
#[derive(Default)]
struct Priors {
    temporal: Temporal,
    curve: Vec<Option<f32>>,
    part: Vec<Vec<f32>>,
}

/// `Priorities::part_prior` from the decided prior of every segment of every curve (curve by
/// curve, in order): a segment the keyframes say nothing of (one too short to look up, or off
/// their lines) takes the decision of the nearest one before it, else after it, on its curve; a
/// curve is mixed when at least [`MIXED_PX`] of it is on either side.
fn part_priors(map: &PlanarMap, segment_prior: &[Option<f32>]) -> Vec<Vec<f32>> {
    let mut at = 0;
    let mut out = Vec::with_capacity(map.curves.len());
    for curve in &map.curves {
        let lengths: Vec<f64> =
            curve.segments().map(|[a, b]| map.vertices[a as usize].distance(map.vertices[b as usize])).collect();
        let mut said: Vec<Option<f32>> = segment_prior[at..at + lengths.len()].to_vec();
        at += lengths.len();
        let mut last = None;
        for s in said.iter_mut() {
            *s = s.or(last);
            last = *s;
        }
        let mut next = None;
        for s in said.iter_mut().rev() {
            *s = s.or(next);
            next = *s;
        }
        let on = |kept: bool| -> f64 {
            said.iter().zip(&lengths).filter(|(s, _)| s.is_some_and(|z| (z >= 0.5) == kept)).map(|(_, l)| l).sum()
        };
        out.push(if on(true) >= MIXED_PX && on(false) >= MIXED_PX {
            said.iter().map(|s| s.unwrap_or(f32::NAN)).collect()
        } else {
            Vec::new()
        });
    }
    if out.iter().all(Vec::is_empty) { Vec::new() } else { out }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Segment priors for `map` (curve by curve) from `f(curve, segment, count)`.
    fn segment_priors(map: &PlanarMap, f: impl Fn(usize, usize, usize) -> Option<f32>) -> Vec<Option<f32>> {
        let mut out = Vec::new();
        for (i, c) in map.curves.iter().enumerate() {
            let n = c.segments().count();
            out.extend((0..n).map(|k| f(i, k, n)));
        }
        out
    }

    #[test]
    fn a_curve_is_mixed_when_its_keyframes_kept_enough_of_it_and_deleted_enough() {
        let map = regionink_planar::synthetic::random_map(3, 320, 200, 12);
        let length = |c: usize| -> f64 {
            map.curves[c].segments().map(|[a, b]| map.vertices[a as usize].distance(map.vertices[b as usize])).sum()
        };
        let target = (0..map.curves.len())
            .find(|&c| map.curves[c].segments().count() >= 4 && length(c) > 6.0 * MIXED_PX)
            .expect("a long curve of several segments");
        // The target: its first half kept, a segment with no say, the rest deleted; every other
        // curve decided one way whole.
        let priors = segment_priors(&map, |c, k, n| match (c == target, k) {
            (true, k) if k == n / 2 => None,
            (true, k) => Some(if k < n / 2 { 1.0 } else { 0.0 }),
            (false, _) => Some(1.0),
        });
        let parts = part_priors(&map, &priors);
        assert_eq!(parts.len(), map.curves.len());
        let n = map.curves[target].segments().count();
        let expected: Vec<f32> = (0..n).map(|k| if k <= n / 2 { 1.0 } else { 0.0 }).collect();
        assert_eq!(parts[target], expected, "the segment with no say takes the one before it");
        assert!(parts.iter().enumerate().all(|(c, p)| c == target || p.is_empty()), "only the target is mixed");
        // Nothing mixed: no part priors at all.
        assert!(part_priors(&map, &segment_priors(&map, |_, _, _| Some(0.0))).is_empty());
    }
}
