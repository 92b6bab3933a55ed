//! Helpers shared by the integration tests: the pipeline from a scene to lines, where the real
//! models are, summaries of `Lines` for snapshots, and the invariants every output must hold.
#![allow(dead_code)]

use std::path::Path;

use glam::{DVec3, Vec3};
use regionink_core::{Buffers, Camera, Context, LineKind, Lines, MeshObject, Scene};
use regionink_lines::extract::Checker;
use regionink_lines::{ExtractLinesParams, extract};
use regionink_scene::camera::{CameraParams, orbit};
use serde_json::{Value, json};

pub fn ctx() -> Context {
    Context::detached("test", Path::new("."))
}

#[allow(unused_imports)]
pub use regionink_scene::reference::{REFERENCE_MODELS as MODELS, models_dir};

/// The orbit camera of SPEC 1 at the Freestyle references' view, of a given image size.
pub fn orbit_camera(scene: &Scene, azimuth: f64, elevation: f64, width: u32, height: u32) -> Camera {
    orbit(scene, &CameraParams { azimuth, elevation, width, height, ..Default::default() }).expect("orbit camera")
}

pub fn buffers(scene: &Scene, camera: &Camera) -> Buffers {
    regionink_scene::rasterize_scene(&ctx(), scene, camera, 2.0).expect("render")
}

/// Buffers and lines of `scene` from `camera` with `params`, and the invariants checked.
pub fn lines_with(scene: &Scene, camera: &Camera, params: &ExtractLinesParams) -> (Buffers, Lines) {
    let b = buffers(scene, camera);
    let lines = extract(&ctx(), scene, camera, &b, params).expect("extract");
    check_invariants(scene, camera, &b, &lines, params);
    (b, lines)
}

pub fn lines(scene: &Scene, camera: &Camera) -> Lines {
    lines_with(scene, camera, &ExtractLinesParams::default()).1
}

/// What every output must satisfy: inside the frame; each vertex on a feature edge of its
/// polyline's kind and object (so chaining never mixed kinds or objects); every vertex (a
/// visible sample or a refined split point) passes the depth test on its edge's own side;
/// polylines at least `min_length` long with at least two vertices.
pub fn check_invariants(scene: &Scene, camera: &Camera, b: &Buffers, lines: &Lines, p: &ExtractLinesParams) {
    assert_eq!((lines.width, lines.height), (camera.width, camera.height));
    let checker = Checker::new(scene, camera, b, p).expect("checker");
    let (w, h) = (f64::from(camera.width), f64::from(camera.height));
    for (i, pl) in lines.polylines.iter().enumerate() {
        assert!(pl.vertices.len() >= 2, "polyline {i} has {} vertices", pl.vertices.len());
        assert!(pl.length_px() >= p.min_length, "polyline {i} is {} px", pl.length_px());
        for v in &pl.vertices {
            assert!(
                v.pos.x >= -1e-9 && v.pos.x <= w + 1e-9 && v.pos.y >= -1e-9 && v.pos.y <= h + 1e-9,
                "polyline {i} leaves the frame: {:?}",
                v.pos
            );
            assert_eq!(v.object, pl.object, "polyline {i}: vertex of another object");
            assert!(v.edge.a < v.edge.b);
            assert_eq!(
                checker.kind(v.object, v.edge),
                Some(pl.kind),
                "polyline {i}: vertex edge {:?} is not a {:?}",
                v.edge,
                pl.kind
            );
            assert!(
                checker.visible(v.object, v.edge, v.pos, v.point.as_dvec3()),
                "polyline {i} ({:?}, object {}): vertex {:?} fails the depth test",
                pl.kind,
                pl.object,
                v.pos
            );
            assert!(v.depth.is_finite());
        }
    }
}

/// Counts per kind, total length, bounds, closed loops and a 48 x 27 ASCII raster (`.` empty,
/// `c`/`b`/`k` a cell crossed by a contour/boundary/crease, `#` by several kinds).
pub fn summary(lines: &Lines) -> Value {
    let (mut lo, mut hi) = (glam::DVec2::splat(f64::INFINITY), glam::DVec2::splat(f64::NEG_INFINITY));
    for v in lines.polylines.iter().flat_map(|p| &p.vertices) {
        lo = lo.min(v.pos);
        hi = hi.max(v.pos);
    }
    let (gw, gh) = (48usize, 27usize);
    let mut grid = vec![vec![0u8; gw]; gh];
    for p in &lines.polylines {
        let bit = match p.kind {
            LineKind::Contour => 1,
            LineKind::Boundary => 2,
            LineKind::Crease => 4,
            // Snapshot scenes have no materials.
            LineKind::MaterialBoundary | LineKind::ColourBoundary => 8,
        };
        let n = p.vertices.len();
        let segs = if p.closed { n } else { n - 1 };
        for k in 0..segs {
            let (a, c) = (p.vertices[k].pos, p.vertices[(k + 1) % n].pos);
            let steps = ((a.distance(c) / 4.0).ceil() as usize).max(1);
            for s in 0..=steps {
                let q = a + (c - a) * (s as f64 / steps as f64);
                let gx = ((q.x / f64::from(lines.width) * gw as f64) as usize).min(gw - 1);
                let gy = ((q.y / f64::from(lines.height) * gh as f64) as usize).min(gh - 1);
                grid[gy][gx] |= bit;
            }
        }
    }
    let raster: Vec<String> = grid
        .iter()
        .map(|row| {
            row.iter()
                .map(|&c| match c {
                    0 => '.',
                    1 => 'c',
                    2 => 'b',
                    4 => 'k',
                    _ => '#',
                })
                .collect()
        })
        .collect();
    let r1 = |x: f64| if x.is_finite() { (x * 10.0).round() / 10.0 } else { 0.0 };
    json!({
        "polylines": lines.polylines.len(),
        "contour": lines.count(LineKind::Contour),
        "boundary": lines.count(LineKind::Boundary),
        "crease": lines.count(LineKind::Crease),
        "closed": lines.polylines.iter().filter(|p| p.closed).count(),
        "length_px": lines.length_px().round(),
        "bounds": [r1(lo.x), r1(lo.y), r1(hi.x), r1(hi.y)],
        "raster": raster,
    })
}

/// Total length of the lines of one kind.
pub fn length_of(lines: &Lines, kind: LineKind) -> f64 {
    lines.polylines.iter().filter(|p| p.kind == kind).map(|p| p.length_px()).sum()
}

pub fn object(name: &str, positions: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> MeshObject {
    MeshObject { name: name.into(), positions, triangles, rest: Vec::new(), ..Default::default() }
}

pub fn scene(objects: Vec<MeshObject>) -> Scene {
    Scene { objects, cameras: vec![], ..Default::default() }
}

/// A unit cube centred at `c`, 8 shared vertices, outward counter-clockwise triangles.
pub fn cube(c: Vec3, half: f32) -> MeshObject {
    let p: Vec<Vec3> = (0..8)
        .map(|i| {
            c + half
                * Vec3::new(
                    if i & 1 == 0 { -1.0 } else { 1.0 },
                    if i & 2 == 0 { -1.0 } else { 1.0 },
                    if i & 4 == 0 { -1.0 } else { 1.0 },
                )
        })
        .collect();
    let quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
    let mut t = Vec::new();
    for q in quads {
        t.push([q[0], q[1], q[2]]);
        t.push([q[0], q[2], q[3]]);
    }
    object("cube", p, t)
}

/// A look-at camera.
pub fn look_at(eye: [f64; 3], target: [f64; 3], width: u32, height: u32) -> Camera {
    Camera::look_at(DVec3::from(eye), DVec3::from(target), DVec3::Y, 40.0, width, height).expect("camera")
}
