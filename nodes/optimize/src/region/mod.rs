//! The region cost R (SPEC 5, paper 3.1): the cost of merging regions.
//!
//! `R(Z) = sum over pairs i < j of m_ij A_ij Delta_ij`, where `m_ij` is the maximum-product path
//! closure of `1 - z` over adjacent regions (a shortest path on weights `-ln(1 - z)`; z = 1 is
//! no merge along that variable), `A_ij = alpha^-2 min(Area_i, Area_j)` with areas as fractions
//! of the frame, and `Delta_ij = 1 + max(d_ij - d_i, d_ij - d_j)` from the regions' depth
//! quartiles (background, and regions with no object pixel, sit at depth `b`).
//!
//! - [`closure`]: the closure R is evaluated with: one bounded search per region, cut where the
//!   rest of the search provably adds less than [`CLOSURE_TOLERANCE`] of that region's share of R
//!   (and of each gradient contribution); the path subgradient, including the one-sided
//!   derivative of a variable at z = 1. Its cost grows with the regions a search must visit, not
//!   with all pairs, once lines start to be kept.
//! - [`exact`]: the exact closure (a full Dijkstra from every region), the reference the tests
//!   and the benchmark check the bounded one against.
//!
//! The gradient is the exact subgradient through each pair's best path
//! (`d m_ij / d z_e = -m_ij / (1 - z_e)` for every variable e on it), accumulated over each
//! source's shortest-path tree in one pass; or, for the ablation, "direct": adjacency only, with
//! M held fixed (paper 3.4).

pub mod closure;
pub mod exact;
#[cfg(test)]
mod tests;

use regionink_core::PlanarMap;
use serde::{Deserialize, Serialize};

/// How R's gradient is taken.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum RegionGradient {
    /// Through every pair's best path (SPEC 5 default).
    #[default]
    Path,
    /// Through adjacent pairs only, M held fixed (paper 3.4).
    Direct,
}

/// Which factors of the pair cost are used (paper figure 9c, 9d).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum PairCost {
    /// `A_ij Delta_ij`.
    #[default]
    AreaAndDepth,
    /// `Delta_ij` times the mean of A (so w1 keeps its scale).
    DepthOnly,
    /// `A_ij`.
    AreaOnly,
}

/// The relative error the bounded closure allows itself: each region's share of R (the pairs it
/// is the lower-indexed member of) is within this fraction of the exact one, so R is too.
pub const CLOSURE_TOLERANCE: f64 = 1e-4;

/// The region cost's fixed data: the adjacency graph and each region's area and depths.
#[derive(Clone, Debug)]
pub struct RegionCost {
    /// Per region, the range of its adjacencies in `arcs` (compressed rows).
    offsets: Vec<u32>,
    /// (neighbour, variable) of every adjacency, both directions.
    arcs: Vec<(u32, u32)>,
    /// Per region: area as a fraction of the frame, times alpha^-2.
    area: Vec<f64>,
    /// Per region: 25th and 75th depth percentiles.
    depth: Vec<(f64, f64)>,
    cost: PairCost,
    mean_area: f64,
    /// An upper bound of every pair's cost divided by the smaller area (`Delta_ij`'s largest).
    delta_max: f64,
    /// The bounded closure's relative tolerance.
    tolerance: f64,
}

impl RegionCost {
    /// Sets up R for `map` at scale `alpha` with background depth `b`.
    pub fn new(map: &PlanarMap, alpha: f64, b: f64, cost: PairCost) -> Self {
        let n = map.regions.len();
        let mut adjacency = vec![Vec::new(); n];
        for (v, var) in map.variables.iter().enumerate() {
            let [i, j] = var.regions;
            if i != j && (i as usize) < n && (j as usize) < n {
                adjacency[i as usize].push((j, v as u32));
                adjacency[j as usize].push((i, v as u32));
            }
        }
        let mut offsets = Vec::with_capacity(n + 1);
        offsets.push(0u32);
        let mut arcs = Vec::with_capacity(adjacency.iter().map(Vec::len).sum());
        for list in &adjacency {
            arcs.extend_from_slice(list);
            offsets.push(arcs.len() as u32);
        }
        let frame = (f64::from(map.width) * f64::from(map.height)).max(1.0);
        let scale = 1.0 / (alpha * alpha).max(f64::MIN_POSITIVE);
        let area: Vec<f64> = map.regions.iter().map(|r| r.area / frame * scale).collect();
        let depth: Vec<(f64, f64)> = map
            .regions
            .iter()
            .map(|r| {
                if r.background || !r.depth_p25.is_finite() || !r.depth_p75.is_finite() {
                    (b, b)
                } else {
                    (f64::from(r.depth_p25), f64::from(r.depth_p75))
                }
            })
            .collect();
        let mean_area = if n == 0 { 0.0 } else { scale / n as f64 };
        let lowest = depth.iter().map(|d| d.0).fold(f64::INFINITY, f64::min);
        let highest = depth.iter().map(|d| d.1).fold(f64::NEG_INFINITY, f64::max);
        let span = if n == 0 { 0.0 } else { (highest - lowest).max(0.0) };
        let mut r = Self { offsets, arcs, area, depth, cost, mean_area, delta_max: 0.0, tolerance: CLOSURE_TOLERANCE };
        // Delta_ij <= 1 + d_ij <= 1 + span; the depth-only cost uses the mean area instead of the
        // smaller one, so its bound scales by how much larger that mean can be.
        r.delta_max = match cost {
            PairCost::AreaAndDepth => 1.0 + span,
            PairCost::AreaOnly => 1.0,
            PairCost::DepthOnly => {
                let smallest = r.area.iter().copied().fold(f64::INFINITY, f64::min);
                if smallest > 0.0 { (1.0 + span) * mean_area / smallest } else { f64::INFINITY }
            }
        };
        r
    }

    /// The same cost with another relative tolerance for the bounded closure (0: exact).
    pub fn with_tolerance(mut self, tolerance: f64) -> Self {
        self.tolerance = tolerance.max(0.0);
        self
    }

    /// Number of regions.
    pub fn regions(&self) -> usize {
        self.area.len()
    }

    /// The adjacencies of region `u`: (neighbour, variable).
    fn neighbours(&self, u: usize) -> &[(u32, u32)] {
        &self.arcs[self.offsets[u] as usize..self.offsets[u + 1] as usize]
    }

    /// A pair's cost `A_ij Delta_ij` (or the ablation's factor).
    fn pair_cost(&self, i: usize, j: usize) -> f64 {
        let ((a25, a75), (b25, b75)) = (self.depth[i], self.depth[j]);
        let (di, dj) = (a75 - a25, b75 - b25);
        let dij = a75.max(b75) - a25.min(b25);
        let delta = 1.0 + (dij - di).max(dij - dj);
        match self.cost {
            PairCost::AreaAndDepth => self.area[i].min(self.area[j]) * delta,
            PairCost::DepthOnly => self.mean_area * delta,
            PairCost::AreaOnly => self.area[i].min(self.area[j]),
        }
    }

    /// R for variable priorities `z`, and (when `grad` is given) its derivative per variable
    /// added into `grad`: the bounded closure, within the tolerance of the exact one.
    pub fn evaluate(&self, z: &[f32], mode: RegionGradient, grad: Option<&mut [f64]>) -> f64 {
        closure::evaluate(self, z, mode, grad)
    }

    /// The direct ablation's gradient: `-A_ij Delta_ij` for every adjacent pair.
    fn add_direct_gradient(&self, grad: &mut [f64]) {
        for i in 0..self.regions() {
            for &(j, v) in self.neighbours(i) {
                if (j as usize) > i {
                    grad[v as usize] -= self.pair_cost(i, j as usize);
                }
            }
        }
    }
}

/// `-ln(1 - z)` per variable; infinite (no merge) at z = 1.
fn lengths(z: &[f32]) -> Vec<f64> {
    z.iter().map(|&z| -(1.0 - f64::from(z).clamp(0.0, 1.0)).ln()).collect()
}

/// The components of the graph of mergeable adjacencies (finite `lengths`), and per region how
/// many regions with a higher index, and how much of their area, lie in its component.
struct Components {
    root: Vec<u32>,
    above: Vec<u32>,
    above_area: Vec<f64>,
    size: Vec<u32>,
    area: Vec<f64>,
}

impl Components {
    fn new(r: &RegionCost, lengths: &[f64]) -> Self {
        let n = r.regions();
        let mut sets = regionink_core::union_find::UnionFind::new(n);
        for i in 0..n {
            for &(j, v) in r.neighbours(i) {
                if lengths[v as usize].is_finite() {
                    sets.union(i as u32, j);
                }
            }
        }
        let root: Vec<u32> = (0..n as u32).map(|i| sets.find(i)).collect();
        let (mut size, mut area) = (vec![0u32; n], vec![0.0f64; n]);
        let (mut above, mut above_area) = (vec![0u32; n], vec![0.0f64; n]);
        for i in (0..n).rev() {
            let c = root[i] as usize;
            above[i] = size[c];
            above_area[i] = area[c];
            size[c] += 1;
            area[c] += r.area[i];
        }
        Self { root, above, above_area, size, area }
    }
}
