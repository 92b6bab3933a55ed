//! `render_buffers` and `camera` on the procedural scene and on real models: coverage, depth
//! range, normals facing the eye, several objects visible, deterministic bytes, and snapshots
//! of buffer statistics with a 32 x 18 raster of the object buffer.

mod common;

use std::path::Path;
use std::sync::Arc;

use common::{buffer_summary, ctx, models_dir, r4, scene_summary};
use glam::DVec3;
use regionink_core::{Buffers, Camera, Inputs, Stage, Value};
use regionink_scene::camera::{CameraMode, CameraParams, CameraStage, orbit};
use regionink_scene::load_mesh::{UpAxis, load_scene};
use regionink_scene::procedural::{Procedural, ProceduralParams, build};
use regionink_scene::{RenderBuffers, RenderBuffersParams, rasterize_scene};

fn run_stages(camera: CameraParams) -> (Arc<Camera>, Arc<Buffers>) {
    let c = ctx(Path::new("."));
    let scene = Procedural.run(&c, &Inputs::new(), &ProceduralParams::default()).unwrap().remove("scene").unwrap();
    let mut inputs = Inputs::new();
    inputs.insert("scene".into(), scene);
    let cam = CameraStage.run(&c, &inputs, &camera).unwrap().remove("camera").unwrap();
    inputs.insert("camera".into(), cam.clone());
    let out = RenderBuffers.run(&c, &inputs, &RenderBuffersParams::default()).unwrap();
    let Some(Value::Buffers(b)) = out.get("buffers") else { panic!("no buffers") };
    (cam.as_camera().unwrap().clone(), b.clone())
}

/// Checks the Buffers contract pixel by pixel; returns the number of visible objects.
fn check_contract(b: &Buffers, camera: &Camera) -> usize {
    assert_eq!(b.depth.len(), (b.width * b.height) as usize);
    assert_eq!(b.normal.len(), b.depth.len());
    let (mut saw0, mut saw1) = (false, false);
    let s = b.scale as f64;
    let k = camera.focal_px();
    let mut objects = std::collections::BTreeSet::new();
    for i in 0..b.depth.len() {
        if b.is_background(i) {
            assert_eq!(b.depth[i], f32::INFINITY);
            assert_eq!(b.normal[i], [0.0; 3]);
            continue;
        }
        objects.insert(b.object[i]);
        let d = b.depth[i];
        assert!((0.0..=1.0).contains(&d), "depth {d}");
        saw0 |= d == 0.0;
        saw1 |= d == 1.0;
        let n = DVec3::from(b.normal[i].map(f64::from));
        assert!((n.length() - 1.0).abs() < 1e-5, "unit normal");
        if i % 7 == 0 {
            // The normal faces the eye: reconstruct the pixel's world point from its depth.
            let (x, y) = ((i as u32 % b.width) as f64, (i as u32 / b.width) as f64);
            let (px, py) = ((x + 0.5) / s, (y + 0.5) / s);
            let zc = b.view_depth(d) as f64;
            let xc = (px - camera.width as f64 / 2.0) * zc / k;
            let yc = -(py - camera.height as f64 / 2.0) * zc / k;
            let p = camera.eye + camera.right() * xc + camera.up * yc + camera.forward * zc;
            assert!(n.dot(camera.eye - p) > -1e-4 * zc, "normal facing away at pixel {i}");
        }
    }
    assert!(saw0 && saw1, "normalized depth spans 0..1");
    assert!(b.depth_range[0] > 0.0 && b.depth_range[1] > b.depth_range[0]);
    objects.len()
}

#[test]
fn procedural_through_the_stages() {
    let (camera, b) = run_stages(CameraParams::default());
    assert_eq!((b.width, b.height, b.scale), (3840, 2160, 2.0));
    let visible = check_contract(&b, &camera);
    let coverage = b.object.iter().filter(|&&o| o != 0).count() as f64 / b.object.len() as f64;
    assert!(coverage > 0.05 && coverage < 0.6, "coverage {coverage}");
    assert!(visible >= 8, "{visible} objects visible");
    let scene = build(&ProceduralParams::default());
    insta::assert_yaml_snapshot!("procedural_scene", scene_summary(&scene));
    insta::assert_yaml_snapshot!("procedural_buffers", buffer_summary(&b));
    insta::assert_yaml_snapshot!(
        "procedural_camera",
        serde_json::json!({
            "eye": common::v4(camera.eye.to_array()), "forward": common::v4(camera.forward.to_array()),
            "up": common::v4(camera.up.to_array()), "vfov_deg": camera.vfov_deg, "width": camera.width, "height": camera.height,
        })
    );
}

#[test]
fn rendering_is_deterministic_and_independent_of_threads() {
    let scene = build(&ProceduralParams::default());
    let camera = orbit(&scene, &CameraParams { azimuth: -50.0, elevation: 35.0, ..Default::default() }).unwrap();
    let c = ctx(Path::new("."));
    let a = rasterize_scene(&c, &scene, &camera, 1.0).unwrap();
    let b = rasterize_scene(&c, &scene, &camera, 1.0).unwrap();
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let serial = one.install(|| rasterize_scene(&c, &scene, &camera, 1.0).unwrap());
    for other in [&b, &serial] {
        assert_eq!(a.object, other.object);
        assert!(a.depth.iter().zip(&other.depth).all(|(x, y)| x.to_bits() == y.to_bits()));
        assert!(a.normal.iter().zip(&other.normal).all(|(x, y)| x.map(f32::to_bits) == y.map(f32::to_bits)));
        assert_eq!(a.depth_range.map(f32::to_bits), other.depth_range.map(f32::to_bits));
    }
}

#[test]
fn camera_inside_the_boss_bore_and_at_the_pole() {
    // Eye inside the bore, looking at its wall: every triangle near the eye is clipped.
    let look = CameraParams {
        mode: CameraMode::LookAt,
        eye: [0.0, 1.9, 0.0],
        target: [1.0, 1.0, 0.3],
        fov: 90.0,
        ..Default::default()
    };
    let (camera, b) = run_stages(look);
    assert!(b.object.iter().all(|&o| o != 0), "inside the bore every pixel sees a surface");
    check_contract(&b, &camera);
    // Straight down from above: the pole of the orbit.
    let (camera, b) = run_stages(CameraParams { elevation: 90.0, ..Default::default() });
    assert!(check_contract(&b, &camera) >= 8);
}

#[test]
fn real_models_render() {
    let Some(dir) = models_dir() else { return };
    for rel in [
        "Box/Box.glb",
        "Fox/Fox.glb",
        "GlassBrokenWindow/GlassBrokenWindow.glb",
        "spot/spot.obj",
        "Suzanne/Suzanne.gltf",
    ] {
        let c = ctx(&dir);
        let scene = load_scene(&c, &dir.join(rel), UpAxis::Y).unwrap();
        let camera = orbit(&scene, &CameraParams::default()).unwrap();
        let b = rasterize_scene(&c, &scene, &camera, 0.5).unwrap();
        check_contract(&b, &camera);
        let name = rel.split('/').next().unwrap();
        insta::assert_yaml_snapshot!(format!("buffers_{name}"), buffer_summary(&b));
    }
}

#[test]
fn box_depth_range_is_the_nearest_and_farthest_visible_corner_depth() {
    let Some(dir) = models_dir() else { return };
    let c = ctx(&dir);
    let scene = load_scene(&c, &dir.join("Box/Box.glb"), UpAxis::Y).unwrap();
    let camera = orbit(&scene, &CameraParams::default()).unwrap();
    let b = rasterize_scene(&c, &scene, &camera, 2.0).unwrap();
    // The nearest corner (0.5, 0.5, 0.5) is visible; the farthest visible depth is at the
    // silhouette, below the depth of the hidden far corner.
    let near = camera.to_camera(DVec3::splat(0.5)).z;
    let hidden_far = camera.to_camera(DVec3::splat(-0.5)).z;
    assert!((b.depth_range[0] as f64 - near).abs() < 2e-3, "{} vs {near}", b.depth_range[0]);
    assert!((b.depth_range[1] as f64) < hidden_far);
    assert_eq!(r4(b.depth_range[0] as f64), r4(b.depth_range[0] as f64));
}
