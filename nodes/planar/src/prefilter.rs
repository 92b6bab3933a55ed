//! The prefilter (SPEC 4, paper 3.5), with one extension.
//!
//! Repeated until a pass removes nothing, each pass on the map rebuilt from the curves kept so far:
//! 1. interior curves (same region on both sides) shorter than `sqrt(alpha)` are deleted;
//! 2. islands (exactly one neighbour) with area below `alpha` are deleted by deleting every
//!    curve that bounds them or lies inside them: they merge into their one neighbour;
//! 3. *extension:* sub-pixel slivers (area below `sliver_area`, 1 px^2 by default), which are
//!    everywhere between near-duplicate lines in real drawings, are merged into the neighbour
//!    they share the longest boundary with (ties: the lower region index), by deleting the
//!    curves between the two.
//!
//! Then the map is rebuilt with its label image, and one z per variable is drawn uniformly in
//! [0.1, 0.2] from the seed (SplitMix64, in variable order).

use regionink_core::Params;
use std::collections::HashMap;

use glam::DVec2;
use regionink_core::planar::{Curve, PlanarMap, PrefilterStats};
use regionink_core::{Buffers, StageError};
use serde::{Deserialize, Serialize};

use crate::build::{Tolerances, build_topology};
use crate::labels::finish;

/// Parameters of `prefilter`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Params)]
#[serde(default, deny_unknown_fields)]
pub struct PrefilterParams {
    /// scale in px: interior curves below sqrt(alpha) px and islands below alpha px^2 go
    #[param(min = 0.0, max = 1e6)]
    pub alpha: f64,
    /// seed of the initial z
    pub seed: u64,
    /// px^2; regions smaller than this are slivers and merge into a neighbour (0 is off)
    #[param(min = 0.0, max = 1e6)]
    pub sliver_area: f64,
}

impl Default for PrefilterParams {
    fn default() -> Self {
        Self { alpha: 35.0, seed: 0, sliver_area: 1.0 }
    }
}

use regionink_core::rng::SplitMix64;

/// One z per variable, uniform in [0.1, 0.2].
pub fn initial_z(variables: usize, seed: u64) -> Vec<f32> {
    let mut rng = SplitMix64(seed);
    (0..variables).map(|_| (0.1 + 0.1 * rng.next_f64()).clamp(0.1, 0.2) as f32).collect()
}

/// Which curves one pass deletes, with the per-rule counts added to `stats`.
fn pass(
    curves: &[Curve],
    areas: &[f64],
    neighbours: &[Vec<u32>],
    p: &PrefilterParams,
    stats: &mut PrefilterStats,
) -> Vec<bool> {
    let mut delete = vec![false; curves.len()];
    let min_len = p.alpha.sqrt();
    for (i, c) in curves.iter().enumerate() {
        if c.is_interior() && c.length < min_len {
            delete[i] = true;
            stats.short_interior_curves += 1;
        }
    }
    // Curves touching each region, and shared boundary lengths.
    let n = areas.len();
    let mut touching: Vec<Vec<u32>> = vec![Vec::new(); n];
    for (i, c) in curves.iter().enumerate() {
        for r in [c.left, c.right] {
            if (r as usize) < n && touching[r as usize].last() != Some(&(i as u32)) {
                touching[r as usize].push(i as u32);
            }
        }
    }
    let mut island = vec![false; n];
    for r in 0..n {
        if neighbours[r].len() == 1 && areas[r] < p.alpha {
            island[r] = true;
            stats.islands += 1;
            for &c in &touching[r] {
                if !delete[c as usize] {
                    delete[c as usize] = true;
                    stats.island_curves += 1;
                }
            }
        }
    }
    if p.sliver_area > 0.0 {
        for r in 0..n {
            if island[r] || areas[r] >= p.sliver_area || neighbours[r].is_empty() {
                continue;
            }
            let mut shared: HashMap<u32, f64> = HashMap::new();
            for &c in &touching[r] {
                let c = &curves[c as usize];
                if c.is_interior() {
                    continue;
                }
                let other = if c.left == r as u32 { c.right } else { c.left };
                *shared.entry(other).or_default() += c.length;
            }
            let Some((&best, _)) = shared.iter().max_by(|a, b| a.1.total_cmp(b.1).then(b.0.cmp(a.0))) else {
                continue;
            };
            stats.slivers += 1;
            for &ci in &touching[r] {
                let c = &curves[ci as usize];
                let other = if c.left == r as u32 { c.right } else { c.left };
                if other == best && !delete[ci as usize] {
                    delete[ci as usize] = true;
                    stats.sliver_curves += 1;
                }
            }
        }
    }
    delete
}

fn kept_segments(vertices: &[DVec2], curves: &[Curve], delete: &[bool]) -> Vec<[DVec2; 2]> {
    curves
        .iter()
        .zip(delete)
        .filter(|(_, d)| !**d)
        .flat_map(|(c, _)| c.segments().map(|[a, b]| [vertices[a as usize], vertices[b as usize]]))
        .collect()
}

/// Runs the prefilter on `map`; `buffers` give the rebuilt map's labels and depths.
pub fn prefilter(
    map: &PlanarMap,
    buffers: &Buffers,
    p: &PrefilterParams,
    cancelled: &dyn Fn() -> Result<(), StageError>,
) -> Result<PlanarMap, StageError> {
    let mut stats = PrefilterStats {
        alpha: p.alpha,
        seed: p.seed,
        curves_before: map.curves.len(),
        regions_before: map.regions.len(),
        ..Default::default()
    };
    // The map's curves are constraint chains of one triangulation: rebuilt without snapping or
    // merging they give the same vertices, with no new crossing.
    let exact = Tolerances { snap_tolerance: 0.0, merge_distance: 0.0, extend_tolerance: 0.0 };
    let areas: Vec<f64> = map.regions.iter().map(|r| r.area).collect();
    let neighbours: Vec<Vec<u32>> = map.regions.iter().map(|r| r.neighbours.clone()).collect();
    let mut delete = pass(&map.curves, &areas, &neighbours, p, &mut stats);
    stats.passes = 1;
    let build_stats = map.stats.clone();
    let mut topo = build_topology(map.width, map.height, &kept_segments(&map.vertices, &map.curves, &delete), exact)?;
    // Every pass deletes at least one curve, so this ends; the bound is a guard.
    while delete.iter().any(|&d| d) && stats.passes <= map.curves.len() + 1 {
        cancelled()?;
        delete = pass(&topo.curves, &topo.areas, &topo.neighbours, p, &mut stats);
        stats.passes += 1;
        if delete.iter().any(|&d| d) {
            topo = build_topology(map.width, map.height, &kept_segments(&topo.vertices, &topo.curves, &delete), exact)?;
        }
    }
    let mut out = finish(topo, buffers)?;
    // Keep what the original build did to its input (the rebuilds did nothing).
    out.stats = regionink_core::planar::BuildStats {
        unclaimed_pixels: out.stats.unclaimed_pixels,
        dangling_ends: out.stats.dangling_ends,
        ..build_stats
    };
    out.z = initial_z(out.variables.len(), p.seed);
    out.prefilter = Some(stats);
    Ok(out)
}
