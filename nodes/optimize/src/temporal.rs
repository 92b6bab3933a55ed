//! Coherence across frames (SPEC 9, keyframes with priors): what persists between two frames of
//! a shot, the priors it gives, and the temporal term T that pulls a frame's priorities to them.
//!
//! A curve of the planar map lies on mesh edges of the scene ([`EdgeKey`]: the object and the
//! edge's welded ends), found by looking up where each short piece of the curve lies among the
//! extracted lines it was built from. Two frames' variables correspond through the edges they
//! share, weighted by the length along them. A keyframe gives a variable the length-weighted
//! mean of the keyframe priorities on its edges, when at least [`MIN_SHARED`] of its length is on
//! edges the keyframe drew (and it is at least [`MIN_PRIOR_PX`] long); the prior zhat of an in-between frame interpolates its two keyframes'
//! by frame distance (one keyframe alone gives its own). Then
//! T(z) = sum over variables with a prior of (z_i - zhat_i)^2, weighted by `temporal_weight`.

use std::collections::HashMap;

use glam::{DVec2, Vec3};
use regionink_core::{Lines, PlanarMap, Priorities, PriorityIndex, StageError};

/// A mesh edge of one object: (object, smaller welded vertex, larger welded vertex).
pub type EdgeKey = (u32, u32, u32);

/// A curve piece lies on a line when the line passes within this many pixels of its middle.
pub const REACH_PX: f64 = 1.5;
/// Curves are looked up in pieces at most this long (px).
pub const PIECE_PX: f64 = 2.0;
/// The share of a variable's length that must lie on edges a keyframe drew for it to take that
/// keyframe's prior.
pub const MIN_SHARED: f64 = 0.5;
/// A priority whose pieces on lines are shorter than this (px) takes no prior: it is one lookup
/// at a junction, where the lines that meet all pass within reach, so the edge it finds may be
/// another line's (one a keyframe deleted), and holding it there opens the regions it closes.
pub const MIN_PRIOR_PX: f64 = PIECE_PX;

/// The extracted lines' segments in a uniform grid, to find the one nearest a point.
struct SegmentGrid {
    cell: f64,
    cells: HashMap<(i64, i64), Vec<u32>>,
    segments: Vec<([DVec2; 2], [Vec3; 2], EdgeKey)>,
}

/// A short piece of a curve: the mesh edge it lies on, the world point it shows and its length (px).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Piece {
    /// The mesh edge.
    pub edge: EdgeKey,
    /// The world-space point under its middle.
    pub point: Vec3,
    /// Its length in pixels.
    pub length: f64,
}

impl SegmentGrid {
    fn new(lines: &Lines) -> Self {
        let mut segments = Vec::new();
        for p in &lines.polylines {
            let n = p.vertices.len();
            let count = if p.closed && n > 2 { n } else { n.saturating_sub(1) };
            for k in 0..count {
                let (a, b) = (&p.vertices[k], &p.vertices[(k + 1) % n]);
                // A segment lies on the edge of the vertex that ends it (see `LineVertex::edge`).
                let edge = if k + 1 < n { b.edge } else { a.edge };
                segments.push(([a.pos, b.pos], [a.point, b.point], (b.object, edge.a, edge.b)));
            }
        }
        let cell = 4.0;
        let mut cells: HashMap<(i64, i64), Vec<u32>> = HashMap::new();
        for (i, (s, _, _)) in segments.iter().enumerate() {
            let (lo, hi) = (s[0].min(s[1]) - DVec2::splat(REACH_PX), s[0].max(s[1]) + DVec2::splat(REACH_PX));
            if !lo.is_finite() || !hi.is_finite() {
                continue;
            }
            let (x0, y0) = ((lo.x / cell).floor() as i64, (lo.y / cell).floor() as i64);
            let (x1, y1) = ((hi.x / cell).floor() as i64, (hi.y / cell).floor() as i64);
            // A segment longer than the whole picture is clipped to what can matter.
            if (x1 - x0) * (y1 - y0) > 1 << 20 {
                continue;
            }
            for x in x0..=x1 {
                for y in y0..=y1 {
                    cells.entry((x, y)).or_default().push(i as u32);
                }
            }
        }
        Self { cell, cells, segments }
    }

    /// The edge of the segment nearest `p` within [`REACH_PX`] (ties to the lower index), and
    /// the world point there.
    fn edge_near(&self, p: DVec2) -> Option<(EdgeKey, Vec3)> {
        let key = ((p.x / self.cell).floor() as i64, (p.y / self.cell).floor() as i64);
        let mut best: Option<(f64, u32, f64)> = None;
        for &i in self.cells.get(&key)? {
            let ([a, b], _, _) = self.segments[i as usize];
            let (t, q) = regionink_planar::build::closest(a, b, p);
            let d = p.distance(q);
            if d <= REACH_PX && best.is_none_or(|(bd, bi, _)| d < bd || (d == bd && i < bi)) {
                best = Some((d, i, t));
            }
        }
        best.map(|(_, i, t)| {
            let (_, [pa, pb], edge) = self.segments[i as usize];
            (edge, pa.lerp(pb, t as f32))
        })
    }
}

/// Per priority (variable, or curve for per-curve priorities) of `map`: the pieces of its curves
/// that lie on lines, in curve order.
pub fn priority_pieces(map: &PlanarMap, lines: &Lines, index: PriorityIndex) -> Vec<Vec<Piece>> {
    let per_curve = curve_pieces(map, lines);
    match index {
        PriorityIndex::Curves => per_curve,
        PriorityIndex::Variables => by_variable(map, &per_curve),
    }
}

/// Per variable of `map`: the pieces of its curves ([`curve_pieces`]), in curve order.
pub fn by_variable(map: &PlanarMap, per_curve: &[Vec<Piece>]) -> Vec<Vec<Piece>> {
    let mut out: Vec<Vec<Piece>> = vec![Vec::new(); map.variables.len()];
    for (curve, pieces) in map.curves.iter().zip(per_curve) {
        if let Some(bag) = out.get_mut(curve.variable as usize) {
            bag.extend_from_slice(pieces);
        }
    }
    out
}

/// Per curve of `map`: the pieces of it that lie on lines.
pub fn curve_pieces(map: &PlanarMap, lines: &Lines) -> Vec<Vec<Piece>> {
    let grid = SegmentGrid::new(lines);
    let mut out: Vec<Vec<Piece>> = vec![Vec::new(); map.curves.len()];
    for (curve, bag) in map.curves.iter().zip(&mut out) {
        let points = map.curve_points(curve);
        let n = points.len();
        let count = if curve.closed && n > 2 { n } else { n.saturating_sub(1) };
        for k in 0..count {
            let (a, b) = (points[k], points[(k + 1) % n]);
            let length = a.distance(b);
            let pieces = (length / PIECE_PX).ceil().max(1.0);
            for j in 0..pieces as usize {
                let middle = a.lerp(b, (j as f64 + 0.5) / pieces);
                if let Some((edge, point)) = grid.edge_near(middle) {
                    bag.push(Piece { edge, point, length: length / pieces });
                }
            }
        }
    }
    out
}

/// What one keyframe says of a frame's priorities: per priority of the frame, the
/// length-weighted mean over its pieces of the keyframe priority of the piece nearest in the world
/// on the same mesh edge (`None` where less than [`MIN_SHARED`] of its length lies on edges the
/// keyframe drew, or its pieces are shorter than [`MIN_PRIOR_PX`]).
pub fn keyframe_prior(
    frame_pieces: &[Vec<Piece>],
    keyframe_pieces: &[Vec<Piece>],
    keyframe_z: &[f32],
) -> Vec<Option<f32>> {
    let mut on_edge: HashMap<EdgeKey, Vec<(Vec3, f32)>> = HashMap::new();
    for (i, pieces) in keyframe_pieces.iter().enumerate() {
        let Some(&z) = keyframe_z.get(i) else { continue };
        for piece in pieces {
            on_edge.entry(piece.edge).or_default().push((piece.point, z));
        }
    }
    frame_pieces
        .iter()
        .map(|pieces| {
            let total: f64 = pieces.iter().map(|p| p.length).sum();
            let (mut num, mut shared) = (0.0, 0.0);
            for piece in pieces {
                let Some(there) = on_edge.get(&piece.edge) else { continue };
                let nearest = there
                    .iter()
                    .map(|&(point, z)| (point.distance_squared(piece.point), z))
                    .min_by(|a, b| a.0.total_cmp(&b.0))
                    .map(|(_, z)| z);
                if let Some(z) = nearest {
                    num += piece.length * f64::from(z);
                    shared += piece.length;
                }
            }
            (total >= MIN_PRIOR_PX && shared >= MIN_SHARED * total).then(|| (num / shared) as f32)
        })
        .collect()
}

/// What a keyframe kept, per curve of its map (1 kept, 0 deleted), as `threshold` at `tau` keeps
/// them: its priorities against tau ([`regionink_planar::threshold::kept_curves`]), then the
/// outlines silhouettes-before-details restores ([`regionink_planar::silhouettes`]). The frames
/// after it are pulled to what was drawn there, not to the priorities alone: a priority the
/// threshold restores, or one kept between tau and 0.5, would otherwise be deleted at the next
/// frame and restored again, a flip every frame.
pub fn kept_at_keyframe(map: &PlanarMap, priorities: &Priorities, tau: f32) -> Result<Vec<f32>, StageError> {
    let mut keep = regionink_planar::threshold::kept_curves(map, priorities, tau)?;
    regionink_planar::silhouettes::keep_silhouettes(map, &mut keep);
    Ok(keep.into_iter().map(|k| if k { 1.0 } else { 0.0 }).collect())
}

/// The prior of a frame at `t` (0 at the first keyframe, 1 at the second) between two keyframes'
/// priors: interpolated where both give one, the one that does otherwise.
pub fn interpolate(first: &[Option<f32>], second: &[Option<f32>], t: f32) -> Vec<Option<f32>> {
    first
        .iter()
        .zip(second)
        .map(|(&a, &b)| match (a, b) {
            (Some(a), Some(b)) => Some(a + (b - a) * t),
            (a, b) => a.or(b),
        })
        .collect()
}

/// A prior as a decision: 1 from 0.5 up (kept by most of what it corresponds to, or by the nearer
/// keyframe), else 0. Priors left between 0 and 1 would leave those variables to be decided
/// afresh at every frame, which is the flicker coherence is for; decided ones flip once, where
/// their keyframes disagree, half way between them.
pub fn decided(prior: &[Option<f32>]) -> Vec<Option<f32>> {
    prior.iter().map(|p| p.map(|z| if z >= 0.5 { 1.0 } else { 0.0 })).collect()
}

/// The temporal term: T = sum over priorities with a prior of (z_i - zhat_i)^2.
#[derive(Clone, Debug, Default)]
pub struct Temporal {
    /// Per priority, its prior.
    pub prior: Vec<Option<f32>>,
    /// The priorities with a prior are held at it (not optimized): a frame between keyframes
    /// keeps what they decided.
    pub hold: bool,
}

impl Temporal {
    /// T at `z`; with `grad`, adds `weight` times its gradient to it.
    pub fn evaluate(&self, z: &[f32], weight: f64, grad: Option<&mut [f64]>) -> f64 {
        let mut value = 0.0;
        let mut grad = grad;
        for (i, (&zi, prior)) in z.iter().zip(&self.prior).enumerate() {
            let Some(zhat) = prior else { continue };
            let d = f64::from(zi) - f64::from(*zhat);
            value += d * d;
            if let Some(g) = grad.as_deref_mut() {
                g[i] += weight * 2.0 * d;
            }
        }
        value
    }

    /// Priorities with a prior.
    pub fn covered(&self) -> usize {
        self.prior.iter().filter(|p| p.is_some()).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use regionink_core::{LineKind, LineVertex, MeshEdge, Polyline};

    fn line(object: u32, points: &[(f64, f64)], first_vertex: u32) -> Polyline {
        let vertices = points
            .iter()
            .enumerate()
            .map(|(k, &(x, y))| {
                let v = first_vertex + k as u32;
                LineVertex {
                    pos: DVec2::new(x, y),
                    point: glam::Vec3::new(x as f32, y as f32, 0.0),
                    depth: 0.5,
                    edge: MeshEdge { a: v.saturating_sub(1), b: v.max(1) },
                    object,
                    rest: glam::Vec3::new(x as f32, y as f32, 0.0),
                }
            })
            .collect();
        Polyline { kind: LineKind::Crease, object, closed: false, vertices }
    }

    /// The gradient of T, checked against central finite differences.
    #[test]
    fn temporal_gradient_matches_finite_differences() {
        let t = Temporal { prior: vec![Some(0.2), None, Some(1.0), Some(0.0), Some(0.7)], hold: false };
        let z = [0.5f32, 0.3, 0.25, 0.9, 0.7];
        let weight = 3.0;
        let mut grad = vec![0.0; z.len()];
        let value = t.evaluate(&z, weight, Some(&mut grad));
        let expected = 0.3f64.powi(2) + 0.75f64.powi(2) + 0.9f64.powi(2);
        assert!((value - expected).abs() < 1e-6, "{value} vs {expected}");
        let h = 1e-3f32;
        for i in 0..z.len() {
            let (mut up, mut down) = (z, z);
            up[i] += h;
            down[i] -= h;
            let fd = weight * (t.evaluate(&up, weight, None) - t.evaluate(&down, weight, None)) / f64::from(2.0 * h);
            assert!((fd - grad[i]).abs() < 1e-3 * (1.0 + fd.abs()), "priority {i}: fd {fd} vs analytic {}", grad[i]);
        }
        assert_eq!(grad[1], 0.0, "no prior, no pull");
    }

    /// What a keyframe drew is what its threshold keeps: a priority from tau up counts as kept
    /// (even below 0.5), and an outline below tau that silhouettes-before-details restores around
    /// a kept line inside it counts as kept too (else the frames after would delete it and their
    /// threshold restore it again, frame after frame).
    #[test]
    fn a_keyframe_drew_what_its_threshold_keeps_restored_outlines_included() {
        let (w, h) = (200u32, 120u32);
        let square = |x0: f64, y0: f64, x1: f64, y1: f64| {
            let c = [DVec2::new(x0, y0), DVec2::new(x1, y0), DVec2::new(x1, y1), DVec2::new(x0, y1)];
            (0..4).map(move |k| [c[k], c[(k + 1) % 4]])
        };
        // A body (outer square), a window inside it, and a lone square beside them.
        let segs: Vec<[DVec2; 2]> = square(20.5, 20.5, 100.5, 100.5)
            .chain(square(40.5, 40.5, 80.5, 80.5))
            .chain(square(130.5, 30.5, 180.5, 80.5))
            .collect();
        let exact = regionink_planar::Tolerances { snap_tolerance: 0.0, merge_distance: 0.0, extend_tolerance: 0.0 };
        let topo = regionink_planar::build_topology(w, h, &segs, exact).unwrap();
        let map = regionink_planar::labels::finish(topo, &crate::testutil::fake_buffers(w, h)).unwrap();
        let curve_at = |x: f64, y: f64| {
            let near = |c: &regionink_core::planar::Curve| {
                c.vertices.iter().any(|&v| map.vertices[v as usize].distance(DVec2::new(x, y)) < 1.0)
            };
            map.curves.iter().position(near).expect("a curve there")
        };
        let (body, window, lone) = (curve_at(20.5, 20.5), curve_at(40.5, 40.5), curve_at(130.5, 30.5));
        let mut z = vec![0.0f32; map.variables.len()];
        z[map.curves[window].variable as usize] = 0.3;
        z[map.curves[lone].variable as usize] = 0.05;
        let priorities = Priorities {
            index: PriorityIndex::Variables,
            z,
            history: Vec::new(),
            weights: [1.0; 3],
            prior: Vec::new(),
            curve_prior: Vec::new(),
        };
        let drew = kept_at_keyframe(&map, &priorities, 0.1).unwrap();
        assert_eq!(drew[window], 1.0, "kept from tau up, though below 0.5");
        assert_eq!(drew[body], 1.0, "the body's outline, restored around its kept window");
        assert_eq!(drew[lone], 0.0, "below tau, nothing inside it: deleted");
        assert_eq!(priorities.curve_values(&map)[body], 0.0, "the priority alone says deleted");
        // At a higher tau the window goes, and the body's outline with it.
        let drew = kept_at_keyframe(&map, &priorities, 0.5).unwrap();
        assert_eq!((drew[window], drew[body]), (0.0, 0.0));
    }

    /// Two frames of the same lines, the second moved by a pixel: each variable finds the
    /// keyframe's priority of the line it lies on, and a line the keyframe did not draw has none.
    #[test]
    fn a_variable_takes_the_priority_of_the_mesh_edges_it_shares_with_the_keyframe() {
        let (w, h) = (120u32, 80u32);
        let draw = |dx: f64, third: bool| {
            let mut polylines = vec![
                line(0, &[(10.0 + dx, 20.5), (60.0 + dx, 20.5), (110.0 + dx, 20.5)], 10),
                line(1, &[(10.0 + dx, 50.5), (110.0 + dx, 50.5)], 30),
            ];
            if third {
                polylines.push(line(2, &[(10.0 + dx, 70.5), (110.0 + dx, 70.5)], 50));
            }
            Lines { width: w, height: h, polylines, rest_units_per_px: 0.0, ..Default::default() }
        };
        let map_of = |lines: &Lines| {
            let segs = regionink_planar::segments_of(lines);
            let tolerances =
                regionink_planar::Tolerances { snap_tolerance: 2.0, merge_distance: 0.5, extend_tolerance: 2.0 };
            let topo = regionink_planar::build_topology(w, h, &segs, tolerances).unwrap();
            regionink_planar::labels::finish(topo, &crate::testutil::fake_buffers(w, h)).unwrap()
        };
        let (key_lines, frame_lines) = (draw(0.0, false), draw(1.0, true));
        let (key_map, frame_map) = (map_of(&key_lines), map_of(&frame_lines));
        let key_edges = priority_pieces(&key_map, &key_lines, PriorityIndex::Variables);
        let frame_edges = priority_pieces(&frame_map, &frame_lines, PriorityIndex::Variables);
        // The keyframe gives each of its variables a distinct priority.
        let key_z: Vec<f32> = (0..key_map.variables.len()).map(|i| 0.1 + 0.2 * i as f32).collect();
        let prior = keyframe_prior(&frame_edges, &key_edges, &key_z);
        let object_of = |pieces: &[Piece]| pieces.first().map(|p| p.edge.0);
        for (i, bag) in frame_edges.iter().enumerate() {
            let object = object_of(bag).expect("every curve lies on a line");
            let key_var = key_edges.iter().position(|b| object_of(b) == Some(object));
            match key_var {
                Some(k) => assert_eq!(prior[i], Some(key_z[k]), "variable {i} on object {object}"),
                None => assert_eq!(prior[i], None, "object {object} is not in the keyframe"),
            }
        }
        assert!(prior.iter().any(Option::is_none) && prior.iter().any(Option::is_some));
        // A priority of one piece shorter than MIN_PRIOR_PX (a junction's sliver of a curve) takes
        // none, though its edge is the keyframe's; one that long does.
        let piece = |length: f64| vec![Piece { length, ..key_edges[0][0] }];
        let short = keyframe_prior(&[piece(0.5 * MIN_PRIOR_PX), piece(MIN_PRIOR_PX)], &key_edges, &key_z);
        assert_eq!(short, vec![None, Some(key_z[0])]);
        // Interpolation by frame distance, and one keyframe alone.
        assert_eq!(
            interpolate(&[Some(0.0), None, None], &[Some(1.0), Some(0.4), None], 0.25),
            vec![Some(0.25), Some(0.4), None]
        );
    }
}
