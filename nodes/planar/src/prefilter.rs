//! The prefilter (SPEC 4, paper 3.5), with one extension.
//!
//! Repeated until a pass removes nothing, each pass on the map rebuilt from the curves kept so far:
//! 1. interior curves (same region on both sides) shorter than `sqrt(alpha)` are deleted;
//! 2. islands (exactly one neighbour) with area below `alpha` are deleted by deleting every
//!    curve that bounds them or lies inside them: they merge into their one neighbour;
//! 3. *extension:* sub-pixel slivers, which are everywhere between near-duplicate lines in real
//!    drawings, are merged into the neighbour they share the longest boundary with (ties: the
//!    lower region index), by deleting the curves between the two. A sliver is a region with an
//!    area below `sliver_area` (1 px^2 by default) or a mean width (2 area / outline) below
//!    `sliver_width` (0.5 px): at a 1 px stroke its two sides draw as one line. A sliver that
//!    neighbour lies on both sides of (it holds over 3/4 of the sliver's outline) lies between a
//!    line and its near-duplicate inside that neighbour: its longest side stays (the line, now
//!    inside the neighbour, for rule 1 to judge) and only the others go, since deleting them all
//!    would cut a gap into the line. For the same reason a sliver is never an island.
//!
//! Then the map is rebuilt with its label image, and one z per variable is drawn uniformly in
//! [0.1, 0.2] from the seed (SplitMix64, in variable order).
//!
//! *Extension (sequences, SPEC 9):* over a shot with `keyframe_stride`, every frame but frame 0
//! reads what its keyframes deleted ([`Coherence`]: the keyframes chained from frame 0 as
//! `optimize` reads them, curves matched through the mesh edges they lie on,
//! [`crate::correspond`]) and each rule applies with hysteresis around it: a curve the keyframes
//! kept goes only below `1 - hysteresis` times the rule's length (or, for an island, area bound),
//! one they deleted already below `1 + hysteresis` times it; a sliver merges into the neighbour
//! the keyframes merged it with when they did. A curve a little over or under the bound stays
//! as the keyframes decided instead of coming and going from frame to frame.

use regionink_core::{Lines, Params};
use std::collections::{HashMap, HashSet};

use glam::DVec2;
use regionink_core::planar::{Curve, PlanarMap, PrefilterStats};
use regionink_core::{Buffers, StageError};
use serde::{Deserialize, Serialize};

use crate::build::{Tolerances, build_topology};
use crate::correspond::{EdgeKey, Piece, SegmentGrid, decided, interpolate, keyframe_prior, pieces_of};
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
    /// px; regions whose mean width (2 area / outline) is below this are slivers too: a line
    /// and its near-duplicate (0 is off)
    #[param(min = 0.0, max = 100.0)]
    pub sliver_width: f64,
    /// extension (sequences, SPEC 9): every frame but frame 0 of a shot decides with hysteresis
    /// around what its keyframes (0, K, 2K, ..., chained as `optimize` chains them) deleted
    /// (needs the `lines` input); 0: every frame alone
    #[param(min = 0, max = 100000)]
    pub keyframe_stride: u32,
    /// with `keyframe_stride`: a curve the keyframes kept goes only below (1 - this) times a
    /// rule's bound, one they deleted already below (1 + this) times it
    #[param(min = 0.0, max = 0.9)]
    pub hysteresis: f64,
}

impl Default for PrefilterParams {
    fn default() -> Self {
        Self { alpha: 35.0, seed: 0, sliver_area: 1.0, sliver_width: 0.5, keyframe_stride: 0, hysteresis: 0.25 }
    }
}

/// What the keyframes of a shot deleted, as priors for the curves of another frame.
pub struct Coherence {
    /// This frame's lines, to find the mesh edges under its curves.
    grid: SegmentGrid,
    /// Per keyframe: the pieces of its input map's curves and whether it kept each (1) or
    /// deleted it (0).
    keyframes: Vec<(Vec<Vec<Piece>>, Vec<f32>)>,
    /// Where this frame lies between two keyframes (0 at the first), when it has two.
    between: f32,
}

impl Coherence {
    /// The priors of a frame drawn with `lines` from its keyframes, each given by its input map,
    /// the lines that map was built from and its prefiltered map; `between` is where the frame
    /// lies between two keyframes (0 at the first).
    pub fn new(lines: &Lines, keyframes: &[(&PlanarMap, &Lines, &PlanarMap)], between: f32) -> Self {
        let keyframes =
            keyframes.iter().map(|&(input, lines, output)| kept_at_keyframe(input, lines, output)).collect();
        Self { grid: SegmentGrid::new(lines), keyframes, between }
    }

    /// Per curve: whether the keyframes kept what it lies on (`None`: no correspondence).
    fn kept(&self, vertices: &[DVec2], curves: &[Curve]) -> Vec<Option<bool>> {
        let pieces = pieces_of(&self.grid, vertices, curves);
        let priors: Vec<Vec<Option<f32>>> =
            self.keyframes.iter().map(|(key_pieces, kept)| keyframe_prior(&pieces, key_pieces, kept)).collect();
        let prior = match priors.as_slice() {
            [first, second] => decided(&interpolate(first, second, self.between)),
            [one] => decided(one),
            _ => vec![None; curves.len()],
        };
        prior.into_iter().map(|p| p.map(|z| z >= 0.5)).collect()
    }
}

/// Per curve of a keyframe's input map: 1 where its prefiltered map still has a curve on most of
/// its length's mesh edges, else 0; with the pieces of those curves.
fn kept_at_keyframe(input: &PlanarMap, lines: &Lines, output: &PlanarMap) -> (Vec<Vec<Piece>>, Vec<f32>) {
    let grid = SegmentGrid::new(lines);
    let pieces = pieces_of(&grid, &input.vertices, &input.curves);
    let kept_edges: HashSet<EdgeKey> =
        pieces_of(&grid, &output.vertices, &output.curves).iter().flatten().map(|p| p.edge).collect();
    let kept = pieces
        .iter()
        .map(|bag| {
            let total: f64 = bag.iter().map(|p| p.length).sum();
            let on: f64 = bag.iter().filter(|p| kept_edges.contains(&p.edge)).map(|p| p.length).sum();
            if total > 0.0 && on >= 0.5 * total { 1.0 } else { 0.0 }
        })
        .collect();
    (pieces, kept)
}

/// A rule's bound for a curve (or island) the keyframes kept (`Some(true)`), deleted
/// (`Some(false)`) or have nothing on (`None`): the bound times `1 -+ h`.
fn hysteresis_scale(kept: Option<bool>, h: f64) -> f64 {
    match kept {
        Some(true) => 1.0 - h,
        Some(false) => 1.0 + h,
        None => 1.0,
    }
}

use regionink_core::rng::SplitMix64;

/// One z per variable, uniform in [0.1, 0.2].
pub fn initial_z(variables: usize, seed: u64) -> Vec<f32> {
    let mut rng = SplitMix64(seed);
    (0..variables).map(|_| (0.1 + 0.1 * rng.next_f64()).clamp(0.1, 0.2) as f32).collect()
}

/// Which curves one pass deletes, with the per-rule counts added to `stats`.
/// A sliver's neighbour that holds more than this share of its outline lies on both sides of it.
const BOTH_SIDES: f64 = 0.75;

/// `kept`: per curve, what the keyframes did with it (empty: no keyframes).
fn pass(
    curves: &[Curve],
    areas: &[f64],
    neighbours: &[Vec<u32>],
    p: &PrefilterParams,
    kept: &[Option<bool>],
    stats: &mut PrefilterStats,
) -> Vec<bool> {
    let mut delete = vec![false; curves.len()];
    let min_len = p.alpha.sqrt();
    let h = p.hysteresis;
    let kept_of = |i: usize| kept.get(i).copied().flatten();
    for (i, c) in curves.iter().enumerate() {
        if c.is_interior() && c.length < min_len * hysteresis_scale(kept_of(i), h) {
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
    // An island's keyframe decision: what most of its outline's length (among the curves the
    // keyframes have) was.
    let island_kept = |r: usize| {
        let (mut on, mut with) = (0.0, 0.0);
        for &c in &touching[r] {
            if let Some(k) = kept_of(c as usize) {
                with += curves[c as usize].length;
                on += if k { curves[c as usize].length } else { 0.0 };
            }
        }
        (with > 0.0).then_some(on >= 0.5 * with)
    };
    let outline: Vec<f64> = (0..n)
        .map(|r| touching[r].iter().map(|&c| &curves[c as usize]).filter(|c| !c.is_interior()).map(|c| c.length).sum())
        .collect();
    let slivers_on = p.sliver_area > 0.0 || p.sliver_width > 0.0;
    let is_sliver = |r: usize| {
        slivers_on && (areas[r] < p.sliver_area || (outline[r] > 0.0 && 2.0 * areas[r] / outline[r] < p.sliver_width))
    };
    let mut island = vec![false; n];
    for r in 0..n {
        if !is_sliver(r) && neighbours[r].len() == 1 && areas[r] < p.alpha * hysteresis_scale(island_kept(r), h).powi(2)
        {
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
    if slivers_on {
        for r in 0..n {
            if island[r] || !is_sliver(r) || neighbours[r].is_empty() {
                continue;
            }
            // Per neighbour: the shared length the keyframes deleted, and all of it. The
            // neighbour the keyframes merged the sliver with comes first, then the longest.
            let mut shared: HashMap<u32, (f64, f64)> = HashMap::new();
            for &ci in &touching[r] {
                let c = &curves[ci as usize];
                if c.is_interior() {
                    continue;
                }
                let other = if c.left == r as u32 { c.right } else { c.left };
                let entry = shared.entry(other).or_default();
                if kept_of(ci as usize) == Some(false) {
                    entry.0 += c.length;
                }
                entry.1 += c.length;
            }
            let rank = |a: &(f64, f64)| (a.0 > 0.0, a.1);
            let Some((&best, _)) = shared.iter().max_by(|a, b| {
                let (ra, rb) = (rank(a.1), rank(b.1));
                ra.0.cmp(&rb.0).then(ra.1.total_cmp(&rb.1)).then(b.0.cmp(a.0))
            }) else {
                continue;
            };
            stats.slivers += 1;
            let between: Vec<u32> = touching[r]
                .iter()
                .copied()
                .filter(|&ci| {
                    let c = &curves[ci as usize];
                    !c.is_interior() && (if c.left == r as u32 { c.right } else { c.left }) == best
                })
                .collect();
            // A doubled line inside `best`: its longest side stays.
            let both_sides = shared[&best].1 > BOTH_SIDES * outline[r];
            let stays = if both_sides && between.len() > 1 {
                between
                    .iter()
                    .copied()
                    .max_by(|&a, &b| curves[a as usize].length.total_cmp(&curves[b as usize].length).then(b.cmp(&a)))
            } else {
                None
            };
            for ci in between {
                if Some(ci) != stays && !delete[ci as usize] {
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
    prefilter_coherent(map, buffers, p, None, cancelled)
}

/// [`prefilter`] with, over a shot, hysteresis around what the keyframes deleted.
pub fn prefilter_coherent(
    map: &PlanarMap,
    buffers: &Buffers,
    p: &PrefilterParams,
    coherence: Option<&Coherence>,
    cancelled: &dyn Fn() -> Result<(), StageError>,
) -> Result<PlanarMap, StageError> {
    let kept = |vertices: &[DVec2], curves: &[Curve]| coherence.map_or(Vec::new(), |c| c.kept(vertices, curves));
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
    let mut delete = pass(&map.curves, &areas, &neighbours, p, &kept(&map.vertices, &map.curves), &mut stats);
    stats.passes = 1;
    let build_stats = map.stats.clone();
    let mut topo = build_topology(map.width, map.height, &kept_segments(&map.vertices, &map.curves, &delete), exact)?;
    // Every pass deletes at least one curve, so this ends; the bound is a guard.
    while delete.iter().any(|&d| d) && stats.passes <= map.curves.len() + 1 {
        cancelled()?;
        delete = pass(&topo.curves, &topo.areas, &topo.neighbours, p, &kept(&topo.vertices, &topo.curves), &mut stats);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::build::segments_of;
    use crate::synthetic::fake_buffers;
    use regionink_core::{LineKind, LineVertex, MeshEdge, Polyline};

    /// A line on consecutive mesh vertices from `first_vertex` of `object`.
    fn line(object: u32, points: &[(f64, f64)], first_vertex: u32, closed: bool) -> Polyline {
        let vertices = points
            .iter()
            .enumerate()
            .map(|(k, &(x, y))| {
                let v = first_vertex + k as u32;
                let point = glam::Vec3::new(x as f32, y as f32, 0.0);
                LineVertex {
                    pos: DVec2::new(x, y),
                    point,
                    depth: 0.5,
                    edge: MeshEdge { a: v.saturating_sub(1), b: v.max(1) },
                    object,
                    rest: point,
                }
            })
            .collect();
        Polyline { kind: LineKind::Crease, object, closed, vertices }
    }

    /// A frame: a box with a line `length` px long inside it (an interior curve), on the same
    /// mesh edges whatever its length.
    fn frame(length: f64) -> (Lines, PlanarMap) {
        let (w, h) = (120u32, 80u32);
        let polylines = vec![
            line(0, &[(20.5, 20.5), (100.5, 20.5), (100.5, 60.5), (20.5, 60.5)], 10, true),
            line(1, &[(40.5, 40.5), (40.5 + length, 40.5)], 30, false),
        ];
        let lines = Lines { width: w, height: h, polylines, ..Default::default() };
        let exact = Tolerances { snap_tolerance: 0.0, merge_distance: 0.0, extend_tolerance: 0.0 };
        let topo = build_topology(w, h, &segments_of(&lines), exact).unwrap();
        let map = finish(topo, &fake_buffers(w, h)).unwrap();
        (lines, map)
    }

    fn keeps_the_line(map: &PlanarMap, coherence: Option<&Coherence>, p: &PrefilterParams) -> bool {
        let out = prefilter_coherent(map, &fake_buffers(map.width, map.height), p, coherence, &|| Ok(())).unwrap();
        out.curves.iter().any(Curve::is_interior)
    }

    /// A 60 px line inside a box, its middle 40 px drawn twice (0.4 px apart at most): the thin
    /// region between the two is a sliver the box lies on both sides of, so one of the two stays
    /// and the line is whole. Taken as an island (area 8 px^2 < alpha, as it was before slivers
    /// had a width) it went with both its sides: a 40 px gap in the line.
    #[test]
    fn a_line_drawn_twice_inside_a_region_stays_once() {
        let (w, h) = (120u32, 80u32);
        let polylines = vec![
            line(0, &[(20.5, 20.5), (100.5, 20.5), (100.5, 60.5), (20.5, 60.5)], 10, true),
            line(1, &[(30.5, 40.5), (40.5, 40.5), (60.5, 40.5), (80.5, 40.5), (90.5, 40.5)], 30, false),
            line(2, &[(40.5, 40.5), (60.5, 40.9), (80.5, 40.5)], 50, false),
        ];
        let lines = Lines { width: w, height: h, polylines, ..Default::default() };
        let exact = Tolerances { snap_tolerance: 0.0, merge_distance: 0.0, extend_tolerance: 0.0 };
        let map = finish(build_topology(w, h, &segments_of(&lines), exact).unwrap(), &fake_buffers(w, h)).unwrap();
        assert_eq!(map.regions.len(), 3, "outside, the box, the thin region between the two lines");
        let interior = |p: &PrefilterParams| {
            let out = prefilter(&map, &fake_buffers(w, h), p, &|| Ok(())).unwrap();
            (out.curves.iter().filter(|c| c.is_interior()).map(|c| c.length).sum::<f64>(), out.prefilter.unwrap())
        };
        let (length, stats) = interior(&PrefilterParams::default());
        assert!((length - 60.0).abs() < 0.1, "the line stays whole: {length} px");
        assert_eq!((stats.slivers, stats.sliver_curves, stats.islands), (1, 1, 0));
        let (gone, _) = interior(&PrefilterParams { sliver_width: 0.0, ..PrefilterParams::default() });
        assert!((gone - 20.0).abs() < 0.1, "as an island both middles go: {gone} px");
    }

    /// Rule 1 at sqrt(35) = 5.9 px: alone, a 5.5 px line goes and a 6.5 px one stays; after a
    /// keyframe that kept it the 5.5 px line stays (the bound is 0.75 of it), after one that
    /// deleted it the 6.5 px line goes (1.25 of it); a line well under the bound goes whatever
    /// the keyframe did, and without hysteresis every frame decides alone.
    #[test]
    fn a_curve_near_the_bound_stays_as_its_keyframe_decided() {
        let p = PrefilterParams::default();
        let (short_lines, short) = frame(5.5);
        let (long_lines, long) = frame(6.5);
        assert!(!keeps_the_line(&short, None, &p) && keeps_the_line(&long, None, &p));
        let kept_at_key = prefilter(&long, &fake_buffers(120, 80), &p, &|| Ok(())).unwrap();
        let deleted_at_key = prefilter(&short, &fake_buffers(120, 80), &p, &|| Ok(())).unwrap();
        let after_kept = Coherence::new(&short_lines, &[(&long, &long_lines, &kept_at_key)], 0.0);
        assert!(keeps_the_line(&short, Some(&after_kept), &p), "kept at the keyframe: stays");
        let after_deleted = Coherence::new(&long_lines, &[(&short, &short_lines, &deleted_at_key)], 0.0);
        assert!(!keeps_the_line(&long, Some(&after_deleted), &p), "deleted at the keyframe: goes");
        let (tiny_lines, tiny) = frame(4.0);
        let after_kept_tiny = Coherence::new(&tiny_lines, &[(&long, &long_lines, &kept_at_key)], 0.0);
        assert!(!keeps_the_line(&tiny, Some(&after_kept_tiny), &p), "4 px is under 0.75 of the bound");
        let none = PrefilterParams { hysteresis: 0.0, ..p.clone() };
        assert!(
            !keeps_the_line(&short, Some(&after_kept), &none) && keeps_the_line(&long, Some(&after_deleted), &none)
        );
        // Between two keyframes that disagree, the nearer one decides.
        let both = [(&long, &long_lines, &kept_at_key), (&short, &short_lines, &deleted_at_key)];
        assert!(keeps_the_line(&short, Some(&Coherence::new(&short_lines, &both, 0.25)), &p));
        assert!(!keeps_the_line(&short, Some(&Coherence::new(&short_lines, &both, 0.75)), &p));
    }
}
