//! `Priorities` (what `optimize` found, SPEC 5) and `Simplified` (what `threshold` kept, SPEC 6).

use serde::{Deserialize, Serialize};

use crate::PlanarMap;

/// What the entries of [`Priorities::z`] stand for.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum PriorityIndex {
    /// One z per variable of the map (curves between the same two regions share one; SPEC 3).
    #[default]
    Variables,
    /// One z per curve (the "no region grouping" ablation, paper figure 9a).
    Curves,
}

/// The objective's terms at one moment of the optimization.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RoundRecord {
    /// Rounds completed before this record (0: the initial z).
    pub round: u32,
    /// S = w1 R + w2 P + w3 D.
    pub total: f64,
    /// R, unweighted.
    pub region: f64,
    /// P, unweighted.
    pub perceptual: f64,
    /// D, unweighted.
    pub density: f64,
    /// Entries of z at 0.
    pub zeros: u32,
    /// Entries of z at 1.
    pub ones: u32,
    /// Entries below the threshold tau = 0.1 (what `threshold` would delete now).
    pub below_tau: u32,
}

/// The final priorities of an optimization and the history of its terms.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Priorities {
    /// What `z` is indexed by.
    pub index: PriorityIndex,
    /// Final priority per variable (or per curve), in [0, 1].
    pub z: Vec<f32>,
    /// The terms entering each round (round 0: the initial z) and after the last one.
    pub history: Vec<RoundRecord>,
    /// The weights w1, w2, w3 the objective used (0 for a term an ablation switched off).
    pub weights: [f64; 3],
    /// Coherence across frames: per entry of `z`, the decision (0 or 1) its keyframes gave it,
    /// NaN where they gave none; empty outside a frame between or after keyframes.
    pub prior: Vec<f32>,
    /// Coherence across frames: per curve of the map, the decision its keyframes gave that curve
    /// itself (NaN where none; empty when `prior` is): a curve whose variable ended as its prior
    /// said takes it, so a variable that joins lines the keyframes decided apart keeps them apart.
    pub curve_prior: Vec<f32>,
    /// Coherence across frames: per curve of the map, empty unless its keyframes kept part of it
    /// and deleted the rest (a junction of theirs missing at this frame joined two of their
    /// curves into one); then per segment ([`crate::planar::Curve::segments`]), 1 where they
    /// kept it, 0 where they deleted it, NaN where they say nothing. `threshold` draws the kept
    /// part of such a curve when it deletes the curve. Empty outside a shot.
    #[serde(default)]
    pub part_prior: Vec<Vec<f32>>,
}

impl Priorities {
    /// Per curve of `map`, the value `threshold` compares with tau: its own prior when it has one
    /// and its priority ended on the side of the priority's prior, else its priority.
    pub fn curve_values(&self, map: &PlanarMap) -> Vec<f32> {
        map.curves
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let entry = match self.index {
                    PriorityIndex::Variables => c.variable as usize,
                    PriorityIndex::Curves => i,
                };
                let z = self.z.get(entry).copied().unwrap_or(0.0);
                let followed = self.prior.get(entry).is_some_and(|&p| p.is_finite() && (z >= 0.5) == (p >= 0.5));
                match self.curve_prior.get(i) {
                    Some(&own) if own.is_finite() && followed => own,
                    _ => z,
                }
            })
            .collect()
    }
}

/// A region of the simplified drawing: the union of original regions merged by `threshold`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SimplifiedRegion {
    /// Area in pixels^2 at image resolution.
    pub area: f64,
    /// The original regions it is made of, ascending.
    pub parts: Vec<u32>,
    /// The original region with the largest area (it gives the colour).
    pub largest_part: u32,
    /// Mostly background pixels.
    pub background: bool,
    /// Smallest normalized depth of its object pixels (`f32::INFINITY` when it has none).
    pub depth_min: f32,
    /// Largest normalized depth of its object pixels (`f32::INFINITY` when it has none).
    pub depth_max: f32,
    /// 25th and 75th percentiles of that depth (as in [`crate::planar::Region`]).
    pub depth_p25: f32,
    /// See `depth_p25`.
    pub depth_p75: f32,
    /// Mean world-space normal of its object pixels, unit length (zero when it has none).
    pub mean_normal: [f32; 3],
    /// The colour transferred from its largest original region (sRGB), or from its key.
    pub colour: [u8; 3],
    /// What its colour is keyed to when that persists from frame to frame (`threshold`'s
    /// `colours` BySurface or ByPatch): region styles that choose colours (`Palette`) follow it.
    #[serde(default)]
    pub key: Option<u32>,
    /// Mean linear base colour (the buffers' albedo) of its object pixels, each pixel weighing
    /// its area; `None` when it has no object pixel.
    #[serde(default)]
    pub albedo: Option<[f32; 3]>,
}

/// A simplified drawing (SPEC 6): the planar map rebuilt from the kept curves alone, and how its
/// regions relate to the original ones.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Simplified {
    /// The map rebuilt from the kept curves (kept curves meeting at a degree-2 vertex are one
    /// curve again). Its `z` is empty.
    pub map: PlanarMap,
    /// Per original region, the index of its region in `map` (and in `regions`).
    pub region_of: Vec<u32>,
    /// Per region of `map`: what it is made of and its attributes.
    pub regions: Vec<SimplifiedRegion>,
    /// Indices of the original map's curves that were kept, ascending.
    pub kept_curves: Vec<u32>,
    /// The threshold tau that deleted the rest.
    pub tau: f32,
    /// Curves of the original map.
    pub original_curves: usize,
    /// Regions of the original map.
    pub original_regions: usize,
    /// Seed of the original regions' colours (the same colours `planar_image` draws with it).
    pub colour_seed: u64,
    /// Outlines `threshold` kept although their priorities were below tau, because lines inside
    /// them were kept (silhouettes before details, `regionink_planar::silhouettes`).
    #[serde(default)]
    pub restored_outlines: usize,
    /// Curves kept again along those outlines (counted in `kept_curves`).
    #[serde(default)]
    pub restored_outline_curves: usize,
}
