//! The region cost R (SPEC 5, paper 3.1): the cost of merging regions.
//!
//! `R(Z) = sum over pairs i < j of m_ij A_ij Delta_ij`, where `m_ij` is the maximum-product path
//! closure of `1 - z` over adjacent regions (a shortest path on weights `-ln(1 - z)`; z = 1 is
//! no merge along that variable), `A_ij = alpha^-2 min(Area_i, Area_j)` with areas as fractions
//! of the frame, and `Delta_ij = 1 + max(d_ij - d_i, d_ij - d_j)` from the regions' depth
//! quartiles (background, and regions with no object pixel, sit at depth `b`).
//!
//! The gradient is the exact subgradient through each pair's best path
//! (`d m_ij / d z_e = -m_ij / (1 - z_e)` for every variable e on it), accumulated over each
//! source's shortest-path tree in one pass; or, for the ablation, "direct": adjacency only, with
//! M held fixed (paper 3.4).

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use rayon::prelude::*;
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

/// The region cost's fixed data: the adjacency graph and each region's area and depths.
#[derive(Clone, Debug)]
pub struct RegionCost {
    /// Per region: (neighbour, variable) for every adjacent region.
    adjacency: Vec<Vec<(u32, u32)>>,
    /// Per region: area as a fraction of the frame, times alpha^-2.
    area: Vec<f64>,
    /// Per region: 25th and 75th depth percentiles.
    depth: Vec<(f64, f64)>,
    cost: PairCost,
    mean_area: f64,
}

/// A pair's cost `A_ij Delta_ij` (or the ablation's factor).
fn pair_cost(r: &RegionCost, i: usize, j: usize) -> f64 {
    let ((a25, a75), (b25, b75)) = (r.depth[i], r.depth[j]);
    let (di, dj) = (a75 - a25, b75 - b25);
    let dij = a75.max(b75) - a25.min(b25);
    let delta = 1.0 + (dij - di).max(dij - dj);
    match r.cost {
        PairCost::AreaAndDepth => r.area[i].min(r.area[j]) * delta,
        PairCost::DepthOnly => r.mean_area * delta,
        PairCost::AreaOnly => r.area[i].min(r.area[j]),
    }
}

#[derive(PartialEq)]
struct Entry(f64, u32);
impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Entry {
    fn cmp(&self, other: &Self) -> Ordering {
        // Min-heap on distance, ties by region index: deterministic trees.
        other.0.total_cmp(&self.0).then(other.1.cmp(&self.1))
    }
}

/// Sources per parallel chunk (fixed, so sums never depend on scheduling).
const SOURCES_PER_CHUNK: usize = 8;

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
        let frame = (f64::from(map.width) * f64::from(map.height)).max(1.0);
        let scale = 1.0 / (alpha * alpha).max(f64::MIN_POSITIVE);
        let area: Vec<f64> = map.regions.iter().map(|r| r.area / frame * scale).collect();
        let depth = map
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
        Self { adjacency, area, depth, cost, mean_area }
    }

    /// Per region, how many regions with a higher index lie in its component of the graph of
    /// mergeable adjacencies (finite `lengths`).
    fn reachable_above(&self, lengths: &[f64]) -> Vec<u32> {
        let n = self.regions();
        let mut sets = regionink_core::union_find::UnionFind::new(n);
        for (i, list) in self.adjacency.iter().enumerate() {
            for &(j, v) in list {
                if lengths[v as usize].is_finite() {
                    sets.union(i as u32, j);
                }
            }
        }
        let mut seen = vec![0u32; n];
        let mut above = vec![0u32; n];
        for i in (0..n).rev() {
            let root = sets.find(i as u32) as usize;
            above[i] = seen[root];
            seen[root] += 1;
        }
        above
    }

    /// Number of regions.
    pub fn regions(&self) -> usize {
        self.area.len()
    }

    /// R for variable priorities `z`, and (when `grad` is given) its derivative per variable
    /// added into `grad`.
    pub fn evaluate(&self, z: &[f32], mode: RegionGradient, grad: Option<&mut [f64]>) -> f64 {
        let n = self.regions();
        let want = grad.is_some();
        // -ln(1 - z) per variable; infinite (no merge) at z = 1.
        let lengths: Vec<f64> = z.iter().map(|&z| -(1.0 - f64::from(z).clamp(0.0, 1.0)).ln()).collect();
        // Per source, the regions above it it can reach: its search stops once all are settled.
        let above = self.reachable_above(&lengths);
        let chunks: Vec<(f64, Vec<(u32, f64)>)> = (0..n.div_ceil(SOURCES_PER_CHUNK))
            .into_par_iter()
            .map(|chunk| {
                let mut value = 0.0;
                let mut local = Vec::new();
                let mut dist = vec![f64::INFINITY; n];
                let mut parent: Vec<(u32, u32)> = vec![(u32::MAX, u32::MAX); n];
                let mut order = Vec::with_capacity(n);
                let mut acc = vec![0.0f64; n];
                for source in chunk * SOURCES_PER_CHUNK..((chunk + 1) * SOURCES_PER_CHUNK).min(n) {
                    dist.iter_mut().for_each(|d| *d = f64::INFINITY);
                    order.clear();
                    let mut heap = BinaryHeap::new();
                    dist[source] = 0.0;
                    parent[source] = (u32::MAX, u32::MAX);
                    heap.push(Entry(0.0, source as u32));
                    let mut remaining = above[source];
                    while let Some(Entry(d, u)) = heap.pop() {
                        let u = u as usize;
                        if d > dist[u] {
                            continue;
                        }
                        order.push(u as u32);
                        if u > source {
                            remaining -= 1;
                            if remaining == 0 {
                                break;
                            }
                        } else if remaining == 0 {
                            break;
                        }
                        for &(w, v) in &self.adjacency[u] {
                            let len = lengths[v as usize];
                            if len == f64::INFINITY {
                                continue;
                            }
                            let nd = d + len;
                            let w = w as usize;
                            if nd < dist[w] {
                                dist[w] = nd;
                                parent[w] = (u as u32, v);
                                heap.push(Entry(nd, w as u32));
                            }
                        }
                    }
                    // Each unordered pair once: targets above the source.
                    for &t in &order {
                        let t = t as usize;
                        acc[t] = 0.0;
                        if t > source {
                            let term = (-dist[t]).exp() * pair_cost(self, source, t);
                            value += term;
                            acc[t] = term;
                        }
                    }
                    if !want || mode == RegionGradient::Direct {
                        continue;
                    }
                    for &t in order.iter().rev() {
                        let t = t as usize;
                        if t == source || acc[t] == 0.0 {
                            continue;
                        }
                        let (p, v) = parent[t];
                        let keep = 1.0 - f64::from(z[v as usize]);
                        local.push((v, -acc[t] / keep));
                        acc[p as usize] += acc[t];
                    }
                }
                (value, local)
            })
            .collect();
        let mut total = 0.0;
        let mut grad = grad;
        for (value, local) in chunks {
            total += value;
            if let Some(g) = grad.as_deref_mut() {
                for (v, d) in local {
                    g[v as usize] += d;
                }
            }
        }
        if let (Some(g), RegionGradient::Direct) = (grad, mode) {
            for (i, list) in self.adjacency.iter().enumerate() {
                for &(j, v) in list {
                    if (j as usize) > i {
                        g[v as usize] -= pair_cost(self, i, j as usize);
                    }
                }
            }
        }
        total
    }
}

#[cfg(test)]
mod tests {
    use regionink_core::planar::{Region, Variable};

    use super::*;

    /// A map with `n` regions, the given adjacencies (one variable each), random areas and depths.
    pub(crate) fn graph_map(n: usize, pairs: &[(u32, u32)], seed: u64) -> PlanarMap {
        let mut rng = regionink_core::rng::SplitMix64(seed);
        let regions = (0..n)
            .map(|i| {
                let p25 = rng.next_f64() as f32 * 0.7;
                Region {
                    area: 1000.0 + rng.next_f64() * 50_000.0,
                    pixels: 0,
                    neighbours: Vec::new(),
                    island: false,
                    background: i == 0,
                    touches_frame: i == 0,
                    background_fraction: 0.0,
                    depth_p25: p25,
                    depth_p75: p25 + rng.next_f64() as f32 * 0.3,
                }
            })
            .collect();
        let variables =
            pairs.iter().map(|&(a, b)| Variable { regions: [a.min(b), a.max(b)], curves: vec![] }).collect();
        PlanarMap { width: 400, height: 300, regions, variables, ..Default::default() }
    }

    fn random_pairs(n: u32, extra: usize, seed: u64) -> Vec<(u32, u32)> {
        let mut rng = regionink_core::rng::SplitMix64(seed);
        let mut pairs: Vec<(u32, u32)> = (1..n).map(|i| ((rng.next_u64() % u64::from(i)) as u32, i)).collect();
        while pairs.len() < (n as usize - 1) + extra {
            let (a, b) = ((rng.next_u64() % u64::from(n)) as u32, (rng.next_u64() % u64::from(n)) as u32);
            let p = (a.min(b), a.max(b));
            if a != b && !pairs.contains(&p) {
                pairs.push(p);
            }
        }
        pairs
    }

    #[test]
    fn closure_is_the_best_product_path() {
        // 0 - 1 - 2 and 0 - 2 directly: m_02 = max(1 - z02, (1 - z01)(1 - z12)).
        let map = graph_map(3, &[(0, 1), (1, 2), (0, 2)], 1);
        let r = RegionCost::new(&map, 1.0, 1.0, PairCost::AreaOnly);
        let z = [0.2f32, 0.5, 0.9];
        let a = |i: usize, j: usize| pair_cost(&r, i, j);
        let m02 = (0.1f64).max(0.8 * 0.5);
        let expect = 0.8 * a(0, 1) + 0.5 * a(1, 2) + m02 * a(0, 2);
        let got = r.evaluate(&z, RegionGradient::Path, None);
        assert!((got - expect).abs() < 1e-6 * expect, "{got} vs {expect}");
        // z = 1 everywhere: nothing merges, R = 0.
        assert_eq!(r.evaluate(&[1.0; 3], RegionGradient::Path, None), 0.0);
    }

    #[test]
    fn path_gradient_matches_central_differences() {
        for seed in 0..4 {
            let pairs = random_pairs(12, 10, seed);
            let map = graph_map(12, &pairs, seed + 100);
            let r = RegionCost::new(&map, 35.0, 1.0, PairCost::AreaAndDepth);
            let mut rng = regionink_core::rng::SplitMix64(seed + 7);
            let z: Vec<f32> = pairs.iter().map(|_| 0.05 + 0.9 * rng.next_f64() as f32).collect();
            let mut grad = vec![0.0; z.len()];
            r.evaluate(&z, RegionGradient::Path, Some(&mut grad));
            for v in 0..z.len() {
                // Small: D has ReLU kinks and R best-path switches within a larger step.
                let h = 2e-4f32;
                let (mut zp, mut zm) = (z.clone(), z.clone());
                zp[v] += h;
                zm[v] -= h;
                let fd = (r.evaluate(&zp, RegionGradient::Path, None) - r.evaluate(&zm, RegionGradient::Path, None))
                    / f64::from(zp[v] - zm[v]);
                // Best paths can switch within the step; random z makes that rare.
                let tol = 1e-2 * fd.abs().max(grad[v].abs()) + 1e-9;
                assert!((fd - grad[v]).abs() < tol, "seed {seed} var {v}: fd {fd} vs {}", grad[v]);
            }
        }
    }

    #[test]
    fn direct_gradient_is_minus_the_pair_cost_of_adjacent_regions() {
        let map = graph_map(4, &[(0, 1), (1, 2), (2, 3)], 3);
        let r = RegionCost::new(&map, 35.0, 1.0, PairCost::AreaAndDepth);
        let mut grad = vec![0.0; 3];
        r.evaluate(&[0.3, 0.3, 0.3], RegionGradient::Direct, Some(&mut grad));
        assert!((grad[0] + pair_cost(&r, 0, 1)).abs() < 1e-12);
        assert!((grad[2] + pair_cost(&r, 2, 3)).abs() < 1e-12);
    }
}
