//! Animated glTF scenes through `load_mesh`'s `animation`: small files written here (JSON with
//! a base64 `data:` buffer) whose poses are checked against what the glTF 2.0 spec says they
//! are (linear, step and cubic-spline keyframes, slerped rotations, a two-joint skin, morph
//! targets, an animated camera), the parameter's contract (`reads_time`, the unknown-animation
//! error, the same bytes for the same time, times outside the keyframes), malformed animation
//! data (errors naming the file and accessor, never a panic), and the real Fox walking.

mod common;

use std::path::{Path, PathBuf};

use glam::{DVec3, Vec3};
use regionink_core::{Context, FrameTime, Scene, Stage, StageError, Value};
use regionink_scene::load_mesh::{
    AfterEnd, AnimationRef, LoadMesh, LoadMeshParams, Playback, UpAxis, load_scene, load_scene_at,
};
use serde_json::{Value as Json, json};

/// A glTF under construction: one binary buffer, a view and an accessor per array.
#[derive(Default)]
struct Builder {
    bin: Vec<u8>,
    views: Vec<Json>,
    accessors: Vec<Json>,
}

impl Builder {
    fn push(&mut self, bytes: &[u8], component: u32, ty: &str, count: usize, normalized: bool) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        self.views.push(json!({"buffer": 0, "byteOffset": self.bin.len(), "byteLength": bytes.len()}));
        self.bin.extend_from_slice(bytes);
        let mut a = json!({"bufferView": self.views.len() - 1, "componentType": component, "count": count, "type": ty});
        if normalized {
            a["normalized"] = json!(true);
        }
        self.accessors.push(a);
        self.accessors.len() - 1
    }

    /// Floats as an accessor of `ty` (`SCALAR`, `VEC3`, ...) with `width` floats per element.
    fn floats(&mut self, values: &[f32], ty: &str) -> usize {
        let width = match ty {
            "SCALAR" => 1,
            "VEC3" => 3,
            "VEC4" => 4,
            "MAT4" => 16,
            _ => panic!("{ty}"),
        };
        assert_eq!(values.len() % width, 0);
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.push(&bytes, 5126, ty, values.len() / width, false)
    }

    /// Vertex positions: a VEC3 float accessor with the `min` and `max` glTF requires.
    fn positions(&mut self, values: &[f32]) -> usize {
        let a = self.floats(values, "VEC3");
        let axis = |k: usize| values.iter().skip(k).step_by(3).copied();
        let lo: Vec<f32> = (0..3).map(|k| axis(k).fold(f32::INFINITY, f32::min)).collect();
        let hi: Vec<f32> = (0..3).map(|k| axis(k).fold(f32::NEG_INFINITY, f32::max)).collect();
        self.accessors[a]["min"] = json!(lo);
        self.accessors[a]["max"] = json!(hi);
        a
    }

    fn bytes(&mut self, values: &[u8], ty: &str, count: usize) -> usize {
        self.push(values, 5121, ty, count, false)
    }

    /// The document: `doc` (nodes, meshes, animations, ...) with the buffer, views and accessors.
    fn json(&self, mut doc: Json) -> String {
        doc["asset"] = json!({"version": "2.0"});
        doc["buffers"] = json!([{
            "byteLength": self.bin.len(),
            "uri": format!("data:application/octet-stream;base64,{}", data_encoding::BASE64.encode(&self.bin)),
        }]);
        doc["bufferViews"] = Json::Array(self.views.clone());
        doc["accessors"] = Json::Array(self.accessors.clone());
        doc.to_string()
    }
}

/// The triangle (0,0,0), (1,0,0), (0,1,0) as mesh 0's POSITION accessor.
fn triangle(b: &mut Builder) -> usize {
    b.positions(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0])
}

/// An animation of one channel moving `path` of `node` through `times` / `values`.
fn channel(b: &mut Builder, node: usize, path: &str, interpolation: &str, times: &[f32], values: &[f32]) -> Json {
    let ty = match path {
        "rotation" => "VEC4",
        "weights" => "SCALAR",
        _ => "VEC3",
    };
    let input = b.floats(times, "SCALAR");
    let output = b.floats(values, ty);
    json!({
        "name": "move",
        "samplers": [{"input": input, "output": output, "interpolation": interpolation}],
        "channels": [{"sampler": 0, "target": {"node": node, "path": path}}],
    })
}

/// One triangle node whose `path` is animated by one channel; the file written in `dir`.
fn one_channel(dir: &Path, path: &str, interpolation: &str, times: &[f32], values: &[f32]) -> PathBuf {
    let mut b = Builder::default();
    let pos = triangle(&mut b);
    let anim = channel(&mut b, 0, path, interpolation, times, values);
    let doc = json!({
        "nodes": [{"mesh": 0, "name": "tri"}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": pos}}]}],
        "animations": [anim],
    });
    write(dir, "anim.gltf", &b.json(doc))
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn playback(animation: AnimationRef, time: f64, after_end: AfterEnd) -> Playback {
    Playback { animation, after_end, time }
}

fn load_at(path: &Path, time: f64, after_end: AfterEnd) -> Result<Scene, StageError> {
    let ctx = Context::detached("t", path.parent().unwrap());
    load_scene_at(&ctx, path, UpAxis::Y, Some(&playback(AnimationRef::Index(0), time, after_end)))
}

/// Vertex `i` of object 0 at `time` (looping).
fn vertex(path: &Path, time: f64, i: usize) -> DVec3 {
    let s = load_at(path, time, AfterEnd::Loop).unwrap_or_else(|e| panic!("t = {time}: {}", e.message));
    s.objects[0].positions[i].as_dvec3()
}

#[track_caller]
fn close(got: DVec3, want: DVec3) {
    assert!((got - want).length() < 1e-5, "got {got}, want {want}");
}

#[test]
fn linear_translation_at_and_between_keys() {
    let d = tempfile::tempdir().unwrap();
    let f = one_channel(d.path(), "translation", "LINEAR", &[0.0, 1.0, 3.0], &[0., 0., 0., 2., 0., 0., 2., 4., -6.]);
    // At the keys: the keys' values; vertex 1 is (1,0,0) in the mesh.
    close(vertex(&f, 0.0, 1), DVec3::new(1.0, 0.0, 0.0));
    close(vertex(&f, 1.0, 1), DVec3::new(3.0, 0.0, 0.0));
    close(vertex(&f, 3.0, 1), DVec3::new(3.0, 4.0, -6.0));
    // Between: linear in time within each interval.
    close(vertex(&f, 0.25, 0), DVec3::new(0.5, 0.0, 0.0));
    close(vertex(&f, 2.0, 0), DVec3::new(2.0, 2.0, -3.0));
    close(vertex(&f, 2.5, 2), DVec3::new(2.0, 1.0 + 3.0, -4.5));
}

#[test]
fn step_holds_each_key_until_the_next() {
    let d = tempfile::tempdir().unwrap();
    let f = one_channel(d.path(), "translation", "STEP", &[0.0, 1.0, 2.0], &[0., 0., 0., 5., 0., 0., 7., 1., 0.]);
    close(vertex(&f, 0.99, 0), DVec3::ZERO);
    close(vertex(&f, 1.0, 0), DVec3::new(5.0, 0.0, 0.0));
    close(vertex(&f, 1.7, 0), DVec3::new(5.0, 0.0, 0.0));
    close(vertex(&f, 2.0, 0), DVec3::new(7.0, 1.0, 0.0));
}

#[test]
fn cubic_spline_follows_the_hermite_formula() {
    let d = tempfile::tempdir().unwrap();
    // Keys at 1 and 3 (interval 2): (in-tangent, value, out-tangent) each.
    let (v0, b0) = (DVec3::new(0.0, 1.0, 0.0), DVec3::new(1.0, 0.5, -2.0));
    let (a1, v1) = (DVec3::new(-3.0, 0.0, 1.0), DVec3::new(4.0, 2.0, 1.0));
    let mut values = vec![9.0f32, 9.0, 9.0];
    for v in [v0, b0, a1, v1] {
        values.extend(v.to_array().map(|x| x as f32));
    }
    values.extend([9.0f32, 9.0, 9.0]);
    let f = one_channel(d.path(), "translation", "CUBICSPLINE", &[1.0, 3.0], &values);
    let hermite = |t: f64| {
        let (td, s) = (2.0, (t - 1.0) / 2.0);
        (2.0 * s.powi(3) - 3.0 * s * s + 1.0) * v0
            + (s.powi(3) - 2.0 * s * s + s) * td * b0
            + (-2.0 * s.powi(3) + 3.0 * s * s) * v1
            + (s.powi(3) - s * s) * td * a1
    };
    for t in [1.0, 1.3, 2.0, 2.5, 2.99, 3.0] {
        close(vertex(&f, t, 0), hermite(t));
    }
    // The in-tangent of the first key and the out-tangent of the last never matter.
    close(vertex(&f, 0.0, 0), v0);
    close(load_at(&f, 10.0, AfterEnd::Hold).unwrap().objects[0].positions[0].as_dvec3(), v1);
}

#[test]
fn rotations_slerp_the_short_way_and_cubic_ones_are_normalised() {
    let d = tempfile::tempdir().unwrap();
    let h = std::f32::consts::FRAC_1_SQRT_2;
    // Identity to 90 degrees about +Z; the second key written as -q (the same rotation).
    let f = one_channel(d.path(), "rotation", "LINEAR", &[0.0, 1.0], &[0., 0., 0., 1., 0., 0., -h, -h]);
    for (t, deg) in [(0.0f64, 0.0f64), (0.5, 45.0), (0.25, 22.5), (1.0, 90.0)] {
        let a = deg.to_radians();
        close(vertex(&f, t, 1), DVec3::new(a.cos(), a.sin(), 0.0));
    }
    // Cubic with zero tangents: at the middle, (q0 + q1) / 2, normalised: 45 degrees exactly.
    let mut values = vec![0.0f32; 4];
    values.extend([0., 0., 0., 1.]);
    values.extend([0.0f32; 8]);
    values.extend([0., 0., h, h]);
    values.extend([0.0f32; 4]);
    let f = one_channel(d.path(), "rotation", "CUBICSPLINE", &[0.0, 2.0], &values);
    let p = vertex(&f, 1.0, 1);
    close(p, DVec3::new(h.into(), h.into(), 0.0));
    assert!((p.length() - 1.0).abs() < 1e-6, "a rotation keeps lengths: {p}");
}

#[test]
fn times_before_the_first_key_and_after_the_last() {
    let d = tempfile::tempdir().unwrap();
    let f = one_channel(d.path(), "translation", "LINEAR", &[1.0, 3.0], &[0., 0., 0., 2., 0., 0.]);
    let x = |t: f64, end: AfterEnd| load_at(&f, t, end).unwrap().objects[0].positions[0].x;
    // Before the first key: its value, looping or not (negative frames too).
    for end in [AfterEnd::Loop, AfterEnd::Hold] {
        assert_eq!(x(0.0, end), 0.0);
        assert_eq!(x(-5.0, end), 0.0);
        assert_eq!(x(3.0, end), 2.0);
    }
    // After the last: held, or wrapped into the keys' span [1, 3]: 4 s plays as 2 s, 5.5 s as 1.5 s.
    assert_eq!(x(4.0, AfterEnd::Hold), 2.0);
    assert_eq!(x(100.0, AfterEnd::Hold), 2.0);
    assert!((x(4.0, AfterEnd::Loop) - 1.0).abs() < 1e-6);
    assert!((x(5.5, AfterEnd::Loop) - 0.5).abs() < 1e-6);
}

/// A strip along +X (x = 0, 1, 2; y = 0 and 0.2) skinned to joint 0 at the origin and joint 1
/// at x = 1, its child; vertices at x = 0 follow joint 0, at x = 2 joint 1, at x = 1 half each.
/// The mesh node is translated by (5, 5, 5), which glTF says skinning ignores.
fn skinned_strip(dir: &Path) -> PathBuf {
    let mut b = Builder::default();
    let pos = b.positions(&[0., 0., 0., 1., 0., 0., 2., 0., 0., 0., 0.2, 0., 1., 0.2, 0., 2., 0.2, 0.]);
    let idx = b.bytes(&[0, 1, 4, 0, 4, 3, 1, 2, 5, 1, 5, 4], "SCALAR", 12);
    let joints = b.bytes(&[0, 1, 0, 0].repeat(6), "VEC4", 6);
    let w = |a: f32| [a, 1.0 - a, 0.0, 0.0];
    let weights: Vec<f32> = [1.0, 0.5, 0.0, 1.0, 0.5, 0.0].into_iter().flat_map(w).collect();
    let weights = b.floats(&weights, "VEC4");
    let mut ibm = glam::Mat4::IDENTITY.to_cols_array().to_vec();
    ibm.extend(glam::Mat4::from_translation(Vec3::new(-1.0, 0.0, 0.0)).to_cols_array());
    let ibm = b.floats(&ibm, "MAT4");
    let h = std::f32::consts::FRAC_1_SQRT_2;
    let anim = channel(&mut b, 2, "rotation", "LINEAR", &[0.0, 1.0], &[0., 0., 0., 1., 0., 0., h, h]);
    let doc = json!({
        "scene": 0,
        "scenes": [{"nodes": [0, 1]}],
        "nodes": [
            {"mesh": 0, "skin": 0, "name": "strip", "translation": [5, 5, 5]},
            {"name": "joint0", "children": [2]},
            {"name": "joint1", "translation": [1, 0, 0]},
        ],
        "skins": [{"joints": [1, 2], "inverseBindMatrices": ibm}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": pos, "JOINTS_0": joints, "WEIGHTS_0": weights}, "indices": idx}]}],
        "animations": [anim],
    });
    write(dir, "skin.gltf", &b.json(doc))
}

#[test]
fn a_two_joint_skin_bends_the_strip() {
    let d = tempfile::tempdir().unwrap();
    let f = skinned_strip(d.path());
    // Joint 1 turned 90 degrees about +Z at t = 1: the far end swings up around x = 1.
    close(vertex(&f, 1.0, 2), DVec3::new(1.0, 1.0, 0.0));
    close(vertex(&f, 1.0, 5), DVec3::new(0.8, 1.0, 0.0));
    close(vertex(&f, 1.0, 0), DVec3::ZERO);
    // Half each: the average of (1, 0.2, 0) by joint 0 and (0.8, 0, 0) by joint 1.
    close(vertex(&f, 1.0, 4), DVec3::new(0.9, 0.1, 0.0));
    // Halfway (45 degrees), the tip is on the circle of radius 1 around (1, 0, 0).
    let a = 45f64.to_radians();
    close(vertex(&f, 0.5, 2), DVec3::new(1.0 + a.cos(), a.sin(), 0.0));
    // At t = 0 the pose is the bind pose, in world space (the node's (5, 5, 5) ignored).
    close(vertex(&f, 0.0, 5), DVec3::new(2.0, 0.2, 0.0));
    // Without `animation`, the stored bind pose placed by the node, as before.
    let ctx = Context::detached("t", d.path());
    let rest = load_scene(&ctx, &f, UpAxis::Y).unwrap();
    close(rest.objects[0].positions[5].as_dvec3(), DVec3::new(7.0, 5.2, 5.0));
    // The unanimated load is its own rest pose; every posed load keeps that rest pose per vertex
    // (what surface-space noise is attached to), however the skin bends.
    assert!(rest.objects[0].rest.is_empty());
    for t in [0.0, 0.5, 1.0] {
        let posed = load_at(&f, t, AfterEnd::Loop).unwrap();
        assert_eq!(posed.objects[0].rest, rest.objects[0].positions, "at {t} s");
        assert_ne!(posed.objects[0].positions, rest.objects[0].positions);
    }
}

#[test]
fn morph_targets_follow_an_animated_weights_channel() {
    let d = tempfile::tempdir().unwrap();
    let mut b = Builder::default();
    let pos = triangle(&mut b);
    let up = b.floats(&[0., 0., 1.].repeat(3), "VEC3");
    let right = b.floats(&[1., 0., 0., 2., 0., 0., 3., 0., 0.], "VEC3");
    // Two targets: two weights per key.
    let anim = channel(&mut b, 0, "weights", "LINEAR", &[0.0, 1.0], &[0.0, 0.0, 1.0, 2.0]);
    let doc = json!({
        "nodes": [{"mesh": 0}],
        "meshes": [{
            "primitives": [{"attributes": {"POSITION": pos}, "targets": [{"POSITION": up}, {"POSITION": right}]}],
            "weights": [0.5, 0.5],
        }],
        "animations": [anim],
    });
    let f = write(d.path(), "morph.gltf", &b.json(doc));
    close(vertex(&f, 0.0, 1), DVec3::new(1.0, 0.0, 0.0));
    close(vertex(&f, 0.25, 1), DVec3::new(1.0 + 0.5 * 2.0, 0.0, 0.25));
    close(vertex(&f, 1.0, 2), DVec3::new(6.0, 1.0, 1.0));
    // The rest pose is the base mesh, as before (the mesh's default weights are not applied).
    let ctx = Context::detached("t", d.path());
    assert_eq!(load_scene(&ctx, &f, UpAxis::Y).unwrap().objects[0].positions[2], Vec3::Y);
}

#[test]
fn an_animated_camera_node_moves_the_scene_camera() {
    let d = tempfile::tempdir().unwrap();
    let mut b = Builder::default();
    let pos = triangle(&mut b);
    let anim = channel(&mut b, 1, "translation", "LINEAR", &[0.0, 2.0], &[0., 0., 5., 4., 0., 9.]);
    let doc = json!({
        "nodes": [{"mesh": 0}, {"camera": 0, "name": "cam", "translation": [0, 0, 5]}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": pos}}]}],
        "cameras": [{"type": "perspective", "perspective": {"yfov": 0.6, "znear": 0.1}}],
        "animations": [anim],
    });
    let f = write(d.path(), "cam.gltf", &b.json(doc));
    let s = load_at(&f, 0.5, AfterEnd::Loop).unwrap();
    assert_eq!(s.cameras.len(), 1);
    close(s.cameras[0].eye, DVec3::new(1.0, 0.0, 6.0));
    close(s.cameras[0].forward, DVec3::NEG_Z);
    // The camera stage in Gltf mode takes the moved camera.
    let p = regionink_scene::CameraParams { mode: regionink_scene::CameraMode::Gltf, ..Default::default() };
    close(regionink_scene::camera::from_file(&s, &p).unwrap().eye, DVec3::new(1.0, 0.0, 6.0));
}

#[test]
fn the_stage_reads_the_time_exactly_when_an_animation_is_set() {
    let d = tempfile::tempdir().unwrap();
    let f = one_channel(d.path(), "translation", "LINEAR", &[0.0, 1.0], &[0., 0., 0., 24., 0., 0.]);
    let rest = LoadMeshParams { path: "anim.gltf".into(), ..Default::default() };
    let walk = LoadMeshParams { animation: Some(AnimationRef::Name("move".into())), ..rest.clone() };
    assert!(!LoadMesh.reads_time(&rest));
    assert!(LoadMesh.reads_time(&walk));
    assert!(LoadMesh.reads_time(&LoadMeshParams { animation: Some(AnimationRef::Index(0)), ..rest.clone() }));
    // Frame 6 at 24 fps is 0.25 s.
    let run = |p: &LoadMeshParams, frame: i64| {
        let ctx = Context::detached("t", d.path()).with_frame(FrameTime::new(frame, 24.0));
        let out = LoadMesh.run(&ctx, &Default::default(), p).unwrap();
        let Some(Value::Scene(s)) = out.get("scene") else { panic!("a scene") };
        s.objects[0].positions[0].x
    };
    assert_eq!(run(&walk, 6), 6.0);
    assert_eq!(run(&rest, 6), 0.0);
    assert!(f.exists());
}

#[test]
fn an_unknown_animation_names_the_parameter_and_lists_the_animations() {
    let d = tempfile::tempdir().unwrap();
    let mut b = Builder::default();
    let pos = triangle(&mut b);
    let a = channel(&mut b, 0, "translation", "LINEAR", &[0.0, 1.0], &[0.; 6]);
    let mut unnamed = channel(&mut b, 0, "scale", "LINEAR", &[0.0, 1.0], &[1.; 6]);
    unnamed.as_object_mut().unwrap().remove("name");
    let doc = json!({
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": pos}}]}],
        "animations": [a, unnamed],
    });
    let f = write(d.path(), "two.gltf", &b.json(doc));
    let ctx = Context::detached("t", d.path());
    let err = |which: AnimationRef| {
        load_scene_at(&ctx, &f, UpAxis::Y, Some(&playback(which, 0.0, AfterEnd::Loop))).expect_err("an error")
    };
    let e = err(AnimationRef::Name("Walk".into()));
    assert_eq!(e.param.as_deref(), Some("animation"));
    let file = f.display();
    assert_eq!(
        e.message,
        format!("{file}: no animation named `Walk`; the file's 2 animation(s): 0 `move`, 1 (unnamed)")
    );
    let e = err(AnimationRef::Index(2));
    assert_eq!(e.message, format!("{file}: no animation at index 2; the file's 2 animation(s): 0 `move`, 1 (unnamed)"));
    // A file without animations says so.
    let still = write(d.path(), "still.gltf", &{
        let mut b = Builder::default();
        let pos = triangle(&mut b);
        b.json(json!({"nodes": [{"mesh": 0}], "meshes": [{"primitives": [{"attributes": {"POSITION": pos}}]}]}))
    });
    let e = load_scene_at(&ctx, &still, UpAxis::Y, Some(&playback(AnimationRef::Index(0), 0.0, AfterEnd::Loop)))
        .expect_err("an error");
    assert_eq!(e.message, format!("{}: no animation at index 0; the file has no animations", still.display()));
    // By index, the unnamed one plays.
    assert!(load_scene_at(&ctx, &f, UpAxis::Y, Some(&playback(AnimationRef::Index(1), 0.5, AfterEnd::Loop))).is_ok());
}

#[test]
fn the_same_time_gives_the_same_bytes() {
    let d = tempfile::tempdir().unwrap();
    let f = skinned_strip(d.path());
    let bytes = |t: f64| serde_json::to_vec(&load_at(&f, t, AfterEnd::Loop).unwrap()).unwrap();
    assert_eq!(bytes(0.37), bytes(0.37));
    assert_ne!(bytes(0.37), bytes(0.38));
}

/// Malformed animation data: an error naming the file (and what is wrong), never a panic.
#[test]
fn malformed_animations_are_errors() {
    let d = tempfile::tempdir().unwrap();
    let expect = |doc_edit: &dyn Fn(&mut Json), needle: &str| {
        let mut b = Builder::default();
        let pos = triangle(&mut b);
        let anim = channel(&mut b, 0, "rotation", "LINEAR", &[0.0, 1.0], &[0., 0., 0., 1., 0., 0., 1., 0.]);
        let u32s = b.push(&[0u8; 32], 5125, "VEC4", 2, false);
        let nan = b.floats(&[0., 0., f32::NAN, 1., 0., 0., 0., 1.], "VEC4");
        let back = b.floats(&[1.0, 0.5], "SCALAR");
        let mut doc = json!({
            "nodes": [{"mesh": 0}, {"name": "empty"}],
            "meshes": [{"primitives": [{"attributes": {"POSITION": pos}}]}],
            "animations": [anim],
        });
        assert_eq!((u32s, nan, back), (3, 4, 5));
        doc_edit(&mut doc);
        let f = write(d.path(), "bad.gltf", &b.json(doc));
        let e = load_at(&f, 0.5, AfterEnd::Loop).expect_err(needle);
        assert!(e.message.starts_with(&f.display().to_string()), "names the file: {}", e.message);
        assert!(e.message.contains(needle), "expected `{needle}` in: {}", e.message);
    };
    let sampler = |doc: &mut Json, key: &str, v: Json| doc["animations"][0]["samplers"][0][key] = v;
    // Rotation keys of a component type glTF forbids (gltf's own reader would panic here).
    expect(&|doc| sampler(doc, "output", json!(3)), "accessor 3 (values of animation 0 channel 0) is Vec4 of U32");
    expect(&|doc| sampler(doc, "output", json!(4)), "value 0 of accessor 4 is NaN");
    expect(&|doc| sampler(doc, "input", json!(5)), "keyframe times go back");
    expect(&|doc| sampler(doc, "input", json!(0)), "accessor 0 (times of animation 0 channel 0) is Vec3");
    expect(&|doc| sampler(doc, "interpolation", json!("CUBICSPLINE")), "CubicSpline needs 6 values");
    // Found by tests/fuzz_load.rs: gltf leaves channel targets unchecked and unwraps them.
    expect(
        &|doc| doc["animations"][0]["channels"][0]["target"]["node"] = json!(9),
        "animation 0 channel 0 targets node 9, but the file has 2 node(s)",
    );
    expect(
        &|doc| doc["animations"][0]["channels"][0]["target"] = json!({"node": 1, "path": "weights"}),
        "morph weights of node 1, which has no mesh",
    );
}

/// A change to a glTF document.
type Edit = dyn Fn(&mut Json);

#[test]
fn malformed_skins_are_errors() {
    let d = tempfile::tempdir().unwrap();
    let good: Json = serde_json::from_str(&std::fs::read_to_string(skinned_strip(d.path())).unwrap()).unwrap();
    let cases: [(&Edit, &str); 4] = [
        (&|doc| doc["skins"][0]["joints"] = json!([1]), "vertex 1 uses joint 1 but the skin has 1 joints"),
        (&|doc| doc["skins"][0]["inverseBindMatrices"] = json!(0), "expected Mat4 of float"),
        (
            &|doc| {
                doc["meshes"][0]["primitives"][0]["attributes"].as_object_mut().unwrap().remove("WEIGHTS_0");
            },
            "is skinned but has no JOINTS_0 and WEIGHTS_0",
        ),
        (&|doc| doc["meshes"][0]["primitives"][0]["attributes"]["WEIGHTS_0"] = json!(2), "expected Vec4 of float"),
    ];
    for (edit, needle) in cases {
        let mut doc = good.clone();
        edit(&mut doc);
        let f = write(d.path(), "bad_skin.gltf", &doc.to_string());
        let e = load_at(&f, 0.5, AfterEnd::Loop).expect_err(needle);
        assert!(
            e.message.starts_with(&f.display().to_string()) && e.message.contains(needle),
            "{needle}: {}",
            e.message
        );
    }
}

/// The real Fox (skinned, 24 joints, three animations): its walk moves the legs.
#[test]
fn the_fox_walks() {
    let Some(dir) = common::models_dir() else { return };
    let path = dir.join("Fox/Fox.glb");
    let ctx = Context::detached("t", &dir);
    let e =
        load_scene_at(&ctx, &path, UpAxis::Y, Some(&playback(AnimationRef::Name("Jump".into()), 0.0, AfterEnd::Loop)))
            .expect_err("Fox has no Jump");
    assert!(e.message.ends_with("the file's 3 animation(s): 0 `Survey`, 1 `Walk`, 2 `Run`"), "{}", e.message);
    let walk = |t: f64| {
        let start = std::time::Instant::now();
        let s = load_scene_at(
            &ctx,
            &path,
            UpAxis::Y,
            Some(&playback(AnimationRef::Name("Walk".into()), t, AfterEnd::Loop)),
        )
        .unwrap_or_else(|e| panic!("{}", e.message));
        println!("Fox Walk at {t} s: loaded in {:?}", start.elapsed());
        s
    };
    let (a, b) = (walk(0.0), walk(0.3));
    let rest = load_scene(&ctx, &path, UpAxis::Y).unwrap();
    assert_eq!(a.triangle_count(), rest.triangle_count());
    assert_eq!(a.objects[0].triangles, rest.objects[0].triangles);
    for s in [&a, &b] {
        assert!(s.objects[0].positions.iter().all(|p| p.is_finite()));
    }
    let moved = a.objects[0].positions.iter().zip(&b.objects[0].positions).filter(|(p, q)| (**p - **q).length() > 1.0);
    let moved = moved.count();
    assert!(moved > 100, "only {moved} of 1728 vertices moved more than a unit between 0 and 0.3 s");
    // The walking fox stays fox-sized: its bounds within twice the rest pose's.
    let size = |s: &Scene| {
        let (lo, hi) = s.bounds().unwrap();
        (hi - lo).length()
    };
    for (what, s) in [("rest", &rest), ("Walk at 0 s", &a), ("Walk at 0.3 s", &b)] {
        println!("Fox {what}: bounds {:?}", s.bounds().unwrap());
    }
    for s in [&a, &b] {
        let ratio = size(s) / size(&rest);
        assert!((0.5..2.0).contains(&ratio), "walking fox size / rest size = {ratio}");
    }
}
