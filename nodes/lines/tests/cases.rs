//! Specific scenes with known answers: a cube, an open quad, duplicate vertices, a non-manifold
//! edge, a camera inside a mesh, an edge-on plane, degenerate input, determinism.

mod common;

use common::*;
use glam::Vec3;
use regionink_core::LineKind;
use regionink_lines::ExtractLinesParams;

#[test]
fn cube_has_creases_where_faces_meet_and_a_contour_on_its_silhouette() {
    // Seen from a corner direction: three faces visible, 9 visible edges: the 6 silhouette
    // edges are contours (a front and a back face meet there), the 3 edges between visible faces
    // are creases. The back three edges are hidden.
    let s = scene(vec![cube(Vec3::ZERO, 1.0)]);
    let cam = look_at([4.0, 3.5, 5.0], [0.0, 0.0, 0.0], 640, 480);
    let l = lines(&s, &cam);
    let edges_of = |kind: LineKind| -> std::collections::BTreeSet<_> {
        l.polylines.iter().filter(|p| p.kind == kind).flat_map(|p| p.vertices.iter().map(|v| v.edge)).collect()
    };
    let (crease_edges, contour_edges) = (edges_of(LineKind::Crease), edges_of(LineKind::Contour));
    assert_eq!(crease_edges.len(), 3, "{crease_edges:?}");
    assert_eq!(contour_edges.len(), 6, "{contour_edges:?}");
    // Creases all meet at the corner nearest the eye, vertex 7 = (+,+,+).
    assert!(crease_edges.iter().all(|e| e.b == 7), "{crease_edges:?}");
    // The 6 contour edges chain into one closed hexagon.
    let contours: Vec<_> = l.polylines.iter().filter(|p| p.kind == LineKind::Contour).collect();
    assert_eq!(contours.len(), 1);
    assert!(contours[0].closed && contours[0].vertices.len() == 6);
    assert_eq!(l.count(LineKind::Boundary), 0);
    // No diagonal of a face is ever a line (coplanar triangles).
    for e in crease_edges.iter().chain(&contour_edges) {
        assert_eq!((e.a ^ e.b).count_ones(), 1, "edge {e:?} is a face diagonal");
    }
}

#[test]
fn open_quad_has_boundaries_only() {
    let q = object(
        "quad",
        vec![
            Vec3::new(-1.0, -1.0, 0.0),
            Vec3::new(1.0, -1.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(-1.0, 1.0, 0.0),
        ],
        vec![[0, 1, 2], [0, 2, 3]],
    );
    let s = scene(vec![q]);
    for eye in [[0.5, 0.8, 4.0], [0.5, 0.8, -4.0]] {
        // Front and back: a sheet's boundary is visible from both sides.
        let l = lines(&s, &look_at(eye, [0.0, 0.0, 0.0], 320, 240));
        assert_eq!(l.polylines.len(), 1, "{eye:?}: {l:?}");
        let p = &l.polylines[0];
        assert_eq!(p.kind, LineKind::Boundary);
        assert!(p.closed && p.vertices.len() == 4);
    }
}

#[test]
fn duplicate_vertices_are_welded_so_seams_are_not_boundaries() {
    // The cube with every face owning its own 4 vertices (as glTF stores it), and a tiny jitter.
    let c = cube(Vec3::ZERO, 1.0);
    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    for (k, t) in c.triangles.iter().enumerate() {
        let base = positions.len() as u32;
        for &i in t {
            let jitter = if k % 2 == 0 { 1e-7 } else { 0.0 };
            positions.push(c.positions[i as usize] + Vec3::splat(jitter));
        }
        triangles.push([base, base + 1, base + 2]);
    }
    let split = scene(vec![object("split", positions, triangles)]);
    let cam = look_at([4.0, 3.5, 5.0], [0.0, 0.0, 0.0], 640, 480);
    let l = lines(&split, &cam);
    assert_eq!(l.count(LineKind::Boundary), 0, "seams became boundaries: {l:?}");
    assert_eq!(l.count(LineKind::Contour), 1);
    assert_eq!(l.count(LineKind::Crease), 3);
    let welded = lines(&scene(vec![cube(Vec3::ZERO, 1.0)]), &cam);
    assert!((l.length_px() - welded.length_px()).abs() < 1.0, "{} vs {}", l.length_px(), welded.length_px());
    // With welding off, every face edge is a boundary.
    let p = ExtractLinesParams { weld_tolerance: 0.0, ..Default::default() };
    let (_, unwelded) = lines_with(&split, &cam, &p);
    assert!(unwelded.count(LineKind::Boundary) > 0);
}

#[test]
fn non_manifold_edge_is_drawn_once_as_a_crease() {
    // Three fins sharing the edge x = 0..2 on the y = 0 axis, plus a dangling degenerate triangle.
    let p = vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(2.0, 0.0, 0.0),
        Vec3::new(1.0, 1.0, 0.0),
        Vec3::new(1.0, -1.0, 0.3),
        Vec3::new(1.0, 0.2, 1.0),
        Vec3::new(3.0, 0.0, 0.0),
    ];
    let s = scene(vec![object("fins", p, vec![[0, 1, 2], [1, 0, 3], [0, 1, 4], [1, 5, 0]])]);
    let cam = look_at([1.0, 0.6, 5.0], [1.0, 0.0, 0.0], 400, 300);
    let l = lines(&s, &cam);
    let hub: Vec<_> =
        l.polylines.iter().filter(|p| p.vertices.iter().any(|v| (v.edge.a, v.edge.b) == (0, 1))).collect();
    assert_eq!(hub.len(), 1, "{l:?}");
    assert_eq!(hub[0].kind, LineKind::Crease);
    assert!(hub[0].length_px() > 50.0);
}

#[test]
fn camera_inside_a_mesh_sees_its_inside_without_panicking() {
    let s = scene(vec![cube(Vec3::ZERO, 1.0)]);
    // The eye at the centre: every triangle is back-facing; the far walls' creases are visible
    // from inside; edges cross the image frame and get clipped.
    let cam = look_at([0.0, 0.0, 0.0], [1.0, 0.8, -1.0], 320, 240);
    let l = lines(&s, &cam);
    assert!(l.count(LineKind::Crease) > 0, "{l:?}");
    assert_eq!(l.count(LineKind::Contour), 0);
    // Right on a face and looking along it, and almost touching a corner.
    for (eye, target) in [
        ([0.0, 0.0, 1.0], [0.0, 0.0, -3.0]),
        ([0.999, 0.999, 1.001], [0.0, 0.0, 0.0]),
        ([1.0, 1.0, 1.0], [-1.0, -1.0, -1.0]),
    ] {
        let _ = lines(&s, &look_at(eye, target, 160, 120));
    }
}

#[test]
fn edge_on_plane_is_a_line_of_boundaries() {
    // A square in the plane y = 0 seen from exactly within that plane.
    let q = object(
        "quad",
        vec![
            Vec3::new(-1.0, 0.0, -1.0),
            Vec3::new(1.0, 0.0, -1.0),
            Vec3::new(1.0, 0.0, 1.0),
            Vec3::new(-1.0, 0.0, 1.0),
        ],
        vec![[0, 2, 1], [0, 3, 2]],
    );
    let s = scene(vec![q]);
    let cam = look_at([0.7, 0.0, 5.0], [0.0, 0.0, 0.0], 320, 240);
    let l = lines(&s, &cam);
    assert!(l.count(LineKind::Contour) == 0 && l.count(LineKind::Crease) == 0, "{l:?}");
    for p in &l.polylines {
        assert_eq!(p.kind, LineKind::Boundary);
        assert!(p.vertices.iter().all(|v| (v.pos.y - 120.0).abs() < 1e-6), "the plane projects to the horizon row");
    }
    assert!(l.length_px() > 10.0);
}

#[test]
fn occluded_lines_are_hidden_and_a_thin_plate_hides_what_is_behind_it() {
    // A cube behind a thin plate (thickness 1e-2 of the scene): nothing of the cube shows.
    let plate = {
        let mut c = cube(Vec3::new(0.0, 0.0, 2.0), 1.0);
        for p in &mut c.positions {
            p.x *= 2.5;
            p.y *= 2.5;
            p.z = 2.0 + (p.z - 2.0) * 0.01;
        }
        c.name = "plate".into();
        c
    };
    let s = scene(vec![cube(Vec3::ZERO, 1.0), plate]);
    let cam = look_at([0.3, 0.2, 8.0], [0.0, 0.0, 0.0], 320, 240);
    let l = lines(&s, &cam);
    assert!(l.polylines.iter().all(|p| p.object == 1), "the cube shows through: {l:?}");
    // The plate's back edges are hidden by its front face though they are only 0.02 behind it.
    let front_z = 2.0 + 0.01;
    for p in &l.polylines {
        for v in &p.vertices {
            assert!((v.point.z - front_z).abs() < 1e-3 || p.kind == LineKind::Contour, "{p:?}");
        }
    }
}

#[test]
fn kinds_switch_off_and_the_crease_angle_is_a_parameter() {
    let s = scene(vec![cube(Vec3::ZERO, 1.0)]);
    let cam = look_at([4.0, 3.5, 5.0], [0.0, 0.0, 0.0], 640, 480);
    let only_contours = ExtractLinesParams { creases: false, boundaries: false, ..Default::default() };
    let (_, l) = lines_with(&s, &cam, &only_contours);
    assert!(l.polylines.iter().all(|p| p.kind == LineKind::Contour) && !l.polylines.is_empty());
    // A 100 degree threshold: the cube's 90 degree edges are no creases.
    let blunt = ExtractLinesParams { crease_angle: 100.0, ..Default::default() };
    let (_, l) = lines_with(&s, &cam, &blunt);
    assert_eq!(l.count(LineKind::Crease), 0);
}

#[test]
fn garbage_and_empty_input_never_panic() {
    let cam = look_at([0.0, 0.0, 5.0], [0.0, 0.0, 0.0], 64, 48);
    let bad = object(
        "bad",
        vec![
            Vec3::new(f32::NAN, 0.0, 0.0),
            Vec3::splat(f32::INFINITY),
            Vec3::ZERO,
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ],
        vec![[0, 1, 2], [2, 3, 9], [2, 2, 2], [2, 3, 4], [2, 3, 5], [2, 3, 5], [5, 3, 2]],
    );
    let s = scene(vec![bad, object("empty", vec![], vec![])]);
    let b = buffers(&s, &cam);
    let l = regionink_lines::extract(&ctx(), &s, &cam, &b, &ExtractLinesParams::default()).unwrap();
    assert!(l.polylines.iter().all(|p| p.vertices.iter().all(|v| v.pos.is_finite())));
    // Nothing at all.
    let empty = scene(vec![]);
    let b = buffers(&scene(vec![cube(Vec3::ZERO, 1.0)]), &cam);
    assert!(
        regionink_lines::extract(&ctx(), &empty, &cam, &b, &ExtractLinesParams::default())
            .unwrap()
            .polylines
            .is_empty()
    );
    // Buffers of another camera are refused, not misread.
    let other = look_at([0.0, 0.0, 5.0], [0.0, 0.0, 0.0], 32, 48);
    assert!(regionink_lines::extract(&ctx(), &empty, &other, &b, &ExtractLinesParams::default()).is_err());
    // Nothing visible: the cube is behind the camera.
    let s = scene(vec![cube(Vec3::ZERO, 1.0)]);
    let away = look_at([0.0, 0.0, 5.0], [0.0, 0.0, 10.0], 64, 48);
    let (_, l) = lines_with(&s, &away, &ExtractLinesParams::default());
    assert!(l.polylines.is_empty());
}

/// The bytes of `v` as JSON (f64s printed exactly, so equal bytes mean bitwise-equal numbers,
/// signed zeros included).
fn json_bytes<T: serde::Serialize>(v: &T) -> Vec<u8> {
    serde_json::to_vec(v).expect("serializable")
}

/// Several objects (topology runs per object in parallel) and more feature edges than one
/// chunk of the visibility step: 1 and 3 threads give the same bytes.
#[test]
fn output_does_not_depend_on_the_thread_count() {
    let p = regionink_scene::ProceduralParams { detail: 4, ..Default::default() };
    let s = regionink_scene::procedural::build(&p);
    assert!(s.objects.len() >= 3, "{} objects", s.objects.len());
    let cam = orbit_camera(&s, 30.0, 20.0, 960, 540);
    let b = buffers(&s, &cam);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            regionink_lines::extract_with_stats(&ctx(), &s, &cam, &b, &ExtractLinesParams::default()).unwrap()
        })
    };
    let (one, stats) = run(1);
    assert!(!one.polylines.is_empty());
    assert!(stats.candidates.iter().sum::<usize>() > 2 * 2048, "{stats:?}");
    let (three, stats3) = run(3);
    assert_eq!(stats, stats3);
    assert_eq!(one, three);
    assert!(json_bytes(&one) == json_bytes(&three), "the same values, but not bit for bit");
}

/// Surface patches are the rest pose's: a hinge of two triangles, flat at rest and folded by
/// 90 degrees in the pose an animation gave it (a crease in that pose, drawn as one), is one
/// patch; folded at rest as well, two.
#[test]
fn surface_patches_follow_the_rest_pose_not_the_animated_one() {
    let folded = vec![Vec3::ZERO, Vec3::X, Vec3::new(0.0, 1.0, 0.0), Vec3::new(1.0, 0.0, 1.0)];
    let flat = vec![Vec3::ZERO, Vec3::X, Vec3::new(0.0, 1.0, 0.0), Vec3::new(1.0, -1.0, 0.0)];
    let hinge = vec![[0, 1, 2], [1, 0, 3]];
    let cam = look_at([2.0, 1.5, 4.0], [0.5, 0.2, 0.3], 320, 240);
    let animated = regionink_core::MeshObject { rest: flat, ..object("hinge", folded.clone(), hinge.clone()) };
    let l = lines(&scene(vec![animated]), &cam);
    assert!(l.count(LineKind::Crease) > 0, "the pose is folded: its crease is drawn");
    assert_eq!(l.patches, vec![0, 0], "one patch, as at rest");
    let still = lines(&scene(vec![object("hinge", folded, hinge)]), &cam);
    assert_eq!(still.patches, vec![0, 1]);
}
