//! Coherence across frames (SPEC 9, keyframes with priors) in the optimization: the priors a
//! keyframe gives a frame's priorities, and the temporal term T that pulls them there.
//!
//! Curves correspond between frames through the mesh edges they lie on
//! ([`regionink_planar::correspond`], re-exported here). A keyframe gives a variable the
//! length-weighted mean of what it drew on the variable's edges, when at least [`MIN_SHARED`] of
//! its length is on edges the keyframe drew (and it is at least [`MIN_PRIOR_PX`] long); the prior
//! zhat of an in-between frame interpolates its two keyframes' by frame distance (one keyframe
//! alone gives its own). Then T(z) = sum over variables with a prior of (z_i - zhat_i)^2,
//! weighted by `temporal_weight`.

use regionink_core::{Lines, PlanarMap, Priorities, PriorityIndex, StageError};
pub use regionink_planar::correspond::{
    EdgeKey, MIN_PRIOR_PX, MIN_SHARED, PIECE_PX, Piece, REACH_PX, curve_pieces, decided, interpolate, keyframe_prior,
};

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

/// What a keyframe drew, segment by segment of its curves (in curve order, then segment order):
/// each segment's pieces on `lines` and 1 where `threshold` at `tau` draws it, 0 where not
/// ([`regionink_planar::threshold::drawn_segments`]: [`kept_at_keyframe`]'s curves, less the runs
/// trimmed off kept lines, plus the kept parts of deleted ones).
pub fn drawn_at_keyframe(
    map: &PlanarMap,
    lines: &Lines,
    priorities: &Priorities,
    tau: f32,
) -> Result<(Vec<Vec<Piece>>, Vec<f32>), StageError> {
    let drawn = regionink_planar::threshold::drawn_segments(map, priorities, tau)?;
    let grid = regionink_planar::correspond::SegmentGrid::new(lines);
    let pieces: Vec<Vec<Piece>> =
        map.curves.iter().flat_map(|c| regionink_planar::correspond::segment_pieces(&grid, &map.vertices, c)).collect();
    let decided: Vec<f32> = drawn.into_iter().flatten().map(|d| if d { 1.0 } else { 0.0 }).collect();
    Ok((pieces, decided))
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
    use glam::DVec2;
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
            part_prior: Vec::new(),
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
