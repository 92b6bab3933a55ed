//! The real test models of `shared/models`: triangle and vertex counts and world-space bounds
//! against the README table, cameras, and the orbit camera against Freestyle's camera.json.

mod common;

use common::{ctx, freestyle_dir, models_dir, scene_summary};
use glam::DVec3;
use regionink_core::Scene;
use regionink_scene::camera::{CameraParams, orbit};
use regionink_scene::load_mesh::{UpAxis, load_scene};

/// README table: file, triangles, stored vertices, bounds min, bounds max (4 decimals).
/// File, triangles, stored vertices, bounds min, bounds max.
type Row = (&'static str, usize, usize, [f64; 3], [f64; 3]);

const TABLE: [Row; 10] = [
    ("spot/spot.obj", 5856, 2930, [-0.4716, -0.7368, -0.6689], [0.4716, 0.9536, 1.049]),
    ("scorpion/scorpion_low_resolution.obj", 12626, 6315, [-3.3147, 0.0607, -3.824], [3.2987, 6.5053, 3.964]),
    ("plane_holes/plane_holes.obj", 16747, 8519, [-7.7104, -6.6392, 0.002], [6.9764, 6.6468, 4.3692]),
    ("Box/Box.glb", 12, 24, [-0.5, -0.5, -0.5], [0.5, 0.5, 0.5]),
    ("Cameras/Cameras.gltf", 2, 4, [0.0, 0.0, -0.7076], [1.0, 0.7066, 0.0]),
    ("Duck/Duck.glb", 4212, 2399, [-0.693, 0.0993, -0.6133], [0.9618, 1.6397, 0.5393]),
    ("Fox/Fox.glb", 576, 1728, [-12.5927, -0.1217, -88.095], [12.5927, 78.9072, 66.6249]),
    ("GlassBrokenWindow/GlassBrokenWindow.glb", 987, 984, [-0.2521, 0.0002, -0.0184], [0.2559, 0.5166, 0.0197]),
    ("GlassVaseFlowers/GlassVaseFlowers.glb", 14036, 8550, [-0.0535, 0.0, -0.0683], [0.1638, 0.2032, 0.0742]),
    ("Suzanne/Suzanne.gltf", 3936, 11808, [-1.3369, -0.9746, -0.8008], [1.3369, 0.9502, 0.8257]),
];

fn load(rel: &str) -> Option<Scene> {
    let dir = models_dir()?;
    let path = dir.join(rel);
    let c = ctx(&dir);
    let scene = load_scene(&c, &path, UpAxis::Y).unwrap_or_else(|e| panic!("{rel}: {}", e.message));
    assert!(c.records().warnings.is_empty(), "{rel}: unexpected warnings {:?}", c.records().warnings);
    assert!(c.records().reads.iter().any(|r| r.path == path), "{rel}: the read is recorded");
    Some(scene)
}

#[test]
fn every_model_matches_the_readme_table() {
    for (rel, tris, verts, lo, hi) in TABLE {
        let Some(scene) = load(rel) else { return };
        assert_eq!(scene.triangle_count(), tris, "{rel}: triangles");
        assert_eq!(scene.vertex_count(), verts, "{rel}: stored vertices");
        let (blo, bhi) = scene.bounds().unwrap();
        for k in 0..3 {
            for (got, want) in [(blo[k] as f64, lo[k]), (bhi[k] as f64, hi[k])] {
                assert!((got - want).abs() <= 5.1e-5 + 1e-6 * want.abs(), "{rel}: bound {k}: {got} vs README {want}");
            }
        }
        insta::assert_yaml_snapshot!(format!("model_{}", rel.split('/').next().unwrap()), scene_summary(&scene));
    }
}

#[test]
fn external_buffers_are_recorded_dependencies() {
    let Some(dir) = models_dir() else { return };
    let c = ctx(&dir);
    load_scene(&c, &dir.join("Suzanne/Suzanne.gltf"), UpAxis::Y).unwrap();
    let reads: Vec<String> =
        c.records().reads.iter().map(|r| r.path.file_name().unwrap().to_string_lossy().into_owned()).collect();
    // The .bin and the base colour texture are read through the context; the metallic-roughness
    // texture, which nothing draws, is never read.
    assert_eq!(reads, ["Suzanne.gltf", "Suzanne.bin", "Suzanne_BaseColor.png"]);
}

#[test]
fn file_cameras_are_in_world_space() {
    let Some(cams) = load("Cameras/Cameras.gltf") else { return };
    assert_eq!(cams.cameras.len(), 2);
    assert!((cams.cameras[0].yfov_deg.unwrap() - 0.7f64.to_degrees()).abs() < 1e-4);
    assert_eq!(cams.cameras[1].yfov_deg, None, "the second camera is orthographic");
    let duck = load("Duck/Duck.glb").unwrap();
    assert_eq!(duck.cameras.len(), 1);
    let c = &duck.cameras[0];
    assert!((c.yfov_deg.unwrap().to_radians() - 0.66).abs() < 0.005, "{:?}", c.yfov_deg);
    assert!(
        (c.forward.length() - 1.0).abs() < 1e-9
            && (c.up.length() - 1.0).abs() < 1e-9
            && c.up.dot(c.forward).abs() < 1e-9
    );
    // The Duck's camera looks at the duck (through the root node's matrix).
    let (lo, hi) = duck.bounds().unwrap();
    let centre = (lo.as_dvec3() + hi.as_dvec3()) / 2.0;
    assert!((centre - c.eye).normalize().dot(c.forward) > 0.9, "{c:?}");
}

fn json_vec(v: &serde_json::Value) -> DVec3 {
    DVec3::new(v[0].as_f64().unwrap(), v[1].as_f64().unwrap(), v[2].as_f64().unwrap())
}

/// Orbit az 30, el 20, fov 40, margin 1.05 against Freestyle's `file_frame` camera of each model.
#[test]
fn orbit_matches_freestyle_camera_json() {
    let (Some(_), Some(fs)) = (models_dir(), freestyle_dir()) else { return };
    let pairs = regionink_scene::reference::REFERENCE_MODELS;
    for (name, rel) in pairs {
        let text = std::fs::read_to_string(fs.join(name).join("camera.json")).unwrap();
        let json: serde_json::Value = serde_json::from_str(&text).unwrap();
        let scene = load(rel).unwrap();
        let cam = orbit(&scene, &CameraParams::default()).unwrap();
        let ff = &json["file_frame"];
        let (eye, target) = (json_vec(&ff["eye"]), json_vec(&ff["target"]));
        let distance = json["distance"].as_f64().unwrap();
        let tol = 2e-6 * distance;
        assert!((cam.eye - eye).length() < tol, "{name}: eye {} vs {eye}", cam.eye);
        assert!(((eye - target).length() - distance).abs() < tol);
        assert!((cam.forward - (target - eye).normalize()).length() < 1e-6, "{name}: forward");
        assert!((cam.up.y) > 0.0 && (cam.hfov_deg() - json["hfov_deg"].as_f64().unwrap()).abs() < 1e-9);
        assert_eq!((cam.width, cam.height), (1920, 1080));
    }
}

/// The Box case written out: the numbers of `freestyle/Box/camera.json`.
#[test]
fn box_orbit_eye_is_the_camera_json_eye() {
    let Some(scene) = load("Box/Box.glb") else { return };
    let cam =
        orbit(&scene, &CameraParams { azimuth: 30.0, elevation: 20.0, fov: 40.0, margin: 1.05, ..Default::default() })
            .unwrap();
    let want = DVec3::new(1.2491774559020996, 0.9093268513679504, 2.1636388301849365);
    assert!((cam.eye - want).length() < 1e-6, "{} vs {want}", cam.eye);
    let (lo, hi) = scene.bounds().unwrap();
    assert!(((hi.as_dvec3() - lo.as_dvec3()).length() / 2.0 - 0.8660255414354585).abs() < 1e-6);
}
