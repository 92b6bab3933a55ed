//! Thresholding (SPEC 6, paper 4): delete every priority below tau, merge the regions a deleted
//! curve separated (union-find, transitive), rebuild the planar map from the kept curves alone,
//! and carry each original region's attributes to the merged region that contains it.
//!
//! Owns [`rebuild`] (a planar map and a keep flag per curve to a [`Simplified`] drawing, whoever
//! decided what to keep), [`threshold`] (the keep flags from optimized priorities and tau, then
//! silhouettes before details) and [`unsimplified`] (every curve kept, every region its own).
//!
//! **Silhouettes before details (issue 17, extension of SPEC 6, on by default):** between the
//! keep flags and the rebuild, [`keep_silhouettes`] keeps again the outline of every part of an
//! object that merged into what encloses it (the background, or a region it was nested in) while
//! a curve inside it stayed: an object's outline is never removed while its interior lines stay.
//! The rule, and why the outline is kept rather than the inner curves dropped, are in
//! [`crate::silhouettes`]; [`threshold_with`] switches it off.
//!
//! **Parts of deleted curves (issue 18, in a shot):** a deleted curve whose keyframes kept part
//! of it (`Priorities::part_prior`: a junction of theirs missing at this frame joined a kept line
//! to a deleted one) has that part drawn as a line hanging from its junction into the merged
//! region (`kept_parts`); it ends inside the region, so it changes no region. Likewise a kept
//! interior curve whose keyframes deleted a run at its free end is drawn without it
//! (`trimmed_ends`).
//!
//! **Invariant (checked on every run, and an error if it fails):** the rebuilt map has exactly
//! the merged regions the union-find tracked — every original region lies in one rebuilt
//! region, two original regions share a rebuilt region exactly when they were merged, and every
//! rebuilt region holds at least one original region. No gaps, no leaks. (Degenerate slivers
//! under 1e-6 px^2, which only a map that was not prefiltered has, follow their merged group.)

use crate::build::{Tolerances, build_topology, closest};
use crate::debug::colour;
use crate::silhouettes::{Restored, keep_silhouettes};
use glam::DVec2;
use rayon::prelude::*;
use regionink_core::planar::Triangle;
use regionink_core::union_find::UnionFind;
use regionink_core::{
    Buffers, NO_TRIANGLE, PlanarMap, Priorities, PriorityIndex, Simplified, SimplifiedRegion, StageError,
};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::ops::Range;

/// SPEC 6's threshold: priorities below it are deleted (the `threshold` stage's default tau, and
/// the low mark of the optimizer's intermittent thresholding).
pub const TAU: f32 = 0.1;

/// A kept part of a deleted curve (`kept_parts`) this close to a kept line is a near-duplicate of
/// it and is not drawn (px).
const DUPLICATE_PX: f64 = 2.0;

/// The shortest kept part of a deleted curve that is drawn (px): shorter ones are mostly a few
/// pieces matched to another line of the keyframe where lines meet at a grazing angle.
const MIN_PART_PX: f64 = 24.0;

/// Regions smaller than this (px^2) are degenerate slivers, followed rather than located.
const DEGENERATE_AREA: f64 = 1e-6;

/// Which curves of `map` survive priorities `p` at threshold `tau`.
pub fn kept_curves(map: &PlanarMap, p: &Priorities, tau: f32) -> Result<Vec<bool>, StageError> {
    let expected = match p.index {
        PriorityIndex::Variables => map.variables.len(),
        PriorityIndex::Curves => map.curves.len(),
    };
    if p.z.len() != expected {
        return Err(StageError::new(format!(
            "the priorities have {} entries but the map has {expected} {} (were they optimized on another map?)",
            p.z.len(),
            if p.index == PriorityIndex::Variables { "variables" } else { "curves" }
        )));
    }
    let priors_fit = (p.prior.is_empty() || p.prior.len() == expected)
        && (p.curve_prior.is_empty() || p.curve_prior.len() == map.curves.len())
        && (p.part_prior.is_empty()
            || p.part_prior.len() == map.curves.len()
                && p.part_prior.iter().zip(&map.curves).all(|(s, c)| s.is_empty() || s.len() == c.segments().count()));
    if !priors_fit {
        return Err(StageError::new(
            "the priorities' keyframe priors do not fit the map (were they optimized on another map?)",
        ));
    }
    Ok(p.curve_values(map).into_iter().map(|z| z >= tau).collect())
}

/// A point strictly inside region `r` of `map`: the centroid of its largest triangle.
fn inner_points(map: &PlanarMap) -> Vec<Option<DVec2>> {
    let mut best: Vec<(f64, Option<DVec2>)> = vec![(-1.0, None); map.regions.len()];
    for t in &map.triangles {
        let [a, b, c] = t.v.map(|i| map.vertices[i as usize]);
        let area = ((b - a).perp_dot(c - a) / 2.0).abs();
        let slot = &mut best[t.region as usize];
        if area > slot.0 {
            *slot = (area, Some((a + b + c) / 3.0));
        }
    }
    best.into_iter().map(|(_, p)| p).collect()
}

/// Triangles bucketed on a grid, for point location.
struct Locator<'a> {
    vertices: &'a [DVec2],
    triangles: &'a [Triangle],
    cell: f64,
    cols: usize,
    rows: usize,
    buckets: Vec<Vec<u32>>,
}

impl<'a> Locator<'a> {
    fn new(width: u32, height: u32, vertices: &'a [DVec2], triangles: &'a [Triangle]) -> Self {
        let (w, h) = (f64::from(width).max(1.0), f64::from(height).max(1.0));
        let cell = ((w * h) / (triangles.len().max(1) as f64)).sqrt().max(1.0) * 2.0;
        let (cols, rows) = ((w / cell).ceil() as usize + 1, (h / cell).ceil() as usize + 1);
        let mut buckets = vec![Vec::new(); cols * rows];
        for (i, t) in triangles.iter().enumerate() {
            let p = t.v.map(|v| vertices[v as usize]);
            let lo = p[0].min(p[1]).min(p[2]);
            let hi = p[0].max(p[1]).max(p[2]);
            let c0 = ((lo.x / cell).floor().max(0.0) as usize).min(cols - 1);
            let c1 = ((hi.x / cell).floor().max(0.0) as usize).min(cols - 1);
            let r0 = ((lo.y / cell).floor().max(0.0) as usize).min(rows - 1);
            let r1 = ((hi.y / cell).floor().max(0.0) as usize).min(rows - 1);
            for r in r0..=r1 {
                for c in c0..=c1 {
                    buckets[r * cols + c].push(i as u32);
                }
            }
        }
        Self { vertices, triangles, cell, cols, rows, buckets }
    }

    /// The region whose triangle contains `p` most deeply (largest smallest barycentric weight).
    fn region_at(&self, p: DVec2) -> Option<u32> {
        let c = ((p.x / self.cell).floor().max(0.0) as usize).min(self.cols - 1);
        let r = ((p.y / self.cell).floor().max(0.0) as usize).min(self.rows - 1);
        let mut best: Option<(f64, &Triangle)> = None;
        for &i in &self.buckets[r * self.cols + c] {
            let t = &self.triangles[i as usize];
            let [a, b, cc] = t.v.map(|v| self.vertices[v as usize]);
            let area = (b - a).perp_dot(cc - a);
            if area == 0.0 {
                continue;
            }
            let w0 = (b - p).perp_dot(cc - p) / area;
            let w1 = (cc - p).perp_dot(a - p) / area;
            let w2 = 1.0 - w0 - w1;
            let depth = w0.min(w1).min(w2);
            if best.is_none_or(|(d, _)| depth > d) {
                best = Some((depth, t));
            }
        }
        best.filter(|(d, _)| *d > -1e-9).map(|(_, t)| t.region)
    }
}

/// Thresholds `map` with priorities `p` at `tau`, silhouettes before details; `buffers` give the
/// rebuilt map's labels, depths and normals; the original regions' colours are those
/// `planar_image` draws with `colour_seed`.
pub fn threshold(
    map: &PlanarMap,
    p: &Priorities,
    buffers: &Buffers,
    tau: f32,
    colour_seed: u64,
) -> Result<Simplified, StageError> {
    threshold_with(map, p, buffers, tau, colour_seed, true)
}

/// [`threshold`] with the silhouette rule ([`crate::silhouettes`]) on or off
/// (`silhouettes: false` is SPEC 6 as written: every variable below tau deleted).
pub fn threshold_with(
    map: &PlanarMap,
    p: &Priorities,
    buffers: &Buffers,
    tau: f32,
    colour_seed: u64,
    silhouettes: bool,
) -> Result<Simplified, StageError> {
    let Decided { keep, restored, trimmed, parts } = decide(map, p, tau, silhouettes)?;
    let parts = parts
        .into_iter()
        .flat_map(|(c, run)| {
            let segments: Vec<[u32; 2]> = map.curves[c].segments().collect();
            segments[run].iter().map(|s| s.map(|v| map.vertices[v as usize])).collect::<Vec<_>>()
        })
        .collect();
    let mut s = rebuild_with_parts(map, &keep, &Drawn { parts, trimmed }, tau, buffers, colour_seed)?;
    s.restored_outlines = restored.outlines;
    s.restored_outline_curves = restored.curves;
    Ok(s)
}

/// What [`threshold`] draws of each curve, segment by segment ([`regionink_core::planar::Curve::segments`]):
/// a kept curve's segments (but a trimmed run), a deleted curve's kept parts. In a shot, the frames
/// after a keyframe read its decisions from this, so they hold what it drew, not only which
/// curves it kept.
pub fn drawn_segments(map: &PlanarMap, p: &Priorities, tau: f32) -> Result<Vec<Vec<bool>>, StageError> {
    let Decided { keep, trimmed, parts, .. } = decide(map, p, tau, true)?;
    let mut drawn: Vec<Vec<bool>> = map
        .curves
        .iter()
        .zip(&keep)
        .enumerate()
        .map(|(c, (curve, &kept))| {
            let range = trimmed.get(&c).cloned().unwrap_or(0..usize::MAX);
            (0..curve.segments().count()).map(|k| kept && range.contains(&k)).collect()
        })
        .collect();
    for (c, run) in parts {
        for flag in &mut drawn[c][run] {
            *flag = true;
        }
    }
    Ok(drawn)
}

/// What `threshold` decides of every curve: kept or not, the outlines silhouettes-before-details
/// restored, the trimmed runs of kept curves and the kept parts (curve, segments) of deleted ones.
/// The one place both the drawing ([`threshold_with`]) and its reading by later frames
/// ([`drawn_segments`]) take it from.
struct Decided {
    keep: Vec<bool>,
    restored: Restored,
    trimmed: HashMap<usize, Range<usize>>,
    parts: Vec<(usize, Range<usize>)>,
}

fn decide(map: &PlanarMap, p: &Priorities, tau: f32, silhouettes: bool) -> Result<Decided, StageError> {
    let mut keep = kept_curves(map, p, tau)?;
    let restored = if silhouettes { keep_silhouettes(map, &mut keep) } else { Restored::default() };
    let trimmed = trimmed_ends(map, p, &keep);
    let parts = kept_parts(map, p, &keep, &trimmed);
    Ok(Decided { keep, restored, trimmed, parts })
}

/// How many ends of the curves `counted` picks lie at each vertex (a closed curve's two at its
/// first vertex: its junction, when it hangs from one).
fn ends_at(map: &PlanarMap, counted: impl Fn(usize) -> bool) -> HashMap<u32, u32> {
    let mut ends: HashMap<u32, u32> = HashMap::new();
    for (_, c) in map.curves.iter().enumerate().filter(|(i, _)| counted(*i)) {
        for v in [c.vertices[0], c.vertices[c.vertices.len() - 1]] {
            *ends.entry(v).or_default() += 1;
        }
    }
    ends
}

/// A map taken as it is: every curve kept, every region its own (for stylizing an unsimplified
/// drawing, and for the naive comparison's original regions). Its recorded tau is 0.
pub fn unsimplified(map: &PlanarMap, buffers: &Buffers, colour_seed: u64) -> Result<Simplified, StageError> {
    rebuild(map, &vec![true; map.curves.len()], 0.0, buffers, colour_seed)
}

/// In a shot, the segments of deleted curves that their keyframes kept (`Priorities::part_prior`):
/// a curve that joins, at this frame only, a line the keyframes kept to one they deleted keeps
/// drawing the kept one, as a line hanging into the region its deletion merges. A run of kept
/// segments is drawn when it starts at an end of its curve shared with a kept curve, or at a free
/// end of the map (the end of a line, where nothing else meets it), so it never floats; is at
/// least [`MIN_PART_PX`] long; and is not beside a kept line (a near-duplicate).
fn kept_parts(
    map: &PlanarMap,
    p: &Priorities,
    keep: &[bool],
    trimmed: &HashMap<usize, Range<usize>>,
) -> Vec<(usize, Range<usize>)> {
    let mixed_and_deleted = |(c, &kept): (usize, &bool)| !kept && !p.part_prior[c].is_empty();
    if p.part_prior.len() != map.curves.len() || !keep.iter().enumerate().any(mixed_and_deleted) {
        return Vec::new();
    }
    let mut kept_ends = std::collections::HashSet::new();
    for (index, (c, _)) in map.curves.iter().zip(keep).enumerate().filter(|(_, (c, k))| **k && !c.closed) {
        if let Some(range) = trimmed.get(&index) {
            // A trimmed curve's ends are where its drawing ends.
            let segments: Vec<[u32; 2]> = c.segments().collect();
            kept_ends.extend([segments[range.start][0], segments[range.end - 1][1]]);
        } else if let (Some(&first), Some(&last)) = (c.vertices.first(), c.vertices.last()) {
            kept_ends.extend([first, last]);
        }
    }
    // The free ends of the map (where one curve ends and nothing else does): a kept part there
    // is the end of a line, as the keyframes drew it.
    let free_ends: std::collections::HashSet<u32> =
        ends_at(map, |_| true).into_iter().filter(|&(_, n)| n == 1).map(|(v, _)| v).collect();
    // The kept curves' segments on a grid: a part beside one of them is its near-duplicate (two
    // lines on the same mesh edge, one the keyframes kept), which would draw the line twice.
    let cell = 4.0 * DUPLICATE_PX;
    let key = |p: DVec2| ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64);
    let mut grid: std::collections::HashMap<(i64, i64), Vec<[u32; 2]>> = std::collections::HashMap::new();
    for (c, _) in map.curves.iter().zip(keep).filter(|(_, k)| **k) {
        for s in c.segments() {
            let [a, b] = s.map(|v| map.vertices[v as usize]);
            let (lo, hi) = (key(a.min(b) - DVec2::splat(DUPLICATE_PX)), key(a.max(b) + DVec2::splat(DUPLICATE_PX)));
            for y in lo.1..=hi.1 {
                for x in lo.0..=hi.0 {
                    grid.entry((x, y)).or_default().push(s);
                }
            }
        }
    }
    // The kept lines that meet a curve at its ends are beside it there, not duplicates of it.
    let beside_a_kept_line = |p: DVec2, ends: [u32; 2]| {
        grid.get(&key(p)).is_some_and(|list| {
            list.iter().filter(|s| !s.iter().any(|v| ends.contains(v))).any(|s| {
                let [a, b] = s.map(|v| map.vertices[v as usize]);
                closest(a, b, p).1.distance(p) < DUPLICATE_PX
            })
        })
    };
    let mut parts = Vec::new();
    for (index, ((c, &kept), prior)) in map.curves.iter().zip(keep).zip(&p.part_prior).enumerate() {
        if kept || prior.is_empty() {
            continue;
        }
        let segments: Vec<[u32; 2]> = c.segments().collect();
        let ends = [c.vertices[0], c.vertices[c.vertices.len() - 1]];
        let drawn: Vec<bool> = segments
            .iter()
            .zip(prior)
            .map(|(s, &z)| {
                let [a, b] = s.map(|v| map.vertices[v as usize]);
                z >= 0.5 && !beside_a_kept_line((a + b) / 2.0, ends)
            })
            .collect();
        let mut k = 0;
        while k < drawn.len() {
            if !drawn[k] {
                k += 1;
                continue;
            }
            let start = k;
            while k < drawn.len() && drawn[k] {
                k += 1;
            }
            let held = |v: u32| kept_ends.contains(&v) || free_ends.contains(&v);
            let attached = !c.closed
                && ((start == 0 && held(segments[0][0])) || (k == segments.len() && held(segments[k - 1][1])));
            let long = segments[start..k]
                .iter()
                .map(|s| map.vertices[s[0] as usize].distance(map.vertices[s[1] as usize]))
                .sum::<f64>()
                >= MIN_PART_PX;
            if attached && long {
                parts.push((index, start..k));
            }
        }
    }
    parts
}

/// In a shot, the kept interior curves (the same region on both sides) whose keyframes deleted a
/// run of segments at a free end (no other kept curve ends there): a junction of theirs missing at
/// this frame joined a line they deleted onto the end of one they kept. The curve is drawn without
/// that run, as the keyframes drew it; being interior, it changes no region. Both the run and
/// what is left are at least [`MIN_PART_PX`] long. Per curve trimmed: the range of its segments
/// drawn.
fn trimmed_ends(map: &PlanarMap, p: &Priorities, keep: &[bool]) -> HashMap<usize, Range<usize>> {
    let mut trimmed = HashMap::new();
    let mixed_interior_kept =
        |c: usize| keep[c] && !p.part_prior[c].is_empty() && map.curves[c].left == map.curves[c].right;
    if p.part_prior.len() != map.curves.len() || !(0..map.curves.len()).any(mixed_interior_kept) {
        return trimmed;
    }
    let kept_ends_at = ends_at(map, |c| keep[c]);
    for (index, c) in map.curves.iter().enumerate() {
        if c.closed || !mixed_interior_kept(index) {
            continue;
        }
        let prior = &p.part_prior[index];
        let lengths: Vec<f64> =
            c.segments().map(|[a, b]| map.vertices[a as usize].distance(map.vertices[b as usize])).collect();
        if prior.len() != lengths.len() {
            continue;
        }
        let deleted = |k: usize| prior[k] < 0.5;
        let (first, last) = (c.vertices[0], c.vertices[c.vertices.len() - 1]);
        // Ends shared only with deleted curves (this curve counts once; a curve from an end to
        // itself twice).
        let free = |v: u32| kept_ends_at.get(&v).copied().unwrap_or(0) <= 1 + u32::from(first == last);
        let mut start = 0;
        if free(first) {
            start = (0..lengths.len()).take_while(|&k| deleted(k)).count();
        }
        let mut end = lengths.len();
        if free(last) {
            end -= (0..lengths.len()).rev().take_while(|&k| deleted(k)).count();
        }
        let long = |r: Range<usize>| lengths[r].iter().sum::<f64>() >= MIN_PART_PX;
        if start > 0 && !long(0..start) {
            start = 0;
        }
        if end < lengths.len() && !long(end..lengths.len()) {
            end = lengths.len();
        }
        if (start > 0 || end < lengths.len()) && start < end && long(start..end) {
            trimmed.insert(index, start..end);
        }
    }
    trimmed
}

/// What a rebuild draws besides the kept curves whole.
#[derive(Default)]
struct Drawn {
    /// Segments of deleted curves (`kept_parts`).
    parts: Vec<[DVec2; 2]>,
    /// Kept curves drawn in part: the range of their segments drawn (`trimmed_ends`).
    trimmed: HashMap<usize, Range<usize>>,
}

/// Rebuilds `map` from the curves whose `keep` flag is set (one per curve), merging the regions
/// the others separated; `tau` is recorded in the result as the threshold that decided `keep`.
/// `buffers` and `colour_seed` as in [`threshold`].
pub fn rebuild(
    map: &PlanarMap,
    keep: &[bool],
    tau: f32,
    buffers: &Buffers,
    colour_seed: u64,
) -> Result<Simplified, StageError> {
    rebuild_with_parts(map, keep, &Drawn::default(), tau, buffers, colour_seed)
}

/// [`rebuild`], also drawing `drawn.parts`: segments of deleted curves, each a piece of a curve
/// short of its whole, so they end inside the merged region and never separate regions; and
/// drawing the kept interior curves of `drawn.trimmed` in part (they separate no regions either).
fn rebuild_with_parts(
    map: &PlanarMap,
    keep: &[bool],
    drawn: &Drawn,
    tau: f32,
    buffers: &Buffers,
    colour_seed: u64,
) -> Result<Simplified, StageError> {
    if keep.len() != map.curves.len() {
        return Err(StageError::new(format!(
            "threshold: {} keep flags for a map of {} curves",
            keep.len(),
            map.curves.len()
        )));
    }
    let n = map.regions.len();
    let mut groups = UnionFind::new(n);
    for (c, &kept) in map.curves.iter().zip(keep) {
        if !kept {
            groups.union(c.left, c.right);
        }
    }
    let segments: Vec<[DVec2; 2]> = map
        .curves
        .iter()
        .zip(keep)
        .enumerate()
        .filter(|(_, (_, k))| **k)
        .flat_map(|(index, (c, _))| {
            let range = drawn.trimmed.get(&index).cloned().unwrap_or(0..usize::MAX);
            c.segments()
                .enumerate()
                .filter(move |(k, _)| range.contains(k))
                .map(|(_, [a, b])| [map.vertices[a as usize], map.vertices[b as usize]])
        })
        .chain(drawn.parts.iter().copied())
        .collect();
    // The kept curves are constraint chains of the original triangulation: rebuilt without
    // snapping or merging they give the same geometry, with no new crossing.
    let exact = Tolerances { snap_tolerance: 0.0, merge_distance: 0.0, extend_tolerance: 0.0 };
    let topo = build_topology(map.width, map.height, &segments, exact)?;

    // Locate every original region in the rebuilt map and check the invariant.
    let locator = Locator::new(topo.width, topo.height, &topo.vertices, &topo.triangles);
    let points = inner_points(map);
    let mut region_of = vec![u32::MAX; n];
    for (r, point) in points.iter().enumerate() {
        let Some(point) = point else { continue };
        region_of[r] = locator.region_at(*point).ok_or_else(|| {
            StageError::new(format!("threshold: original region {r} lies in no region of the rebuilt map"))
        })?;
    }
    let m = topo.areas.len();
    let mut group_of_new = vec![u32::MAX; m];
    let mut new_of_group = vec![u32::MAX; n];
    // Degenerate regions (a map that was not prefiltered has slivers of 1e-14 px^2) cannot be
    // located reliably: they follow their merged group, and the check covers the others.
    let degenerate = |r: usize| map.regions[r].area < DEGENERATE_AREA;
    for r in (0..n).filter(|&r| !degenerate(r)) {
        let (g, new) = (groups.find(r as u32), region_of[r]);
        if new == u32::MAX {
            return Err(StageError::new(format!("threshold: original region {r} has no triangle")));
        }
        let leak = group_of_new[new as usize] != u32::MAX && group_of_new[new as usize] != g;
        let gap = new_of_group[g as usize] != u32::MAX && new_of_group[g as usize] != new;
        if leak || gap {
            return Err(StageError::new(format!(
                "threshold: the rebuilt map does not match the merged regions ({} at original region {r}, area {} px^2, \
                 rebuilt region {new}); this is a bug, please report it with the graph",
                if leak { "two merged regions share a rebuilt region" } else { "a merged region is split" },
                map.regions[r].area
            )));
        }
        group_of_new[new as usize] = g;
        new_of_group[g as usize] = new;
    }
    for r in (0..n).filter(|&r| degenerate(r)) {
        let g = groups.find(r as u32);
        if new_of_group[g as usize] != u32::MAX {
            region_of[r] = new_of_group[g as usize];
        } else if region_of[r] == u32::MAX {
            return Err(StageError::new(format!("threshold: original region {r} has no triangle")));
        }
        if group_of_new[region_of[r] as usize] == u32::MAX {
            group_of_new[region_of[r] as usize] = g;
        }
    }
    if let Some(empty) = (0..m).find(|&i| group_of_new[i] == u32::MAX && topo.areas[i] >= DEGENERATE_AREA) {
        return Err(StageError::new(format!("threshold: rebuilt region {empty} holds no original region")));
    }
    drop(locator);
    // Each rebuilt region is the union of its original regions (the invariant just checked), so
    // its label pixels are theirs: the original label image mapped, not rasterized again.
    let labels = &map.labels;
    let mut rebuilt = if labels.width == buffers.width
        && labels.height == buffers.height
        && labels.scale == buffers.scale
        && labels.labels.len() == buffers.depth.len()
    {
        let mapped = labels.labels.par_iter().map(|&l| region_of.get(l as usize).copied().unwrap_or(0)).collect();
        crate::labels::finish_labelled(topo, buffers, mapped, map.stats.unclaimed_pixels)?
    } else {
        crate::labels::finish(topo, buffers)?
    };
    rebuilt.stats = map.stats.clone();
    rebuilt.prefilter = None;

    let regions = attributes(map, &rebuilt, &region_of, buffers, colour_seed);
    Ok(Simplified {
        map: rebuilt,
        region_of,
        regions,
        kept_curves: keep.iter().enumerate().filter(|(_, k)| **k).map(|(i, _)| i as u32).collect(),
        tau,
        original_curves: map.curves.len(),
        original_regions: n,
        colour_seed,
        restored_outlines: 0,
        restored_outline_curves: 0,
    })
}

/// How the original regions' colours are keyed (`threshold`'s `colours`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum RegionColours {
    /// By the region's index in its map (as `planar_image` draws it): a still's regions all
    /// differ, but indices change from frame to frame.
    #[default]
    ByRegion,
    /// By what the region shows: its main object and the direction its surface faces (the mean
    /// world-space normal, to the nearest of 26 directions 45 degrees apart). A region keeps its
    /// colour while the camera or the object moves (a sequence's fills do not flicker); regions
    /// of one object facing the same way share a colour.
    BySurface,
    /// By the surface patch the region shows most (a piece of one object's surface between its
    /// boundaries, creases and material boundaries, as `extract_lines` finds them: the same at
    /// every frame); a merged region takes the patch covering most of its parts' area. Needs the
    /// lines and the buffers' triangle ids. Steadier than `BySurface` in a sequence (no mean
    /// normal to round); the regions of one smooth patch share a colour.
    ByPatch,
}

/// The 26 directions a surface key rounds a normal to: the cube's face centres, edge midpoints
/// and corners, from the origin.
fn surface_direction(n: [f64; 3]) -> u32 {
    let mut best = (f64::NEG_INFINITY, 0u32);
    let mut k = 0u32;
    for x in -1i32..=1 {
        for y in -1i32..=1 {
            for z in -1i32..=1 {
                if (x, y, z) == (0, 0, 0) {
                    continue;
                }
                let d = [f64::from(x), f64::from(y), f64::from(z)];
                let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                let dot = (n[0] * d[0] + n[1] * d[1] + n[2] * d[2]) / len;
                if dot > best.0 {
                    best = (dot, k);
                }
                k += 1;
            }
        }
    }
    best.1
}

/// Per original region of `map`, the key [`RegionColours::BySurface`] colours it by: its most
/// shown object and its rounded mean normal, from the buffers under its label pixels; `None`
/// for a region that shows no object (background).
pub fn surface_keys(map: &PlanarMap, buffers: &Buffers) -> Vec<Option<u32>> {
    let n = map.regions.len();
    let labels = &map.labels;
    if labels.labels.len() != buffers.object.len() {
        return vec![None; n];
    }
    let mut objects: Vec<Tally> = vec![Tally::default(); n];
    let mut normals = vec![[0.0f64; 3]; n];
    for (i, &l) in labels.labels.iter().enumerate() {
        let object = buffers.object[i];
        let Some(counts) = objects.get_mut(l as usize) else { continue };
        if object == 0 {
            continue;
        }
        counts.add(object, 1.0);
        for (sum, v) in normals[l as usize].iter_mut().zip(buffers.normal[i]) {
            *sum += f64::from(v);
        }
    }
    objects
        .iter()
        .zip(&normals)
        .map(|(counts, &normal)| Some(counts.most()?.wrapping_mul(32).wrapping_add(surface_direction(normal))))
        .collect()
}

/// Recolours `s` (thresholded from `map`) by [`RegionColours::BySurface`]: each region takes the
/// colour of its largest part's surface key.
pub fn colour_by_surface(map: &PlanarMap, s: &mut Simplified, buffers: &Buffers) {
    let keys = surface_keys(map, buffers);
    for region in &mut s.regions {
        if let Some(Some(key)) = keys.get(region.largest_part as usize) {
            region.colour = colour(s.colour_seed, *key);
            region.key = Some(*key);
        }
    }
}

/// Per original region of `map`, the key [`RegionColours::ByPatch`] colours it by: the surface
/// patch (`lines.patches`, through the buffers' triangle ids) under most of its label pixels;
/// [`BACKGROUND_KEY`] for a region most of whose pixels show none (the background, which
/// persists from frame to frame like a patch). All `None` when the buffers carry no triangle ids
/// or do not match the map's labels.
pub fn patch_keys(map: &PlanarMap, buffers: &Buffers, patches: &[u32]) -> Vec<Option<u32>> {
    let n = map.regions.len();
    let labels = &map.labels.labels;
    if labels.len() != buffers.triangle.len() {
        return vec![None; n];
    }
    let mut counts: Vec<Tally> = vec![Tally::default(); n];
    for (&l, &t) in labels.iter().zip(&buffers.triangle) {
        // Pixels that show no patch count too (as NO_TRIANGLE): the background shows none.
        let patch = patches.get(t as usize).copied().unwrap_or(NO_TRIANGLE);
        if let Some(region) = counts.get_mut(l as usize) {
            region.add(patch, 1.0);
        }
    }
    counts.iter().map(Tally::most).collect()
}

/// Weights per key (pixels or area), for a region's most shown key. A region shows a few keys,
/// so a list; runs of one key (along a row) add to the last one touched without a search.
#[derive(Clone, Default)]
struct Tally {
    weights: Vec<(u32, f64)>,
    last: usize,
}

impl Tally {
    fn add(&mut self, key: u32, weight: f64) {
        if self.weights.get(self.last).is_none_or(|w| w.0 != key) {
            self.last = match self.weights.iter().position(|w| w.0 == key) {
                Some(k) => k,
                None => {
                    self.weights.push((key, 0.0));
                    self.weights.len() - 1
                }
            };
        }
        self.weights[self.last].1 += weight;
    }

    /// The key of the most weight, ties to the smaller key.
    fn most(&self) -> Option<u32> {
        self.weights.iter().max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0))).map(|w| w.0)
    }
}

/// The key [`patch_keys`] gives the background (a patch key is a triangle id, never this).
pub const BACKGROUND_KEY: u32 = NO_TRIANGLE;

/// Recolours `s` (thresholded from `map`) by [`RegionColours::ByPatch`]: each region takes the
/// colour of the patch key whose original regions cover most of its area.
pub fn colour_by_patch(map: &PlanarMap, s: &mut Simplified, buffers: &Buffers, patches: &[u32]) {
    let keys = patch_keys(map, buffers, patches);
    for region in &mut s.regions {
        let mut area = Tally::default();
        for &part in &region.parts {
            if let (Some(Some(key)), Some(r)) = (keys.get(part as usize), map.regions.get(part as usize)) {
                area.add(*key, r.area);
            }
        }
        if let Some(key) = area.most() {
            region.colour = colour(s.colour_seed, key);
            region.key = Some(key);
        }
    }
}

/// Per rebuilt region: parts, colour, and depth, normal and albedo statistics from the buffers.
fn attributes(
    map: &PlanarMap,
    rebuilt: &PlanarMap,
    region_of: &[u32],
    buffers: &Buffers,
    colour_seed: u64,
) -> Vec<SimplifiedRegion> {
    let mut out: Vec<SimplifiedRegion> = rebuilt
        .regions
        .iter()
        .map(|r| SimplifiedRegion {
            area: r.area,
            background: r.background,
            depth_p25: r.depth_p25,
            depth_p75: r.depth_p75,
            depth_min: f32::INFINITY,
            depth_max: f32::INFINITY,
            ..Default::default()
        })
        .collect();
    for (old, &new) in region_of.iter().enumerate() {
        out[new as usize].parts.push(old as u32);
    }
    for region in &mut out {
        let largest = region
            .parts
            .iter()
            .copied()
            .max_by(|&a, &b| map.regions[a as usize].area.total_cmp(&map.regions[b as usize].area).then(b.cmp(&a)))
            .unwrap_or(0);
        region.largest_part = largest;
        region.colour = colour(colour_seed, largest);
    }
    let labels = &rebuilt.labels;
    if labels.labels.len() == buffers.depth.len() {
        let mut sums = vec![([0.0f64; 3], 0u64, f32::INFINITY, f32::NEG_INFINITY); out.len()];
        let mut albedo = vec![[0.0f64; 3]; out.len()];
        for (i, &l) in labels.labels.iter().enumerate() {
            let d = buffers.depth[i];
            if !d.is_finite() {
                continue;
            }
            let s = &mut sums[l as usize];
            for (sum, n) in s.0.iter_mut().zip(buffers.normal[i]) {
                *sum += f64::from(n);
            }
            for (sum, a) in albedo[l as usize].iter_mut().zip(buffers.albedo_at(i)) {
                *sum += f64::from(a);
            }
            s.1 += 1;
            s.2 = s.2.min(d);
            s.3 = s.3.max(d);
        }
        for ((region, (n, count, lo, hi)), albedo) in out.iter_mut().zip(sums).zip(albedo) {
            if count == 0 {
                continue;
            }
            region.depth_min = lo;
            region.depth_max = hi;
            region.albedo = Some(albedo.map(|a| (a / count as f64) as f32));
            let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            if len > 0.0 {
                region.mean_normal = n.map(|c| (c / len) as f32);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{fake_buffers, random_map};

    /// The SPEC 6 invariant, checked independently of `threshold`'s own check: the map rebuilt
    /// from the kept curves has one region per merged group, and every original region's pixels
    /// carry the rebuilt label of its group.
    pub(crate) fn assert_invariant(map: &PlanarMap, s: &Simplified) {
        let mut groups: Vec<Vec<u32>> = vec![Vec::new(); s.map.regions.len()];
        for (old, &new) in s.region_of.iter().enumerate() {
            groups[new as usize].push(old as u32);
        }
        assert!(groups.iter().all(|g| !g.is_empty()), "a rebuilt region holds no original region");
        // Label images agree pixel by pixel (both at buffer resolution).
        let (a, b) = (&map.labels.labels, &s.map.labels.labels);
        assert_eq!(a.len(), b.len());
        let disagree = a.iter().zip(b).filter(|(o, n)| s.region_of[**o as usize] != **n).count();
        assert!(disagree * 1000 <= a.len(), "{disagree} of {} label pixels disagree", a.len());
        // Regions merge exactly across deleted curves.
        let kept: std::collections::HashSet<u32> = s.kept_curves.iter().copied().collect();
        for (i, c) in map.curves.iter().enumerate() {
            if !kept.contains(&(i as u32)) {
                assert_eq!(
                    s.region_of[c.left as usize], s.region_of[c.right as usize],
                    "deleted curve {i} still separates"
                );
            }
        }
    }

    fn priorities(map: &PlanarMap, seed: u64) -> Priorities {
        let mut rng = regionink_core::rng::SplitMix64(seed);
        Priorities { z: map.variables.iter().map(|_| rng.next_f64() as f32).collect(), ..Default::default() }
    }

    #[test]
    fn merged_regions_match_the_rebuilt_map() {
        for seed in 0..6 {
            let map = random_map(seed, 160, 96, 14);
            let buffers = fake_buffers(160, 96);
            for tau in [0.0, 0.3, 0.6, 1.1] {
                let p = priorities(&map, seed + 1);
                let s = threshold(&map, &p, &buffers, tau, 0).unwrap();
                assert_invariant(&map, &s);
                if tau == 0.0 {
                    assert_eq!(s.map.regions.len(), map.regions.len());
                }
                if tau > 1.0 {
                    assert_eq!(s.map.regions.len(), 1);
                    assert!(s.map.curves.is_empty());
                }
                let total: f64 = s.regions.iter().map(|r| r.area).sum();
                assert!((total - 160.0 * 96.0).abs() < 1e-6 * total);
            }
        }
    }

    #[test]
    fn colours_come_from_the_largest_part_and_normals_from_the_buffers() {
        let map = random_map(3, 160, 96, 14);
        let buffers = fake_buffers(160, 96);
        let s = threshold(&map, &priorities(&map, 9), &buffers, 0.5, 42).unwrap();
        for r in &s.regions {
            let largest = r
                .parts
                .iter()
                .max_by(|&&a, &&b| map.regions[a as usize].area.total_cmp(&map.regions[b as usize].area))
                .unwrap();
            assert_eq!(r.largest_part, *largest);
            assert_eq!(r.colour, colour(42, *largest));
            if r.depth_min.is_finite() {
                assert!((r.mean_normal[2] - 1.0).abs() < 1e-6);
                assert!(r.depth_min <= r.depth_max);
            }
        }
    }

    /// The rebuilt map's labels are the original ones mapped through `region_of` (not
    /// rasterized again): they agree with rasterizing the rebuilt triangles, pixel for pixel
    /// up to centres lying on a kept curve, and give the same depth percentiles.
    #[test]
    fn mapped_labels_match_the_rebuilt_triangles() {
        for seed in 0..6 {
            let map = random_map(seed, 200, 120, 18);
            let buffers = fake_buffers(200, 120);
            let s = threshold(&map, &priorities(&map, seed + 3), &buffers, 0.5, 1).unwrap();
            let segments: Vec<[DVec2; 2]> = s
                .map
                .curves
                .iter()
                .flat_map(|c| c.segments().map(|[a, b]| [s.map.vertices[a as usize], s.map.vertices[b as usize]]))
                .collect();
            let exact = Tolerances { snap_tolerance: 0.0, merge_distance: 0.0, extend_tolerance: 0.0 };
            let raster = crate::labels::finish(build_topology(200, 120, &segments, exact).unwrap(), &buffers).unwrap();
            // The two builds may number their regions differently: pair them by the pixel
            // at each region's inner point, then compare every pixel.
            let raster_of: Vec<u32> = inner_points(&s.map)
                .iter()
                .map(|p| {
                    let p = p.expect("a region with a triangle");
                    raster.labels.labels[(p.y.floor() as usize) * 200 + p.x.floor() as usize]
                })
                .collect();
            let pairs = s.map.labels.labels.iter().zip(&raster.labels.labels);
            let differ = pairs.filter(|&(&a, &b)| raster_of[a as usize] != b).count();
            assert!(differ * 2000 <= s.map.labels.labels.len(), "seed {seed}: {differ} pixels differ");
            assert!(s.map.regions.len() < map.regions.len(), "seed {seed}: the test wants merges");
            for (r, a) in s.map.regions.iter().enumerate() {
                let b = &raster.regions[raster_of[r] as usize];
                assert_eq!((a.pixels, a.depth_p25, a.depth_p75), (b.pixels, b.depth_p25, b.depth_p75), "seed {seed}");
            }
        }
    }

    /// Colours by surface follow what a region shows, not its index: the same drawing built with
    /// its regions numbered otherwise gives each surface the same colour; two faces of one
    /// object facing different ways get different keys.
    #[test]
    fn colours_by_surface_do_not_depend_on_region_numbering() {
        let (w, h) = (160u32, 96u32);
        let mut buffers = fake_buffers(w, h);
        for (i, n) in buffers.normal.iter_mut().enumerate() {
            if buffers.object[i] != 0 && (i as u32 % w) >= w / 2 {
                *n = [1.0, 0.0, 0.0];
            }
        }
        let mut segs = crate::synthetic::random_segments(0, w, h, 0);
        segs.push([DVec2::new(80.0, 0.0), DVec2::new(80.0, 96.0)]);
        let build = |segs: &[[DVec2; 2]]| {
            let tol = Tolerances { snap_tolerance: 0.5, merge_distance: 0.05, extend_tolerance: 0.0 };
            crate::labels::finish(build_topology(w, h, segs, tol).unwrap(), &buffers).unwrap()
        };
        let a = build(&segs);
        let mut reordered: Vec<[DVec2; 2]> = segs.iter().rev().copied().collect();
        // A small triangle in a corner: one more region, numbered before some of the others.
        reordered.insert(0, [DVec2::new(2.0, 2.0), DVec2::new(8.0, 2.0)]);
        reordered.insert(1, [DVec2::new(8.0, 2.0), DVec2::new(2.0, 8.0)]);
        reordered.insert(2, [DVec2::new(2.0, 8.0), DVec2::new(2.0, 2.0)]);
        let b = build(&reordered);
        let colours_at = |map: &PlanarMap, pixels: &[(u32, u32)]| {
            let mut s = unsimplified(map, &buffers, 7).unwrap();
            colour_by_surface(map, &mut s, &buffers);
            let keys = surface_keys(map, &buffers);
            pixels
                .iter()
                .map(|&(x, y)| {
                    let r = map.labels.labels[(y * w + x) as usize] as usize;
                    (s.regions[s.region_of[r] as usize].colour, keys[r], r)
                })
                .collect::<Vec<_>>()
        };
        let pixels = [(50, 48), (110, 48)];
        let (ca, cb) = (colours_at(&a, &pixels), colours_at(&b, &pixels));
        assert_ne!(ca[0].2, cb[0].2, "the test wants the left region numbered otherwise in b");
        assert_eq!((ca[0].0, ca[1].0), (cb[0].0, cb[1].0), "same surfaces, same colours");
        assert_ne!(ca[0].1, ca[1].1, "faces facing +z and +x have different keys");
        assert!(ca[0].1.is_some() && ca[1].1.is_some());
    }

    /// Patch keys follow the triangles under a region, not its number; a merged region takes
    /// the patch covering most of its parts' area, not its largest part's.
    #[test]
    fn colours_by_patch_follow_the_surface_under_most_of_a_region() {
        let (w, h) = (160u32, 96u32);
        let mut buffers = fake_buffers(w, h);
        // Triangles 3 and 4 form patch 3, below y = 44 left of x = 100; triangle 9 is patch 9,
        // on the right and above y = 44.
        buffers.triangle = (0..w * h)
            .map(|i| match (buffers.object[i as usize], i % w, i / w) {
                (0, _, _) => regionink_core::NO_TRIANGLE,
                (_, x, y) if x < 100 && y >= 44 => 3 + u32::from(x >= 50),
                _ => 9,
            })
            .collect();
        let patches: Vec<u32> = (0..10).map(|t| if t == 4 { 3 } else { t }).collect();
        let mut segs = crate::synthetic::random_segments(0, w, h, 0);
        segs.push([DVec2::new(100.0, 0.0), DVec2::new(100.0, 96.0)]);
        segs.push([DVec2::new(0.0, 44.0), DVec2::new(100.0, 44.0)]);
        let build = |segs: &[[DVec2; 2]]| {
            let tol = Tolerances { snap_tolerance: 0.5, merge_distance: 0.05, extend_tolerance: 0.0 };
            crate::labels::finish(build_topology(w, h, segs, tol).unwrap(), &buffers).unwrap()
        };
        let a = build(&segs);
        let b = build(&segs.iter().rev().copied().collect::<Vec<_>>());
        let region_at = |map: &PlanarMap, x: u32, y: u32| map.labels.labels[(y * w + x) as usize] as usize;
        let colour_at = |map: &PlanarMap, x: u32, y: u32| {
            let mut s = unsimplified(map, &buffers, 7).unwrap();
            colour_by_patch(map, &mut s, &buffers, &patches);
            let region = &s.regions[s.region_of[region_at(map, x, y)] as usize];
            (region.colour, region.key)
        };
        for (x, y, patch) in [(40, 20, 9), (40, 60, 3), (70, 60, 3), (120, 48, 9)] {
            assert_eq!(colour_at(&a, x, y), (colour(7, patch), Some(patch)), "({x}, {y}) in a");
            assert_eq!(colour_at(&b, x, y), colour_at(&a, x, y), "({x}, {y}): same surface, same colour in b");
        }
        assert_eq!(
            patch_keys(&a, &buffers, &patches)[region_at(&a, 2, 2)],
            Some(BACKGROUND_KEY),
            "the background shows no patch: its own key, whatever its region's number"
        );
        // All three merged: the region below y = 44 is the largest part, but patch 9 covers more.
        let (top, bottom, right) = (region_at(&a, 40, 20), region_at(&a, 40, 60), region_at(&a, 120, 48));
        let area = |r: usize| a.regions[r].area;
        assert!(area(bottom) > area(top).max(area(right)) && area(top) + area(right) > area(bottom));
        let mut s = unsimplified(&a, &buffers, 7).unwrap();
        s.regions.truncate(1);
        s.regions[0].parts = vec![top as u32, bottom as u32, right as u32];
        colour_by_patch(&a, &mut s, &buffers, &patches);
        assert_eq!((s.regions[0].colour, s.regions[0].key), (colour(7, 9), Some(9)));
        s.regions[0].parts = vec![bottom as u32, right as u32];
        colour_by_patch(&a, &mut s, &buffers, &patches);
        assert_eq!(s.regions[0].key, Some(3));
    }

    #[test]
    fn priorities_of_another_map_are_an_error() {
        let map = random_map(1, 160, 96, 14);
        let p = Priorities { z: vec![0.5; map.variables.len() + 1], ..Default::default() };
        let err = threshold(&map, &p, &fake_buffers(160, 96), 0.1, 0).unwrap_err();
        assert!(err.to_string().contains("another map"), "{err}");
    }
}
