//! From segments to topology: input clean-up (the paper's extensions), the constrained Delaunay
//! triangulation (spade), regions, curves and variables.
//!
//! Clean-up, in order (extensions of the paper, SPEC 5 "real drawings are full of slivers"):
//! 1. segments with a non-finite coordinate are dropped; segments are clipped to the frame
//!    and anything within `1e-9` px of a frame side is put on it (spade rejects tiny nonzero
//!    coordinates, and a vertex a hair off the frame makes a sliver);
//! 2. **near-duplicate points merge**: a point within `merge_distance` of an earlier point
//!    becomes that point, and a point within `merge_distance` of a frame side moves onto it;
//! 3. zero-length and duplicate segments are dropped;
//! 4. **dangling ends snap**: an end used by one segment only, within `snap_tolerance` of
//!    another segment or the frame, moves to the nearest point there (to that segment's end
//!    when the nearest point is an end), and the segment it lands on is split at it, so
//!    T-junctions that miss by under a pixel close exactly (no crossing computation involved);
//!    an end that stops short of a line straight ahead within `extend_tolerance` reaches it;
//!    only then do ends still free join a free end beside them (within `extend_tolerance`), so
//!    an end near both a line and another end meets the line, and an end whose last px cross
//!    a line (an overshoot) is a junction already and joins no other end;
//! 5. **points on lines split them**: points within 1e-6 px (relative beyond a 1024 px frame)
//!    always merge, and a point within that distance of a segment splits it there, so that
//!    overlapping collinear lines share their pieces exactly.
//!
//! Then every segment and the four frame sides are inserted with spade's
//! `add_constraint_and_split` (crossings become vertices). Step 5 is there for spade: on a
//! vertex that is on a constraint only up to rounding, or collinear overlaps off by ~1e-17 px,
//! spade 2.15 panics, leaves overlapping triangles, or loops forever (all found by
//! `tests/fuzz_segments.rs`). A panic or a triangulation that does not cover the frame is still
//! caught and becomes a stage error.
//!
//! Parallel (rayon, fixed chunks, results in input order, so the same for any thread count):
//! the pieces of step 5, and the triangle list and vertex degrees read from the triangulation.
//! Merging, snapping, the triangulation, the flood fill and the curve walk are sequential.

// Fx hashing, for speed: the keys are small integer tuples (grid cells, point bits, vertex
// indices), and no map is ever iterated, so the order of a hash never reaches the output (keys
// crafted to collide could make a build slow, never wrong).
use rustc_hash::{FxHashMap as HashMap, FxHashSet as HashSet};

use glam::DVec2;
use rayon::prelude::*;
use regionink_core::planar::{BuildStats, Curve, Triangle, Variable};
use regionink_core::{Lines, StageError};
use spade::handles::{FixedFaceHandle, FixedVertexHandle, InnerTag};
use spade::{ConstrainedDelaunayTriangulation, Point2, Triangulation};

/// Clean-up tolerances, in image pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerances {
    /// Dangling ends within this distance of a line or the frame snap onto it (0: off).
    pub snap_tolerance: f64,
    /// Points within this distance merge (0: only identical points).
    pub merge_distance: f64,
    /// A dangling end that stops short of a line straight ahead of it, within this distance
    /// along its own direction, extends onto it; one that ends beside another dangling end
    /// within this distance joins it (0: off).
    pub extend_tolerance: f64,
}

/// The topology of a triangulated drawing, before rasterization.
#[derive(Clone, Debug, Default)]
pub struct Topology {
    /// Image size.
    pub width: u32,
    /// Image size.
    pub height: u32,
    /// Triangulation vertices.
    pub vertices: Vec<DVec2>,
    /// Triangles with their region.
    pub triangles: Vec<Triangle>,
    /// Area per region.
    pub areas: Vec<f64>,
    /// Neighbours per region (ascending).
    pub neighbours: Vec<Vec<u32>>,
    /// Whether a region touches the frame.
    pub touches_frame: Vec<bool>,
    /// Curves.
    pub curves: Vec<Curve>,
    /// Variables.
    pub variables: Vec<Variable>,
    /// What the clean-up did.
    pub stats: BuildStats,
}

/// Every segment of the lines (closing segments of closed polylines included).
pub fn segments_of(lines: &Lines) -> Vec<[DVec2; 2]> {
    let mut out = Vec::with_capacity(lines.vertex_count());
    for p in &lines.polylines {
        let n = p.vertices.len();
        for k in 1..n {
            out.push([p.vertices[k - 1].pos, p.vertices[k].pos]);
        }
        if p.closed && n > 2 {
            out.push([p.vertices[n - 1].pos, p.vertices[0].pos]);
        }
    }
    out
}

/// Points and segments after clean-up; the four frame sides are not among the segments.
struct Cleaned {
    points: Vec<DVec2>,
    segments: Vec<[u32; 2]>,
    stats: BuildStats,
}

/// Hash-grid point merger: deterministic (first point of a cluster wins).
struct Merger {
    cell: f64,
    eps: f64,
    grid: HashMap<(i64, i64), Vec<u32>>,
    exact: HashMap<(u64, u64), u32>,
    points: Vec<DVec2>,
}

impl Merger {
    fn new(eps: f64) -> Self {
        Self { cell: eps.max(1e-12), eps, grid: HashMap::default(), exact: HashMap::default(), points: Vec::new() }
    }

    fn key(&self, p: DVec2) -> (i64, i64) {
        ((p.x / self.cell).floor() as i64, (p.y / self.cell).floor() as i64)
    }

    /// The index of `p` (an existing point within `eps`, or a new one) and whether it merged.
    fn insert(&mut self, p: DVec2) -> (u32, bool) {
        let bits = (p.x.to_bits(), p.y.to_bits());
        if let Some(&i) = self.exact.get(&bits) {
            return (i, true);
        }
        if self.eps > 0.0 {
            let (kx, ky) = self.key(p);
            let mut best: Option<(f64, u32)> = None;
            for dy in -1..=1 {
                for dx in -1..=1 {
                    if let Some(list) = self.grid.get(&(kx.saturating_add(dx), ky.saturating_add(dy))) {
                        for &i in list {
                            let d = self.points[i as usize].distance(p);
                            if d <= self.eps && best.is_none_or(|(bd, bi)| d < bd || (d == bd && i < bi)) {
                                best = Some((d, i));
                            }
                        }
                    }
                }
            }
            if let Some((_, i)) = best {
                return (i, true);
            }
        }
        let i = self.points.len() as u32;
        self.points.push(p);
        self.exact.insert(bits, i);
        if self.eps > 0.0 {
            let k = self.key(p);
            self.grid.entry(k).or_default().push(i);
        }
        (i, false)
    }
}

fn frame_corners(w: f64, h: f64) -> [DVec2; 4] {
    [DVec2::new(0.0, 0.0), DVec2::new(w, 0.0), DVec2::new(w, h), DVec2::new(0.0, h)]
}

fn on_frame(p: DVec2, w: f64, h: f64) -> bool {
    p.x == 0.0 || p.y == 0.0 || p.x == w || p.y == h
}

/// Clamps to the frame and puts coordinates within `eps` of a side onto it.
fn to_frame(p: DVec2, w: f64, h: f64, eps: f64) -> DVec2 {
    let f = |c: f64, hi: f64| {
        let c = c.clamp(0.0, hi);
        let c = if c <= eps {
            0.0
        } else if hi - c <= eps {
            hi
        } else {
            c
        };
        c + 0.0 // -0.0 becomes 0.0
    };
    DVec2::new(f(p.x, w), f(p.y, h))
}

/// Liang-Barsky clipping of a segment to the frame; `None` when it lies outside.
fn clip(s: [DVec2; 2], w: f64, h: f64) -> Option<[DVec2; 2]> {
    let inside = |p: DVec2| p.x >= 0.0 && p.y >= 0.0 && p.x <= w && p.y <= h;
    if inside(s[0]) && inside(s[1]) {
        return Some(s);
    }
    let d = s[1] - s[0];
    if !d.is_finite() {
        return None;
    }
    let (t0, t1) = regionink_core::frame::clip_to_frame(s[0], s[1], w, h)?;
    // Interpolated from both ends (no `s0 + d t` overflow); coordinates so large that the
    // result is not a finite point in the frame are not a drawing, and are dropped.
    let at = |t: f64| s[0] * (1.0 - t) + s[1] * t;
    let (a, b) = (at(t0), at(t1));
    let in_frame = |p: DVec2| p.is_finite() && p.x >= -1.0 && p.y >= -1.0 && p.x <= w + 1.0 && p.y <= h + 1.0;
    (in_frame(a) && in_frame(b)).then_some([a, b])
}

/// The clean-up of the module documentation, steps 1 to 5.
fn clean(width: u32, height: u32, raw: &[[DVec2; 2]], tol: Tolerances, longer: &LongerReach) -> Cleaned {
    let (w, h) = (f64::from(width), f64::from(height));
    let mut stats = BuildStats { input_segments: raw.len(), ..Default::default() };
    let on_eps = 1e-6 * (w.max(h) / 1024.0).max(1.0);
    // Below a quarter of the smaller side, so the four frame corners never merge with each
    // other (they must stay points 0..4).
    let merge = if tol.merge_distance.is_finite() { tol.merge_distance.max(on_eps) } else { on_eps };
    let merge = merge.min(w.min(h) / 4.0 * 0.99);
    let frame_eps = merge.max(1e-9);
    let mut merger = Merger::new(merge);
    for c in frame_corners(w, h) {
        merger.insert(c);
    }
    let mut seen = HashSet::default();
    let mut segments = Vec::with_capacity(raw.len());
    for s in raw {
        if !(s[0].is_finite() && s[1].is_finite()) {
            stats.non_finite_segments += 1;
            continue;
        }
        let Some(s) = clip(*s, w, h) else {
            stats.dropped_segments += 1;
            continue;
        };
        let mut idx = [0u32; 2];
        for k in 0..2 {
            let p = to_frame(s[k], w, h, frame_eps);
            let (i, merged) = merger.insert(p);
            stats.merged_points += usize::from(merged && merger.points[i as usize] != s[k]);
            idx[k] = i;
        }
        push_segment(&mut segments, &mut seen, idx, &mut stats);
    }
    let mut points = merger.points;
    let snap = if tol.snap_tolerance.is_finite() { tol.snap_tolerance.max(0.0) } else { 0.0 };
    let extend = if tol.extend_tolerance.is_finite() { tol.extend_tolerance.max(0.0) } else { 0.0 };
    if snap > 0.0 || extend > 0.0 {
        segments = snap_dangling(&mut points, segments, w, h, Reach { snap, extend }, longer, &mut stats);
    }
    segments = split_at_points_on(&points, segments, w, h, on_eps, &mut stats);
    Cleaned { points, segments, stats }
}

/// Segments per unit of parallel work in [`split_at_points_on`]: fixed, so the pieces (and
/// their order) do not depend on the thread count.
const SPLIT_CHUNK: usize = 2048;

/// Splits every segment at the points within `eps` of it (its ends excluded), so that
/// overlapping collinear lines share their pieces exactly: spade's `add_constraint_and_split`
/// can panic on a vertex that is on a constraint edge only up to rounding, or on ends a hair
/// apart (found by `tests/fuzz_segments.rs`). The pieces of each segment are found in parallel
/// chunks (the point grid is only read), then deduplicated in segment order.
fn split_at_points_on(
    points: &[DVec2],
    segments: Vec<[u32; 2]>,
    w: f64,
    h: f64,
    eps: f64,
    stats: &mut BuildStats,
) -> Vec<[u32; 2]> {
    let grid = PointGrid::new(points, 8f64.max(w.max(h) / 4096.0));
    let pieces: Vec<Vec<[u32; 2]>> = segments
        .par_chunks(SPLIT_CHUNK)
        .map(|chunk| {
            let (mut out, mut cells, mut mids) = (Vec::new(), Vec::new(), Vec::new());
            for &s in chunk {
                grid.pieces(s, eps, &mut cells, &mut mids, &mut out);
            }
            out
        })
        .collect();
    let mut out = Vec::with_capacity(segments.len());
    let mut seen = HashSet::default();
    let mut local = BuildStats::default();
    for s in pieces.into_iter().flatten() {
        push_segment(&mut out, &mut seen, s, &mut local);
    }
    stats.dropped_segments += local.dropped_segments;
    out
}

/// The points bucketed in square cells, for [`split_at_points_on`].
struct PointGrid<'a> {
    points: &'a [DVec2],
    cell: f64,
    buckets: HashMap<(i64, i64), Vec<u32>>,
}

impl<'a> PointGrid<'a> {
    fn new(points: &'a [DVec2], cell: f64) -> Self {
        let mut grid = Self { points, cell, buckets: HashMap::default() };
        for (i, p) in points.iter().enumerate() {
            let k = grid.key(*p);
            grid.buckets.entry(k).or_default().push(i as u32);
        }
        grid
    }

    fn key(&self, p: DVec2) -> (i64, i64) {
        ((p.x / self.cell).floor() as i64, (p.y / self.cell).floor() as i64)
    }

    /// Appends to `out` the pieces of `s` split at every point within `eps` of it, in order
    /// from `s[0]` (`cells` and `mids` are scratch).
    fn pieces(
        &self,
        s: [u32; 2],
        eps: f64,
        cells: &mut Vec<(i64, i64)>,
        mids: &mut Vec<(f64, u32)>,
        out: &mut Vec<[u32; 2]>,
    ) {
        let (a, b) = (self.points[s[0] as usize], self.points[s[1] as usize]);
        let pieces = ((a.distance(b) / self.cell).ceil() as usize).max(1);
        cells.clear();
        for k in 0..pieces {
            let p = a.lerp(b, k as f64 / pieces as f64);
            let q = a.lerp(b, (k + 1) as f64 / pieces as f64);
            let (lo, hi) = (self.key(p.min(q) - DVec2::splat(eps)), self.key(p.max(q) + DVec2::splat(eps)));
            for y in lo.1..=hi.1 {
                for x in lo.0..=hi.0 {
                    cells.push((x, y));
                }
            }
        }
        cells.sort_unstable();
        cells.dedup();
        mids.clear();
        for c in cells.iter() {
            for &v in self.buckets.get(c).into_iter().flatten() {
                if v == s[0] || v == s[1] {
                    continue;
                }
                let (t, q) = closest(a, b, self.points[v as usize]);
                if t > 0.0 && t < 1.0 && q.distance(self.points[v as usize]) <= eps {
                    mids.push((t, v));
                }
            }
        }
        if mids.is_empty() {
            out.push(s);
            return;
        }
        mids.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        mids.dedup_by_key(|m| m.1);
        let mut from = s[0];
        for &(_, v) in mids.iter() {
            out.push([from, v]);
            from = v;
        }
        out.push([from, s[1]]);
    }
}

fn push_segment(segments: &mut Vec<[u32; 2]>, seen: &mut HashSet<(u32, u32)>, s: [u32; 2], stats: &mut BuildStats) {
    let key = (s[0].min(s[1]), s[0].max(s[1]));
    if s[0] == s[1] || !seen.insert(key) {
        stats.dropped_segments += 1;
    } else {
        segments.push(s);
    }
}

/// Closest point of segment `a b` to `p`: (parameter, point).
pub fn closest(a: DVec2, b: DVec2, p: DVec2) -> (f64, DVec2) {
    let d = b - a;
    let len2 = d.length_squared();
    if len2 <= 0.0 {
        return (0.0, a);
    }
    let t = ((p - a).dot(d) / len2).clamp(0.0, 1.0);
    (t, a + d * t)
}

/// The segments of `v`'s own polyline within `reach` of arc length from `v` (walking through
/// vertices of degree 2): an end must snap onto another line, not back onto the line it ends,
/// whose last segments are always within the tolerance when they are short.
fn own_polyline_near(v: u32, all: &[[u32; 2]], incident: &[Vec<u32>], points: &[DVec2], reach: f64) -> Vec<u32> {
    let mut own = Vec::new();
    let (mut cur, mut came_by, mut walked) = (v, None::<u32>, 0.0);
    loop {
        let next: Vec<u32> = incident[cur as usize].iter().copied().filter(|&si| Some(si) != came_by).collect();
        // Stop at a junction or an end (the start `v` has exactly one segment).
        if next.len() != 1 || own.contains(&next[0]) {
            break;
        }
        let si = next[0];
        own.push(si);
        let s = all[si as usize];
        let other = if s[0] == cur { s[1] } else { s[0] };
        walked += points[cur as usize].distance(points[other as usize]);
        if walked > reach {
            break;
        }
        (cur, came_by) = (other, Some(si));
    }
    own
}

/// How far a dangling end reaches for a line: `snap` in any direction, `extend` straight ahead.
#[derive(Clone, Copy)]
struct Reach {
    snap: f64,
    extend: f64,
}

/// The direction a dangling end `v` points in: from the point `back` px of arc length behind
/// it on its own polyline (`own`, the segments walked from `v`) to `v`.
fn end_direction(v: u32, own: &[u32], all: &[[u32; 2]], points: &[DVec2], back: f64) -> Option<DVec2> {
    let p = points[v as usize];
    let (mut cur, mut walked, mut behind) = (v, 0.0, p);
    for &si in own {
        let s = all[si as usize];
        let other = if s[0] == cur { s[1] } else { s[0] };
        walked += points[cur as usize].distance(points[other as usize]);
        behind = points[other as usize];
        cur = other;
        if walked >= back {
            break;
        }
    }
    let d = p - behind;
    (d.length() > 1e-9).then(|| d / d.length())
}

/// Where the ray `p + t d`, `0 < t <= reach`, first meets segment `[a, b]`: `(t, s)` with the
/// hit at `a + s (b - a)`.
fn ray_hit(p: DVec2, d: DVec2, reach: f64, a: DVec2, b: DVec2) -> Option<(f64, f64)> {
    let e = b - a;
    let denom = d.perp_dot(e);
    if denom.abs() < 1e-12 {
        return None;
    }
    let ap = a - p;
    let t = ap.perp_dot(e) / denom;
    let s = ap.perp_dot(d) / denom;
    (t > 1e-9 && t <= reach && (0.0..=1.0).contains(&s)).then_some((t, s))
}

/// The two passes of [`snap_dangling`].
#[derive(Clone, Copy, PartialEq, Eq)]
enum Pass {
    /// Ends onto the lines beside or ahead of them.
    OntoLines,
    /// Ends still free onto each other.
    EndToEnd,
}

/// Whether the last `reach` px of dangling end `v`'s segment cross one of `candidates` (a line
/// that overshoots the line it meets by a little).
fn crosses_a_line_near_its_end(
    v: u32,
    own: &[u32],
    all: &[[u32; 2]],
    points: &[DVec2],
    reach: f64,
    candidates: impl Iterator<Item = u32>,
) -> bool {
    let Some(&first) = own.first() else { return false };
    let s = all[first as usize];
    let (p, other) = (points[v as usize], points[if s[0] == v { s[1] } else { s[0] } as usize]);
    let len = p.distance(other);
    if len <= 1e-12 {
        return false;
    }
    let back = (other - p) / len;
    candidates.into_iter().any(|si| {
        let c = all[si as usize];
        ray_hit(p, back, reach.min(len), points[c[0] as usize], points[c[1] as usize]).is_some()
    })
}

/// Snaps every dangling end (degree 1, off the frame) onto the nearest other segment or frame
/// side within `reach.snap`, else onto the first one straight ahead within `reach.extend` (a
/// T-junction that stops short of the line it meets: an occluded line ends where visibility
/// flips, which the depth test places up to a pixel or two before the occluding contour),
/// splitting what it lands on; then each end still free onto the nearest other free end within
/// `reach.extend` (two strands of an outline that end side by side), unless its last px cross a
/// line (it is a junction already).
fn snap_dangling(
    points: &mut [DVec2],
    segments: Vec<[u32; 2]>,
    w: f64,
    h: f64,
    reach: Reach,
    longer: &LongerReach,
    stats: &mut BuildStats,
) -> Vec<[u32; 2]> {
    let grid_tol = reach.snap.max(longer.farthest(reach.extend));
    // The frame sides are candidates too: segments 0..4 of `all`.
    let mut all: Vec<[u32; 2]> = vec![[0, 1], [1, 2], [2, 3], [3, 0]];
    all.extend_from_slice(&segments);
    let mut degree = vec![0u32; points.len()];
    for s in &segments {
        degree[s[0] as usize] += 1;
        degree[s[1] as usize] += 1;
    }
    // At most ~4096 cells along a frame side, however large the frame (any cell size finds
    // the same nearest segment; 8 px up to a 32768 px frame).
    let cell = (grid_tol * 8.0).max(8.0).max(w.max(h) / 4096.0);
    let key = |p: DVec2| ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64);
    let mut grid: HashMap<(i64, i64), Vec<u32>> = HashMap::default();
    for (si, s) in all.iter().enumerate() {
        let (a, b) = (points[s[0] as usize], points[s[1] as usize]);
        let pieces = ((a.distance(b) / cell).ceil() as usize).max(1);
        let mut cells = Vec::new();
        for k in 0..pieces {
            let p = a.lerp(b, k as f64 / pieces as f64);
            let q = a.lerp(b, (k + 1) as f64 / pieces as f64);
            let (lo, hi) = (key(p.min(q)), key(p.max(q)));
            for y in lo.1..=hi.1 {
                for x in lo.0..=hi.0 {
                    cells.push((x, y));
                }
            }
        }
        cells.sort_unstable();
        cells.dedup();
        for c in cells {
            grid.entry(c).or_default().push(si as u32);
        }
    }
    // Split points per segment of `all`: (vertex).
    let mut splits: HashMap<u32, Vec<u32>> = HashMap::default();
    // Redirections of dangling vertices onto an existing vertex.
    let mut redirect: HashMap<u32, u32> = HashMap::default();
    // Segments incident to each vertex (indices into `all`), to walk an end's own polyline.
    let mut incident: Vec<Vec<u32>> = vec![Vec::new(); points.len()];
    for (si, s) in all.iter().enumerate().skip(4) {
        incident[s[0] as usize].push(si as u32);
        incident[s[1] as usize].push(si as u32);
    }
    // Pass 1 snaps ends onto lines, pass 2 joins the ends still free end to end: an end beside
    // both a line and another end meets the line, whatever the order of the ends.
    let mut free: Vec<bool> = (0..points.len()).map(|v| degree[v] == 1 && !on_frame(points[v], w, h)).collect();
    let passes: &[Pass] = if reach.extend > 0.0 { &[Pass::OntoLines, Pass::EndToEnd] } else { &[Pass::OntoLines] };
    for &pass in passes {
        for v in 0..points.len() as u32 {
            if !free[v as usize] || degree[v as usize] != 1 {
                continue;
            }
            let p = points[v as usize];
            let reach = Reach { extend: longer.extend_at(p, reach.extend), ..reach };
            let tol = reach.snap.max(reach.extend);
            let own = own_polyline_near(v, &all, &incident, points, 2.0 * tol);
            let (lo, hi) = (key(p - DVec2::splat(tol)), key(p + DVec2::splat(tol)));
            let candidates = || {
                (lo.1..=hi.1)
                    .flat_map(move |y| (lo.0..=hi.0).map(move |x| (x, y)))
                    .filter_map(|c| grid.get(&c))
                    .flatten()
                    .copied()
                    .filter(|&si| {
                        let s = all[si as usize];
                        s[0] != v && s[1] != v && !own.contains(&si)
                    })
            };
            if pass == Pass::EndToEnd {
                // An end that overshoots a line is a junction already (the line splits it
                // there): pulling it back to another end could open the outline it closes.
                if !crosses_a_line_near_its_end(v, &own, &all, points, tol, candidates()) {
                    // Two lines that end side by side (an end-to-end gap): the end joins the nearest
                    // other end within reach (one that met a line in pass 1 too).
                    let own_vertices: Vec<u32> = own.iter().flat_map(|&si| all[si as usize]).collect();
                    let joined = candidates()
                        .flat_map(|si| all[si as usize])
                        .filter(|&u| {
                            u != v
                                && degree[u as usize] == 1
                                && !on_frame(points[u as usize], w, h)
                                && !own_vertices.contains(&u)
                        })
                        .map(|u| (points[u as usize].distance(p), u))
                        .filter(|&(d, _)| d <= reach.extend)
                        .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                    if let Some((_, u)) = joined {
                        stats.snapped_ends += 1;
                        redirect.insert(v, u);
                        degree[u as usize] += 1;
                        degree[v as usize] += 1;
                    }
                }
                continue;
            }
            let mut best: Option<(f64, u32, f64, DVec2)> = None;
            for si in candidates() {
                let s = all[si as usize];
                let (t, q) = closest(points[s[0] as usize], points[s[1] as usize], p);
                let d = q.distance(p);
                if d <= reach.snap && best.is_none_or(|(bd, bs, _, _)| d < bd || (d == bd && si < bs)) {
                    best = Some((d, si, t, q));
                }
            }
            if best.is_none()
                && reach.extend > 0.0
                && let Some(dir) = end_direction(v, &own, &all, points, 2.0)
            {
                for si in candidates() {
                    let s = all[si as usize];
                    let (a, b) = (points[s[0] as usize], points[s[1] as usize]);
                    if let Some((t, sp)) = ray_hit(p, dir, reach.extend, a, b)
                        && best.is_none_or(|(bt, bs, _, _)| t < bt || (t == bt && si < bs))
                    {
                        best = Some((t, si, sp, a.lerp(b, sp)));
                    }
                }
            }
            let Some((_, si, t, q)) = best else { continue };
            let s = all[si as usize];
            stats.snapped_ends += 1;
            free[v as usize] = false;
            // The vertex landed on is no longer dangling (so two ends never snap onto each other
            // in a cycle).
            if t <= 0.0 || q == points[s[0] as usize] {
                redirect.insert(v, s[0]);
                degree[s[0] as usize] += 1;
            } else if t >= 1.0 || q == points[s[1] as usize] {
                redirect.insert(v, s[1]);
                degree[s[1] as usize] += 1;
            } else {
                let q = to_frame(q, w, h, 1e-9);
                points[v as usize] = q;
                splits.entry(si).or_default().push(v);
            }
        }
    }
    let resolve = |mut v: u32| {
        // Chains of redirections (an end redirected onto another redirected end) end in at most
        // `points.len()` steps; the bound guards against a cycle.
        for _ in 0..redirect.len() + 1 {
            match redirect.get(&v) {
                Some(&to) if to != v => v = to,
                _ => break,
            }
        }
        v
    };
    let mut out = Vec::with_capacity(all.len() + splits.len());
    let mut seen = HashSet::default();
    let mut local = BuildStats::default();
    for (si, s) in all.iter().enumerate() {
        let mut chain = vec![s[0]];
        if let Some(list) = splits.get(&(si as u32)) {
            let (a, b) = (points[s[0] as usize], points[s[1] as usize]);
            let d = b - a;
            let mut mids: Vec<(f64, u32)> = list.iter().map(|&v| ((points[v as usize] - a).dot(d), v)).collect();
            mids.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
            chain.extend(mids.into_iter().map(|m| m.1));
        }
        chain.push(s[1]);
        for pair in chain.windows(2) {
            let seg = [resolve(pair[0]), resolve(pair[1])];
            if si < 4 {
                // Frame pieces are re-inserted as frame sides later; only split points matter,
                // and those vertices are inserted anyway.
                continue;
            }
            push_segment(&mut out, &mut seen, seg, &mut local);
        }
    }
    stats.dropped_segments += local.dropped_segments;
    out
}

type Cdt = ConstrainedDelaunayTriangulation<Point2<f64>>;

fn triangulate(width: u32, height: u32, c: &Cleaned) -> Result<Cdt, StageError> {
    let (w, h) = (f64::from(width), f64::from(height));
    let verts: Vec<Point2<f64>> = c.points.iter().map(|p| Point2::new(p.x, p.y)).collect();
    let mut cdt =
        Cdt::bulk_load_cdt(verts, Vec::new()).map_err(|e| StageError::new(format!("triangulation failed: {e:?}")))?;
    let handles: Vec<FixedVertexHandle> = if cdt.num_vertices() == c.points.len() {
        (0..c.points.len()).map(FixedVertexHandle::from_index).collect()
    } else {
        // Never expected (points are distinct), but stay correct if spade merged some.
        let mut hs = Vec::with_capacity(c.points.len());
        for p in &c.points {
            let h = cdt
                .insert(Point2::new(p.x, p.y))
                .map_err(|e| StageError::new(format!("triangulation failed: {e:?}")))?;
            hs.push(h);
        }
        hs
    };
    let _ = (w, h);
    // Frame sides first (corners are points 0..4), then every segment.
    for k in 0..4u32 {
        cdt.add_constraint_and_split(handles[k as usize], handles[((k + 1) % 4) as usize], |p| p);
    }
    for s in &c.segments {
        let (a, b) = (handles[s[0] as usize], handles[s[1] as usize]);
        if a != b {
            cdt.add_constraint_and_split(a, b, |p| p);
        }
    }
    Ok(cdt)
}

/// Builds the topology of `segments` in a `width x height` frame.
pub fn build_topology(
    width: u32,
    height: u32,
    segments: &[[DVec2; 2]],
    tol: Tolerances,
) -> Result<Topology, StageError> {
    build_topology_reaching(width, height, segments, tol, &LongerReach::default())
}

/// Dangling ends that reach farther than `extend_tolerance`: those at exactly these points (as the
/// clean-up leaves them: a map's dangling vertices, built from the same segments and tolerances).
#[derive(Clone, Debug, Default)]
pub struct LongerReach {
    ends: HashSet<(u64, u64)>,
    /// px; how far those ends reach straight ahead or to another end.
    pub extend: f64,
}

impl LongerReach {
    /// `ends` reach `extend` px.
    pub fn new(ends: impl IntoIterator<Item = DVec2>, extend: f64) -> Self {
        Self { ends: ends.into_iter().map(point_key).collect(), extend }
    }

    /// How far the end at `p` reaches straight ahead, given everyone else's `extend`.
    fn extend_at(&self, p: DVec2, extend: f64) -> f64 {
        if extend > 0.0 && self.extend.is_finite() && self.ends.contains(&point_key(p)) {
            extend.max(self.extend)
        } else {
            extend
        }
    }

    /// The farthest any end reaches, given everyone else's `extend`.
    fn farthest(&self, extend: f64) -> f64 {
        if extend > 0.0 && !self.ends.is_empty() && self.extend.is_finite() { extend.max(self.extend) } else { extend }
    }

    /// Whether no end reaches farther than the rest.
    pub fn is_empty(&self) -> bool {
        self.ends.is_empty()
    }
}

fn point_key(p: DVec2) -> (u64, u64) {
    (p.x.to_bits(), p.y.to_bits())
}

/// [`build_topology`], with the dangling ends of `longer` reaching farther.
pub fn build_topology_reaching(
    width: u32,
    height: u32,
    segments: &[[DVec2; 2]],
    tol: Tolerances,
    longer: &LongerReach,
) -> Result<Topology, StageError> {
    if width == 0 || height == 0 {
        return Err(StageError::new(format!("cannot build a planar map of a {width} x {height} image")));
    }
    let cleaned = clean(width, height, segments, tol, longer);
    // What the clean-up does not prevent is a stage error, never a crash of the run.
    let cdt = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| triangulate(width, height, &cleaned)))
        .map_err(|_| StageError::new("the triangulation library failed on this input (internal panic)"))??;
    let area: f64 = cdt.inner_faces().map(|f| f.area()).sum();
    let frame = f64::from(width) * f64::from(height);
    if !((area - frame).abs() <= 1e-9 * frame) {
        return Err(StageError::new(format!(
            "the triangulation library failed on this input (its triangles cover {area} px², not the frame's {frame})"
        )));
    }
    let mut topo = extract(&cdt, width, height);
    let dangling = topo.stats.dangling_ends;
    topo.stats = cleaned.stats;
    topo.stats.dangling_ends = dangling;
    topo.stats.split_vertices = cdt.num_vertices().saturating_sub(cleaned.points.len());
    Ok(topo)
}

const NONE: u32 = u32::MAX;

/// Regions: each inner face's region, by flood fill across the edges that are not lines, and
/// each region's area.
fn flood_regions(cdt: &Cdt) -> (Vec<u32>, Vec<f64>) {
    let nf = cdt.num_all_faces();
    let mut face_region = vec![NONE; nf];
    let mut areas: Vec<f64> = Vec::new();
    let mut stack = Vec::new();
    for f in cdt.inner_faces() {
        let fi = f.fix().index();
        if face_region[fi] != NONE {
            continue;
        }
        let r = areas.len() as u32;
        areas.push(0.0);
        face_region[fi] = r;
        stack.push(f.fix());
        while let Some(fh) = stack.pop() {
            let face = cdt.face(fh);
            areas[r as usize] += face.area();
            for e in face.adjacent_edges() {
                if cdt.is_constraint_edge(e.fix().as_undirected()) {
                    continue;
                }
                if let Some(nb) = e.rev().face().as_inner() {
                    let ni = nb.fix().index();
                    if face_region[ni] == NONE {
                        face_region[ni] = r;
                        stack.push(nb.fix());
                    }
                }
            }
        }
    }
    (face_region, areas)
}

/// Each region's neighbours, and the variables: one per pair of adjacent regions (all the
/// curves between them), one per curve inside a region; each curve given its variable.
fn variables_of(curves: &mut [Curve], regions: usize) -> (Vec<Vec<u32>>, Vec<Variable>) {
    let mut neighbours: Vec<Vec<u32>> = vec![Vec::new(); regions];
    let mut variables: Vec<Variable> = Vec::new();
    let mut pair_var: HashMap<(u32, u32), u32> = HashMap::default();
    for (ci, c) in curves.iter_mut().enumerate() {
        let (a, b) = (c.left.min(c.right), c.left.max(c.right));
        if a == NONE || b == NONE {
            // Not expected: every line edge has inner faces on both sides.
            c.variable = variables.len() as u32;
            variables.push(Variable { regions: [a, b], curves: vec![ci as u32] });
            continue;
        }
        if a == b {
            c.variable = variables.len() as u32;
            variables.push(Variable { regions: [a, a], curves: vec![ci as u32] });
        } else {
            let next = variables.len() as u32;
            let var = *pair_var.entry((a, b)).or_insert(next);
            if var == next {
                variables.push(Variable { regions: [a, b], curves: Vec::new() });
                neighbours[a as usize].push(b);
                neighbours[b as usize].push(a);
            }
            variables[var as usize].curves.push(ci as u32);
            c.variable = var;
        }
    }
    for n in &mut neighbours {
        n.sort_unstable();
        n.dedup();
    }
    (neighbours, variables)
}

fn extract(cdt: &Cdt, width: u32, height: u32) -> Topology {
    let vertices: Vec<DVec2> = cdt.vertices().map(|v| DVec2::new(v.position().x, v.position().y)).collect();
    let (face_region, areas) = flood_regions(cdt);
    let inner: Vec<FixedFaceHandle<InnerTag>> = cdt.fixed_inner_faces().collect();
    let triangles: Vec<Triangle> = inner
        .par_iter()
        .map(|&f| {
            let v = cdt.face(f).vertices().map(|v| v.fix().index() as u32);
            Triangle { v, region: face_region[f.index()] }
        })
        .collect();
    let region_of = |e: spade::handles::DirectedEdgeHandle<'_, Point2<f64>, (), spade::CdtEdge<()>, ()>| {
        e.face().as_inner().map_or(NONE, |f| face_region[f.fix().index()])
    };
    let is_frame = |e: spade::handles::DirectedEdgeHandle<'_, Point2<f64>, (), spade::CdtEdge<()>, ()>| {
        e.face().is_outer() || e.rev().face().is_outer()
    };
    let mut touches_frame = vec![false; areas.len()];
    for e in cdt.convex_hull() {
        let r = region_of(e.rev());
        if r != NONE {
            touches_frame[r as usize] = true;
        }
    }
    // Constraint degree per vertex, frame included.
    let degree: Vec<u32> = (0..cdt.num_vertices())
        .into_par_iter()
        .map(|v| {
            let v = cdt.vertex(FixedVertexHandle::from_index(v));
            v.out_edges().filter(|e| cdt.is_constraint_edge(e.fix().as_undirected())).count() as u32
        })
        .collect();
    let is_line = |e: spade::handles::DirectedEdgeHandle<'_, Point2<f64>, (), spade::CdtEdge<()>, ()>| {
        cdt.is_constraint_edge(e.fix().as_undirected()) && !is_frame(e)
    };
    let mut visited = vec![false; cdt.num_undirected_edges()];
    let mut curves = Vec::new();
    for pass in 0..2 {
        for v in cdt.vertices() {
            if pass == 0 && degree[v.fix().index()] == 2 {
                continue;
            }
            for start in v.out_edges() {
                if !is_line(start) || visited[start.fix().as_undirected().index()] {
                    continue;
                }
                let mut chain = vec![v.fix().index() as u32];
                let mut e = start;
                let mut length = 0.0;
                let mut closed = false;
                loop {
                    visited[e.fix().as_undirected().index()] = true;
                    length += vertices[e.from().fix().index()].distance(vertices[e.to().fix().index()]);
                    let to = e.to();
                    if to.fix() == v.fix() {
                        closed = true;
                        break;
                    }
                    chain.push(to.fix().index() as u32);
                    if degree[to.fix().index()] != 2 {
                        break;
                    }
                    let next = to
                        .out_edges()
                        .find(|n| n.fix() != e.rev().fix() && cdt.is_constraint_edge(n.fix().as_undirected()));
                    match next {
                        Some(n) if is_line(n) && !visited[n.fix().as_undirected().index()] => e = n,
                        _ => break,
                    }
                }
                curves.push(Curve {
                    left: region_of(start),
                    right: region_of(start.rev()),
                    vertices: chain,
                    closed,
                    variable: 0,
                    length,
                });
            }
        }
    }
    let (neighbours, variables) = variables_of(&mut curves, areas.len());
    let dangling = degree.iter().filter(|&&d| d == 1).count();
    Topology {
        width,
        height,
        vertices,
        triangles,
        areas,
        neighbours,
        touches_frame,
        curves,
        variables,
        stats: BuildStats { dangling_ends: dangling, ..Default::default() },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A square whose top side stops 1.5 px short of its right side (an occluded line ending
    /// where its visibility flipped): with the end extended straight ahead the square encloses
    /// a region; a line ending 1.5 px *beside* a line (parallel to it) is left alone.
    #[test]
    fn ends_that_stop_short_of_a_line_ahead_or_beside_another_end_join_it() {
        let p = |x: f64, y: f64| DVec2::new(x, y);
        let square = vec![
            [p(20.0, 20.0), p(20.0, 60.0)],
            [p(20.0, 60.0), p(60.0, 60.0)],
            [p(60.0, 60.0), p(60.0, 20.0)],
            [p(20.0, 20.0), p(58.5, 20.0)],
        ];
        let regions = |segments: &[[DVec2; 2]], extend: f64| {
            let tol = Tolerances { snap_tolerance: 0.5, merge_distance: 0.05, extend_tolerance: extend };
            build_topology(100, 80, segments, tol).unwrap().areas.len()
        };
        assert_eq!(regions(&square, 0.0), 1, "open: one region");
        assert_eq!(regions(&square, 2.0), 2, "closed: the square and the rest");
        assert_eq!(regions(&square, 1.0), 1, "1.5 px is beyond a 1 px reach");
        // Two strands ending side by side, 1.2 px apart (neither points at the other): they join.
        let strands = vec![
            [p(20.0, 20.0), p(20.0, 60.0)],
            [p(20.0, 60.0), p(60.0, 60.0)],
            [p(60.0, 60.0), p(60.0, 20.0)],
            [p(60.0, 20.0), p(40.0, 20.0)],
            [p(20.0, 20.0), p(40.8, 20.9)],
        ];
        assert_eq!(regions(&strands, 0.0), 1);
        assert_eq!(regions(&strands, 2.0), 2);
        // Beside, not ahead: a line ending next to a parallel line 1.5 px away stays open.
        let beside = vec![[p(20.0, 20.0), p(60.0, 20.0)], [p(20.0, 21.5), p(50.0, 21.5)]];
        let tol = Tolerances { snap_tolerance: 0.5, merge_distance: 0.05, extend_tolerance: 2.0 };
        let t = build_topology(100, 80, &beside, tol).unwrap();
        assert_eq!(t.areas.len(), 1);
    }

    /// Found on Suzanne in a turntable (one frame in twelve lost its head into the background):
    /// a cheek outline overshoots the chin's outline by 0.52 px, and a 1.6 px strand beside it
    /// ends 0.23 px short of the chin. Joined end to end first, the outline's end was pulled back
    /// to the strand's end, which then no longer counted as dangling and never met the chin: the
    /// face leaked out through a 0.23 px gap. Ends meet lines before they meet each other, and an
    /// end that overshoots a line joins no other end.
    #[test]
    fn an_outline_that_overshoots_a_line_beside_a_short_strand_stays_closed() {
        let p = |x: f64, y: f64| DVec2::new(x, y);
        let (chin_a, chin_b) = (p(811.7420374837284, 634.2492765990188), p(809.5408709944059, 637.6884706825275));
        // A closed outline: the cheek comes down onto the chin line, which runs back up to the
        // cheek's start around a box.
        let segments = vec![
            [p(802.8124273000167, 617.3746900568362), p(810.4901286558951, 637.1724565801117)],
            [p(809.7527249875706, 634.8807010551385), p(810.0529656612093, 636.4686426583634)],
            [p(830.0, 620.0), chin_a],
            [chin_a, chin_b],
            [chin_b, p(805.4995770893938, 645.7014406586602)],
            [p(805.4995770893938, 645.7014406586602), p(780.0, 650.0)],
            [p(780.0, 650.0), p(780.0, 600.0)],
            [p(780.0, 600.0), p(802.8124273000167, 617.3746900568362)],
            [p(830.0, 620.0), p(830.0, 600.0)],
            [p(830.0, 600.0), p(802.8124273000167, 617.3746900568362)],
        ];
        let tol = Tolerances { snap_tolerance: 0.5, merge_distance: 0.05, extend_tolerance: 2.0 };
        let topo = build_topology(900, 700, &segments, tol).unwrap();
        // The background, the face left of the cheek and the face right of it: the cheek closes
        // both against the chin.
        assert_eq!(topo.areas.len(), 3, "{:?}", topo.areas);
        // Each order of the segments gives the same regions (the passes do not depend on it).
        let mut reversed = segments.clone();
        reversed.reverse();
        assert_eq!(build_topology(900, 700, &reversed, tol).unwrap().areas.len(), 3);
    }

    /// Found by `tests/fuzz_segments.rs`: the snapping grid had 8 px cells whatever the frame, so
    /// the frame sides of a 2^32 px frame filled ~10^9 cells and ran out of memory.
    #[test]
    fn huge_frame_snaps_without_a_huge_grid() {
        let segs = [[DVec2::new(1e3, 1e3), DVec2::new(2e3, 1.5e3)]];
        let tol = Tolerances { snap_tolerance: 0.5, merge_distance: 0.05, extend_tolerance: 0.0 };
        let topo = build_topology(u32::MAX, u32::MAX, &segs, tol).unwrap();
        let side = f64::from(u32::MAX);
        let total: f64 = topo.areas.iter().sum();
        assert!((total - side * side).abs() <= 1e-6 * side * side, "{total}");
        assert_eq!(topo.curves.len(), 1);
    }

    /// Found by `tests/fuzz_segments.rs`: with a tiny merge distance the point grid's cells were
    /// so small that a frame corner's cell key saturated and its neighbour overflowed.
    #[test]
    fn tiny_merge_distance_on_a_tall_frame() {
        let tol = Tolerances { snap_tolerance: 0.0, merge_distance: f64::MIN_POSITIVE, extend_tolerance: 0.0 };
        let topo = build_topology(8, 1 << 24, &[], tol).unwrap();
        assert_eq!(topo.areas.len(), 1);
    }

    fn segs(list: &[[f64; 4]]) -> Vec<[DVec2; 2]> {
        list.iter().map(|s| [DVec2::new(s[0], s[1]), DVec2::new(s[2], s[3])]).collect()
    }

    /// Found by `tests/fuzz_segments.rs`: five crossing lines at the default tolerances, the
    /// snapped ends on lines only up to rounding: spade panicked (caught, but an error for a
    /// valid drawing).
    #[test]
    fn snapped_ends_on_lines_triangulate() {
        let s = segs(&[
            [35.06501310834634, 34.125, 81.03851351536684, 91.0],
            [7.875, 91.0, 36.215303041148985, 35.257637673182195],
            [-4.69683679760503, -15.065407373366831, 58.02232336969897, 62.52607909022826],
            [39.375, 81.70282811701703, 47.666966046764216, 49.715200159374106],
            [45.87945480754184, 56.6108198674002, 54.359586563658674, 23.897311621389946],
        ]);
        let topo =
            build_topology(63, 91, &s, Tolerances { snap_tolerance: 0.5, merge_distance: 0.05, extend_tolerance: 0.0 })
                .unwrap();
        let total: f64 = topo.areas.iter().sum();
        assert!((total - 63.0 * 91.0).abs() < 1e-9 * 63.0 * 91.0, "{total}");
    }

    /// Found by `tests/fuzz_segments.rs` in a release build (old code: spade 2.15.1 looped
    /// forever here, with its debug assertions off; reduced from 33 segments): after the
    /// clean-up no point is left a hair off a segment (step 5), and the map covers the frame.
    #[test]
    fn points_a_hair_off_lines_split_them() {
        let s = segs(&[
            [33.0, 32.006530395957164, 15.446046395308109, 12.867931319275801],
            [28.90763980074796, 27.544741166326386, -1.9015362455099307, -6.045667097862157],
            [0.0, 97.65465466382898, 25.173536719095246, 23.473549946380924],
            [-3.3057972747116953, -7.57669477641983, 24.30005621686624, 22.52121786724229],
            [0.0, 46.28851014333909, 33.000000001, 16.42204301202653],
            [20.625, 25.234233355119926, 23.400239196868323, 21.540171943178116],
            [22.66191452617416, 20.73519645263785, 52.32828084297055, 53.0796302927372],
            [22.595357110473607, 22.61153323696104, 20.56185823510783, 25.318280005020686],
        ]);
        let tol = Tolerances { snap_tolerance: 3.560060502233202, merge_distance: 0.05, extend_tolerance: 0.0 };
        let cleaned = clean(33, 96, &s, tol, &LongerReach::default());
        for seg in &cleaned.segments {
            let (a, b) = (cleaned.points[seg[0] as usize], cleaned.points[seg[1] as usize]);
            for (i, p) in cleaned.points.iter().enumerate() {
                let (t, q) = closest(a, b, *p);
                let inside = t > 0.0 && t < 1.0 && !seg.contains(&(i as u32));
                assert!(!inside || q.distance(*p) > 1e-7, "point {i} {p} is {} px off segment {seg:?}", q.distance(*p));
            }
        }
        let topo = build_topology(33, 96, &s, tol).unwrap();
        let total: f64 = topo.areas.iter().sum();
        assert!((total - 33.0 * 96.0).abs() < 1e-9 * 33.0 * 96.0, "{total}");
    }
}
