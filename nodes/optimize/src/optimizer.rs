//! The optimization loop (SPEC 5, paper 3.4): Adam or plain gradient descent on z, clamped to
//! [0, 1] after every step, `rounds` rounds of `steps` steps, and intermittent thresholding after
//! every round; with `stop_when_done` (default), fewer rounds once nothing is left to decide
//! ([`next_round`] says when).

use glam::DVec2;
use regionink_core::Params;
use regionink_core::{PlanarMap, Priorities, PriorityIndex, RoundRecord, StageError};
use serde::{Deserialize, Serialize};

use crate::objective::{Ablation, Objective, ObjectiveSettings, Terms};
use crate::region::RegionGradient;
use crate::temporal::Temporal;

/// The update rule.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Optimizer {
    /// Adam (beta1 0.9, beta2 0.999, epsilon 1e-8).
    #[default]
    Adam,
    /// z -= learning_rate * gradient.
    GradientDescent,
}

/// Parameters of `optimize`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Params)]
#[serde(default, deny_unknown_fields)]
pub struct OptimizeParams {
    /// scale in px (default: the prefilter's, carried in the map; 35 for a map not prefiltered; a
    /// value that contradicts the map's is an error)
    #[param(min = 0.5, max = 1e4)]
    pub alpha: Option<f64>,
    /// stroke-width threshold of D in px: a lone line this wide costs nothing
    #[param(min = 1e-3, max = 1e3)]
    pub v: f64,
    /// weight of R, the region-merging cost
    #[param(min = 0.0, max = 1e12)]
    pub w1: f64,
    /// weight of P, the perceptual distance
    #[param(min = 0.0, max = 1e12)]
    pub w2: f64,
    /// weight of D, the density cost
    #[param(min = 0.0, max = 1e12)]
    pub w3: f64,
    /// normalized depth of the background in R (objects span 0 to 1)
    #[param(min = -10.0, max = 10.0)]
    pub b: f64,
    /// rounds, each ended by intermittent thresholding
    #[param(min = 0, max = 100000)]
    pub rounds: u32,
    /// steps per round
    #[param(min = 1, max = 10000)]
    pub steps: u32,
    /// Adam | GradientDescent
    pub optimizer: Optimizer,
    /// step size
    #[param(min = 0.0, max = 1e6)]
    pub learning_rate: f64,
    /// seed of the initial z when the map carries none
    pub seed: u64,
    /// All | NoRegionGrouping (one z per curve, P + D) | PdOnly | DepthOnlyR (R without areas, + D)
    /// | AreaOnlyR (R without depths, + D) (paper figure 9)
    pub ablation: Ablation,
    /// Path (exact subgradient) | Direct (adjacent pairs only)
    pub region_gradient: RegionGradient,
    /// px; width of the strokes P and D see
    #[param(min = 0.05, max = 100.0)]
    pub stroke_width: f64,
    /// extension: from decide_from x rounds on, the intermittent thresholds move to 0.5 and what
    /// they set stays set, so lines sharing a dense cluster end at 0 or 1 (false is SPEC 5 exactly)
    pub decide: bool,
    /// fraction of the rounds before the thresholds start moving
    #[param(min = 0.0, max = 1.0)]
    pub decide_from: f64,
    /// extension: end early once a round decided nothing new and no z moved more than `settle`
    /// in it, when no later round can decide more (with `decide`, settled rounds before the
    /// thresholds move are skipped to where they start); `rounds` stays the cap
    pub stop_when_done: bool,
    /// the largest change of any z over a round that counts as settled
    #[param(min = 0.0, max = 1.0)]
    pub settle: f64,
    /// with `stop_when_done` and `decide`: before the thresholds move, once the total S changed
    /// by less than this (relative) over each of the last `SETTLED_ROUNDS` rounds, the rounds left
    /// before they move are skipped (z cycles between the fixed thresholds there without changing
    /// S); 0: never
    #[param(min = 0.0, max = 1.0)]
    pub settle_total: f64,
    /// extension (sequences, SPEC 9): every keyframe_stride-th frame of the shot (0, K, 2K, ...)
    /// is optimized (each keyframe after frame 0 holding what the one before drew), the frames
    /// between hold what their keyframes drew (needs the `lines` input); 0: every frame alone
    #[param(min = 0, max = 100000)]
    pub keyframe_stride: u32,
    /// weight w4 of the temporal term T = sum (z - zhat)^2 over the priorities a keyframe gives a prior
    #[param(min = 0.0, max = 1e12)]
    pub temporal_weight: f64,
    /// a frame between two keyframes keeps what they decided (the priorities with a prior are held
    /// at it, only the others are optimized); false: they are only pulled there by the temporal term
    pub hold_between_keyframes: bool,
    /// rounds of a frame that holds its keyframes' decisions (the same schedule shape, shorter:
    /// only curves they do not cover are left to decide), keyframes after frame 0 included with
    /// `hold_at_keyframes`
    #[param(min = 1, max = 100000)]
    pub rounds_between_keyframes: u32,
    /// a keyframe after frame 0 keeps what the keyframe before it decided on the same mesh edges
    /// and optimizes only the rest, on the `rounds_between_keyframes` schedule; false: it starts
    /// there and is pulled there by the temporal term on the full schedule (on every shot measured
    /// the two end with the same decisions, the pulled one at 4-5x the cost)
    pub hold_at_keyframes: bool,
    /// the tau of the `threshold` after this node: a keyframe's decisions are read as it keeps
    /// them (priorities against tau, silhouettes before details), for the frames that follow it
    #[param(min = 0.0, max = 1.0)]
    pub keyframe_tau: f32,
}

/// The default weight of the temporal term.
pub const DEFAULT_W4: f64 = 1.0;

/// The default weight of the perceptual term for the normalized Laplacian pyramid distance.
pub const DEFAULT_W2: f64 = 0.1;

impl Default for OptimizeParams {
    fn default() -> Self {
        Self {
            alpha: None,
            v: 1.0,
            w1: 1e3,
            w2: DEFAULT_W2,
            w3: 10.0,
            b: 1.0,
            rounds: 80,
            steps: 5,
            optimizer: Optimizer::Adam,
            learning_rate: 0.1,
            seed: 0,
            ablation: Ablation::All,
            region_gradient: RegionGradient::Path,
            stroke_width: 1.0,
            decide: true,
            decide_from: 0.5,
            stop_when_done: true,
            settle: 1e-3,
            settle_total: 1e-3,
            keyframe_stride: 0,
            temporal_weight: DEFAULT_W4,
            hold_between_keyframes: true,
            rounds_between_keyframes: 10,
            hold_at_keyframes: true,
            keyframe_tau: LOW,
        }
    }
}

/// The paper's scale, for a map no prefilter made.
pub const DEFAULT_ALPHA: f64 = 35.0;

impl OptimizeParams {
    /// The scale for `map`: the prefilter's, which the map carries, unless these parameters set
    /// one; an explicit one that contradicts the map's is an error (alpha is typed once).
    pub fn alpha_for(&self, map: &PlanarMap) -> Result<f64, StageError> {
        let from_map = map.prefilter.as_ref().map(|s| s.alpha);
        match (self.alpha, from_map) {
            (Some(own), Some(prefilter)) if (own - prefilter).abs() > 1e-9 * prefilter.abs().max(1.0) => {
                Err(StageError::param(
                    "alpha",
                    format!(
                        "alpha {own} contradicts the map's alpha {prefilter}, set by the prefilter that made it: \
                         leave `alpha` out here to use the map's, or change the prefilter's"
                    ),
                ))
            }
            (Some(own), _) => Ok(own),
            (None, Some(prefilter)) => Ok(prefilter),
            (None, None) => Ok(DEFAULT_ALPHA),
        }
    }

    /// The objective's settings for `map`, its alpha resolved by [`OptimizeParams::alpha_for`].
    pub fn settings_for(&self, map: &PlanarMap) -> Result<ObjectiveSettings, StageError> {
        Ok(ObjectiveSettings {
            alpha: self.alpha_for(map)?,
            v: self.v,
            weights: [self.w1, self.w2, self.w3],
            b: self.b,
            ablation: self.ablation,
            region_gradient: self.region_gradient,
            stroke_width: self.stroke_width,
        })
    }
}

/// Below this z the intermittent thresholding (and `threshold`) deletes.
pub const LOW: f32 = regionink_planar::threshold::TAU;
/// Above this z the intermittent thresholding sets 1.
pub const HIGH: f32 = 0.9;

/// The initial z: the map's (prefiltered) z, spread to curves for per-curve priorities, or drawn
/// from the seed when the map has none.
pub fn initial_priorities(map: &PlanarMap, index: PriorityIndex, seed: u64) -> Vec<f32> {
    let from_map = map.z.len() == map.variables.len() && !map.z.is_empty();
    match (index, from_map) {
        (PriorityIndex::Variables, true) => map.z.clone(),
        (PriorityIndex::Variables, false) => regionink_planar::initial_z(map.variables.len(), seed),
        (PriorityIndex::Curves, true) => map.curves.iter().map(|c| map.z[c.variable as usize]).collect(),
        (PriorityIndex::Curves, false) => regionink_planar::initial_z(map.curves.len(), seed),
    }
}

fn record(round: u32, t: &Terms, z: &[f32]) -> RoundRecord {
    RoundRecord {
        round,
        total: t.total,
        region: t.region,
        perceptual: t.perceptual,
        density: t.density,
        zeros: z.iter().filter(|&&v| v <= 0.0).count() as u32,
        ones: z.iter().filter(|&&v| v >= 1.0).count() as u32,
        below_tau: z.iter().filter(|&&v| v < LOW).count() as u32,
    }
}

fn meets(a: (DVec2, DVec2), grow: f64, b: (DVec2, DVec2)) -> bool {
    a.0.x - grow <= b.1.x && b.0.x <= a.1.x + grow && a.0.y - grow <= b.1.y && b.0.y <= a.1.y + grow
}

/// Intermittent thresholding (SPEC 5): from the lowest z, set z < LOW to 0 unless the variable's
/// bounds grown by alpha meet those of one already set this round; then from the highest, z > HIGH
/// to 1 under the same rule. A z already at 0 or 1 is not "set" again. Returns (set to 0, set to 1).
pub fn intermittent_threshold(z: &mut [f32], bounds: &[(DVec2, DVec2)], alpha: f64) -> (usize, usize) {
    intermittent_threshold_at(z, bounds, alpha, LOW, HIGH)
}

/// [`intermittent_threshold`] with thresholds `low` and `high`.
pub fn intermittent_threshold_at(
    z: &mut [f32],
    bounds: &[(DVec2, DVec2)],
    alpha: f64,
    low: f32,
    high: f32,
) -> (usize, usize) {
    let mut order: Vec<usize> = (0..z.len()).collect();
    order.sort_by(|&a, &b| z[a].total_cmp(&z[b]).then(a.cmp(&b)));
    let mut set: Vec<(DVec2, DVec2)> = Vec::new();
    let mut counts = (0, 0);
    for &v in &order {
        if z[v] >= low {
            break;
        }
        if z[v] <= 0.0 || !bounds[v].0.is_finite() {
            continue;
        }
        if set.iter().all(|&b| !meets(bounds[v], alpha, b)) {
            z[v] = 0.0;
            set.push(bounds[v]);
            counts.0 += 1;
        }
    }
    for &v in order.iter().rev() {
        if z[v] <= high || z[v] < low {
            break;
        }
        if z[v] >= 1.0 || !bounds[v].0.is_finite() {
            continue;
        }
        if set.iter().all(|&b| !meets(bounds[v], alpha, b)) {
            z[v] = 1.0;
            set.push(bounds[v]);
            counts.1 += 1;
        }
    }
    counts
}

/// The intermittent thresholds after round `round` (0-based): the SPEC's 0.1 and 0.9, and, with
/// `decide`, from round `decide_from * rounds` on, moving linearly to 0.5 and 0.5 at the last
/// round, so that every variable the neighbour rule does not hold back ends at 0 or 1. A variable
/// set while the thresholds anneal stays set (the rest of its cluster re-balances around it).
pub fn thresholds(p: &OptimizeParams, round: u32) -> (f32, f32) {
    if !p.decide || p.rounds == 0 {
        return (LOW, HIGH);
    }
    let start = (p.decide_from.clamp(0.0, 1.0) * f64::from(p.rounds)).floor();
    let last = f64::from(p.rounds - 1);
    let r = f64::from(round);
    if r < start {
        return (LOW, HIGH);
    }
    let t = if last > start { ((r - start + 1.0) / (last - start + 1.0)).clamp(0.0, 1.0) } else { 1.0 } as f32;
    (LOW + (0.5 - LOW) * t, HIGH + (0.5 - HIGH) * t)
}

/// The round after `round` under `stop_when_done`: `p.rounds` (stop) once the round settled
/// (no z moved more than `p.settle` over its steps: `start` to `stepped`) and its thresholding
/// decided nothing (`stepped` to `thresholded`) while nothing is left that a later round could
/// decide (every z at 0 or 1 or frozen, or fixed thresholds); with `decide`, a settled round
/// before the thresholds start moving skips to the round where they do (the rounds between
/// would repeat it).
fn next_round(
    p: &OptimizeParams,
    round: u32,
    start: &[f32],
    stepped: &[f32],
    thresholded: &[f32],
    frozen: &[bool],
    totals: &[f64],
) -> u32 {
    let moving_from = (p.decide_from.clamp(0.0, 1.0) * f64::from(p.rounds)).floor() as u32;
    let settled = start.iter().zip(stepped).all(|(a, b)| f64::from((a - b).abs()) <= p.settle);
    let decided_nothing = stepped == thresholded;
    if !(settled && decided_nothing) {
        if p.decide && round + 1 < moving_from && total_settled(totals, p.settle_total) {
            return moving_from;
        }
        return round + 1;
    }
    let open = thresholded.iter().zip(frozen).any(|(&z, &f)| !f && z > 0.0 && z < 1.0);
    if !open || !p.decide {
        return p.rounds;
    }
    (round + 1).max(moving_from)
}

/// Rounds over which the total must have settled for `settle_total`.
pub const SETTLED_ROUNDS: usize = 3;

/// Whether the total changed by less than `tolerance` (relative) over each of the last
/// [`SETTLED_ROUNDS`] rounds (`totals`: the total at the end of every round so far).
fn total_settled(totals: &[f64], tolerance: f64) -> bool {
    if tolerance <= 0.0 || totals.len() <= SETTLED_ROUNDS {
        return false;
    }
    totals[totals.len() - SETTLED_ROUNDS - 1..]
        .windows(2)
        .all(|w| (w[1] - w[0]).abs() <= tolerance * w[0].abs().max(w[1].abs()).max(f64::MIN_POSITIVE))
}

/// Runs the optimization of `map`. `on_round` is called after every round with its record (for
/// progress and cancellation).
pub fn optimize(
    map: &PlanarMap,
    p: &OptimizeParams,
    on_round: &mut dyn FnMut(&RoundRecord) -> Result<(), StageError>,
) -> Result<Priorities, StageError> {
    let objective = Objective::new(map, p.settings_for(map)?);
    run(map, &objective, p, on_round)
}

/// Runs the optimization with a prepared objective.
pub fn run(
    map: &PlanarMap,
    objective: &Objective,
    p: &OptimizeParams,
    on_round: &mut dyn FnMut(&RoundRecord) -> Result<(), StageError>,
) -> Result<Priorities, StageError> {
    run_with_prior(map, objective, p, &Temporal::default(), on_round)
}

/// Runs the optimization with a prepared objective and the temporal term of `prior`, weighted
/// by `p.temporal_weight` (its priorities start at their priors). The history's totals are S
/// plus that weighted term.
pub fn run_with_prior(
    map: &PlanarMap,
    objective: &Objective,
    p: &OptimizeParams,
    prior: &Temporal,
    on_round: &mut dyn FnMut(&RoundRecord) -> Result<(), StageError>,
) -> Result<Priorities, StageError> {
    let index = p.ablation.index();
    let mut z = initial_priorities(map, index, p.seed);
    for (z, prior) in z.iter_mut().zip(&prior.prior) {
        if let Some(zhat) = prior {
            *z = *zhat;
        }
    }
    let n = z.len();
    let bounds = objective.bounds(map);
    let mut grad = vec![0.0f64; n];
    let (mut m, mut v) = (vec![0.0f64; n], vec![0.0f64; n]);
    let (beta1, beta2, eps) = (0.9f64, 0.999f64, 1e-8f64);
    let mut t = 0i32;
    let mut history = Vec::with_capacity(p.rounds as usize + 1);
    let mut last = Terms::default();
    // Decisions taken while the thresholds anneal are final; held priors are final from the start.
    let mut frozen: Vec<bool> = (0..n).map(|i| prior.hold && prior.prior.get(i).is_some_and(Option::is_some)).collect();
    // The next round to run, and the rounds run so far (the last one's number + 1).
    let (mut round, mut ran) = (0, 0);
    let mut totals = Vec::with_capacity(p.rounds as usize);
    while round < p.rounds {
        let start_of_round = z.clone();
        for step in 0..p.steps {
            let mut terms = objective.evaluate(&z, Some(&mut grad));
            terms.total += p.temporal_weight * prior.evaluate(&z, p.temporal_weight, Some(&mut grad));
            last = terms;
            if step == 0 {
                history.push(record(round, &terms, &z));
            }
            t += 1;
            for i in 0..n {
                if frozen[i] {
                    continue;
                }
                let g = grad[i];
                let delta = match p.optimizer {
                    Optimizer::Adam => {
                        m[i] = beta1 * m[i] + (1.0 - beta1) * g;
                        v[i] = beta2 * v[i] + (1.0 - beta2) * g * g;
                        let mh = m[i] / (1.0 - beta1.powi(t));
                        let vh = v[i] / (1.0 - beta2.powi(t));
                        p.learning_rate * mh / (vh.sqrt() + eps)
                    }
                    Optimizer::GradientDescent => p.learning_rate * g,
                };
                z[i] = ((f64::from(z[i]) - delta).clamp(0.0, 1.0)) as f32;
            }
        }
        let (low, high) = thresholds(p, round);
        let before = z.clone();
        intermittent_threshold_at(&mut z, &bounds, objective.alpha(), low, high);
        if (low, high) != (LOW, HIGH) {
            for i in 0..n {
                frozen[i] |= z[i] != before[i];
            }
        }
        // The terms of the round's last step, with the counts after thresholding.
        on_round(&record(round + 1, &last, &z))?;
        ran = round + 1;
        totals.push(last.total);
        round = if p.stop_when_done {
            next_round(p, round, &start_of_round, &before, &z, &frozen, &totals)
        } else {
            round + 1
        };
    }
    let mut terms = objective.evaluate(&z, None);
    terms.total += p.temporal_weight * prior.evaluate(&z, p.temporal_weight, None);
    history.push(record(ran, &terms, &z));
    Ok(Priorities {
        index,
        z,
        history,
        weights: objective.weights,
        prior: Vec::new(),
        curve_prior: Vec::new(),
        part_prior: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::random_map;

    #[test]
    fn intermittent_thresholding_keeps_set_variables_apart() {
        let b = |x: f64| (DVec2::new(x, 0.0), DVec2::new(x + 1.0, 1.0));
        let bounds = [b(0.0), b(5.0), b(100.0), b(103.0), b(300.0)];
        let mut z = [0.05f32, 0.02, 0.95, 0.5, 0.0];
        let counts = intermittent_threshold(&mut z, &bounds, 10.0);
        // Variable 1 (lowest) is set; variable 0 is within alpha of it and waits; 2 is far: set to 1;
        // 4 is already 0 and not set again.
        assert_eq!(z, [0.05, 0.0, 1.0, 0.5, 0.0]);
        assert_eq!(counts, (1, 1));
    }

    /// The paper's figure 5: a cluster of dense parallel lines thins out; every line ends decided
    /// (at 0 or 1), some removed and some kept, not all parked at the ReLU's threshold.
    #[test]
    fn a_cluster_of_dense_parallel_lines_ends_with_some_removed_and_the_rest_kept() {
        let (w, h) = (320u32, 160u32);
        let segs: Vec<[DVec2; 2]> = (0..8)
            .map(|i| [DVec2::new(60.0, 50.5 + 2.5 * i as f64), DVec2::new(260.0, 50.5 + 2.5 * i as f64)])
            .collect();
        let buffers = crate::testutil::fake_buffers(w, h);
        let exact = regionink_planar::Tolerances { snap_tolerance: 0.0, merge_distance: 0.0, extend_tolerance: 0.0 };
        let topo = regionink_planar::build_topology(w, h, &segs, exact).unwrap();
        let mut map = regionink_planar::labels::finish(topo, &buffers).unwrap();
        map.z = regionink_planar::initial_z(map.variables.len(), 3);
        assert_eq!(map.variables.len(), 8, "each line is an interior curve with its own variable");
        let pr = optimize(&map, &OptimizeParams::default(), &mut |_| Ok(())).unwrap();
        let removed = pr.z.iter().filter(|&&z| z == 0.0).count();
        let kept = pr.z.iter().filter(|&&z| z == 1.0).count();
        assert!(removed >= 1 && kept >= 1 && removed + kept == 8, "z = {:?}", pr.z);
    }

    /// alpha is typed once: a map a prefilter made carries its alpha, an unset one takes it,
    /// the same value is accepted and a different one is an error naming the parameter.
    #[test]
    fn alpha_comes_from_the_prefilter_and_a_contradicting_one_is_an_error() {
        let mut map = random_map(5, 64, 48, 4);
        map.prefilter = None;
        let unset = OptimizeParams::default();
        assert_eq!(unset.alpha_for(&map).unwrap(), DEFAULT_ALPHA, "a map no prefilter made");
        map.prefilter = Some(regionink_core::planar::PrefilterStats { alpha: 12.5, ..Default::default() });
        assert_eq!(unset.alpha_for(&map).unwrap(), 12.5);
        assert_eq!(OptimizeParams { alpha: Some(12.5), ..unset.clone() }.alpha_for(&map).unwrap(), 12.5);
        let e = OptimizeParams { alpha: Some(35.0), ..unset.clone() }.alpha_for(&map).unwrap_err();
        assert_eq!(e.param.as_deref(), Some("alpha"));
        assert!(e.message.contains("35") && e.message.contains("12.5"), "{}", e.message);
        assert!(optimize(&map, &OptimizeParams { alpha: Some(35.0), ..unset }, &mut |_| Ok(())).is_err());
    }

    /// A map of squares `side` px wide, `gap` px apart, `count` in a row.
    fn squares(count: usize, side: f64, gap: f64) -> PlanarMap {
        let (w, h) = ((count as f64 * (side + gap) + gap) as u32, (side + 2.0 * gap) as u32);
        let mut segs = Vec::new();
        for i in 0..count {
            let (x, y) = (gap + i as f64 * (side + gap) + 0.5, gap + 0.5);
            let c =
                [DVec2::new(x, y), DVec2::new(x + side, y), DVec2::new(x + side, y + side), DVec2::new(x, y + side)];
            segs.extend((0..4).map(|k| [c[k], c[(k + 1) % 4]]));
        }
        let exact = regionink_planar::Tolerances { snap_tolerance: 0.0, merge_distance: 0.0, extend_tolerance: 0.0 };
        let topo = regionink_planar::build_topology(w, h, &segs, exact).unwrap();
        let mut map = regionink_planar::labels::finish(topo, &crate::testutil::fake_buffers(w, h)).unwrap();
        map.z = regionink_planar::initial_z(map.variables.len(), 5);
        map
    }

    /// The outlines of lone squares: nothing to decide, so the run ends long before the cap, with
    /// what the full schedule keeps.
    #[test]
    fn a_drawing_with_nothing_to_decide_stops_early_and_keeps_the_same_lines() {
        let map = squares(3, 40.0, 30.0);
        let p = OptimizeParams { alpha: Some(8.0), ..Default::default() };
        let early = optimize(&map, &p, &mut |_| Ok(())).unwrap();
        let full = optimize(&map, &OptimizeParams { stop_when_done: false, ..p.clone() }, &mut |_| Ok(())).unwrap();
        let ran = early.history.last().unwrap().round;
        assert!(ran < p.rounds / 4, "stopped after {ran} of {} rounds", p.rounds);
        assert_eq!(full.history.last().unwrap().round, p.rounds);
        let kept = |z: &[f32]| z.iter().map(|&z| z >= LOW).collect::<Vec<_>>();
        assert_eq!(kept(&early.z), kept(&full.z));
        assert!(early.z.iter().all(|&z| z == 1.0), "{:?}", early.z);
    }

    /// A frame between keyframes holds what they decided: every priority with a prior ends at it,
    /// even against the objective (here a prior that deletes every other line of drawing whose
    /// lines all stay alone); the rest are optimized as usual.
    #[test]
    fn held_priors_end_where_the_keyframes_put_them() {
        let map = squares(3, 40.0, 30.0);
        let p = OptimizeParams { alpha: Some(8.0), ..Default::default() };
        let objective = Objective::new(&map, p.settings_for(&map).unwrap());
        let n = map.variables.len();
        let prior: Vec<Option<f32>> =
            (0..n).map(|i| (i % 3 != 2).then_some(if i % 2 == 0 { 0.0 } else { 1.0 })).collect();
        let held = Temporal { prior: prior.clone(), hold: true };
        let z = run_with_prior(&map, &objective, &p, &held, &mut |_| Ok(())).unwrap().z;
        for (i, (z, prior)) in z.iter().zip(&prior).enumerate() {
            match prior {
                Some(zhat) => assert_eq!(z, zhat, "variable {i}"),
                None => assert_eq!(*z, 1.0, "variable {i}: no prior, decided by the objective as alone"),
            }
        }
    }

    /// The skip rule: settled rounds before the thresholds move jump to where they start; a
    /// round still moving, or deciding, goes on; nothing open ends the run.
    #[test]
    fn a_settled_round_skips_to_the_moving_thresholds_or_ends_the_run() {
        let p = OptimizeParams { rounds: 80, decide_from: 0.5, ..Default::default() };
        let open = [0.4f32, 1.0];
        let none_frozen = [false; 2];
        let next_round =
            |p: &OptimizeParams, round, start: &[f32], stepped: &[f32], thresholded: &[f32], frozen: &[bool]| {
                next_round(p, round, start, stepped, thresholded, frozen, &[])
            };
        assert_eq!(next_round(&p, 3, &open, &open, &open, &none_frozen), 40);
        assert_eq!(next_round(&p, 50, &open, &open, &open, &none_frozen), 51);
        let moved = [0.41f32, 1.0];
        assert_eq!(next_round(&p, 3, &moved, &open, &open, &none_frozen), 4);
        assert_eq!(next_round(&p, 3, &open, &open, &[0.4, 0.0], &none_frozen), 4, "its thresholding decided");
        let decided = [0.0f32, 1.0];
        assert_eq!(next_round(&p, 3, &decided, &decided, &decided, &none_frozen), 80);
        assert_eq!(next_round(&p, 50, &open, &open, &open, &[true, false]), 80, "frozen is decided");
        let fixed = OptimizeParams { decide: false, ..p };
        assert_eq!(next_round(&fixed, 3, &open, &open, &open, &none_frozen), 80);
    }

    /// A round still moving z skips to the moving thresholds once the total has settled over
    /// the last rounds, before they move only, and not without `settle_total`.
    #[test]
    fn a_settled_total_skips_the_cycling_rounds() {
        let p = OptimizeParams { rounds: 80, decide_from: 0.5, ..Default::default() };
        let (start, moved, none_frozen) = ([0.4f32, 1.0], [0.6f32, 1.0], [false; 2]);
        let next = |p: &OptimizeParams, round, totals: &[f64]| {
            next_round(p, round, &start, &moved, &moved, &none_frozen, totals)
        };
        let settled = [10.0, 5.0, 4.0, 4.001, 3.9995, 4.0];
        assert_eq!(next(&p, 5, &settled), 40);
        assert_eq!(next(&p, 5, &settled[..5]), 6, "the change of 4.0 -> 4.001 is 2.5e-4, but 5 -> 4 is not settled");
        assert_eq!(next(&p, 5, &[10.0, 5.0, 4.0, 4.1, 4.0, 4.0]), 6, "one round moved S by 2.5 %");
        assert_eq!(next(&p, 45, &settled), 46, "the thresholds already move");
        assert_eq!(next(&OptimizeParams { settle_total: 0.0, ..p.clone() }, 5, &settled), 6);
        assert_eq!(next(&OptimizeParams { decide: false, ..p }, 5, &settled), 6);
    }

    #[test]
    fn same_seed_same_bytes_and_history_per_round() {
        let map = random_map(11, 160, 96, 14);
        let p = OptimizeParams { rounds: 6, steps: 3, ..Default::default() };
        let a = optimize(&map, &p, &mut |_| Ok(())).unwrap();
        let b = optimize(&map, &p, &mut |_| Ok(())).unwrap();
        assert_eq!(
            a.z.iter().map(|z| z.to_bits()).collect::<Vec<_>>(),
            b.z.iter().map(|z| z.to_bits()).collect::<Vec<_>>()
        );
        assert_eq!(a.history, b.history);
        assert_eq!(a.history.len(), 7);
        assert!(a.z.iter().all(|z| (0.0..=1.0).contains(z)));
        assert_eq!(a.z.len(), map.variables.len());
    }
}
