//! Malformed and odd model files, written to a temporary folder: each gives an error naming
//! the file (or a warning with counts, when the oddity is recoverable) and never panics.

mod common;

use std::path::{Path, PathBuf};

use regionink_core::{Context, Scene, StageError};
use regionink_scene::load_mesh::{UpAxis, load_scene};

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn try_load(path: &Path) -> (Result<Scene, StageError>, Vec<String>) {
    let ctx = Context::detached("t", path.parent().unwrap());
    let r = load_scene(&ctx, path, UpAxis::Y);
    (r, ctx.records().warnings)
}

fn expect_err(path: &Path, needle: &str) -> String {
    let (r, _) = try_load(path);
    let e = r.err().unwrap_or_else(|| panic!("{} should fail", path.display()));
    let name = path.file_name().unwrap().to_string_lossy();
    assert!(e.message.contains(&*name), "error must name the file: {}", e.message);
    assert!(e.message.contains(needle), "expected `{needle}` in: {}", e.message);
    e.message
}

/// A one-triangle glTF: 3 f32 positions (36 bytes) then 3 u16 indices (6 bytes, + 2 padding).
fn tri_bin() -> Vec<u8> {
    let mut b = Vec::new();
    for v in [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0] {
        b.extend(v.to_le_bytes());
    }
    for i in [0u16, 1, 2] {
        b.extend(i.to_le_bytes());
    }
    b.extend([0, 0]);
    b
}

fn tri_json(buffer: &str, byte_length: usize, pos_count: usize, mode: u32) -> String {
    format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],
        "nodes":[{{"mesh":0,"name":"tri","translation":[1,2,3]}}],
        "meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}},"indices":1,"mode":{mode}}}]}}],
        "buffers":[{{{buffer}"byteLength":{byte_length}}}],
        "bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":36}},{{"buffer":0,"byteOffset":36,"byteLength":6}}],
        "accessors":[{{"bufferView":0,"componentType":5126,"count":{pos_count},"type":"VEC3","min":[0,0,0],"max":[1,1,0]}},
                     {{"bufferView":1,"componentType":5123,"count":3,"type":"SCALAR"}}]}}"#
    )
}

fn glb(json: &str, bin: &[u8]) -> Vec<u8> {
    common::glb(json.as_bytes(), bin)
}

#[test]
fn empty_files_are_errors() {
    let d = tempfile::tempdir().unwrap();
    for name in ["e.obj", "e.glb", "e.gltf"] {
        expect_err(&write(d.path(), name, b""), "empty");
    }
    expect_err(&d.path().join("missing.obj"), "missing.obj");
    expect_err(&write(d.path(), "m.ply", b"ply"), "unknown model format");
}

#[test]
fn valid_synthetic_gltf_glb_and_data_uri_load() {
    let d = tempfile::tempdir().unwrap();
    let bin = tri_bin();
    write(d.path(), "tri.bin", &bin);
    let (s, w) = try_load(&write(d.path(), "ext.gltf", tri_json(r#""uri":"tri.bin","#, 44, 3, 4).as_bytes()));
    let s = s.unwrap();
    assert!(w.is_empty(), "{w:?}");
    assert_eq!(s.triangle_count(), 1);
    assert_eq!(s.objects[0].name, "tri");
    assert_eq!(s.bounds().unwrap().0.to_array(), [1.0, 2.0, 3.0], "node translation applied");
    let (s, _) = try_load(&write(d.path(), "bin.glb", &glb(&tri_json("", 44, 3, 4), &bin)));
    assert_eq!(s.unwrap().triangle_count(), 1);
    let b64 = base64(&bin);
    let uri = format!(r#""uri":"data:application/octet-stream;base64,{b64}","#);
    let (s, _) = try_load(&write(d.path(), "data.gltf", tri_json(&uri, 44, 3, 4).as_bytes()));
    assert_eq!(s.unwrap().triangle_count(), 1);
    // Triangle strip and fan of three vertices: one triangle each; points are skipped with a warning.
    for mode in [5, 6] {
        let (s, _) = try_load(&write(d.path(), "strip.gltf", tri_json(r#""uri":"tri.bin","#, 44, 3, mode).as_bytes()));
        assert_eq!(s.unwrap().triangle_count(), 1, "mode {mode}");
    }
    let p = write(d.path(), "points.gltf", tri_json(r#""uri":"tri.bin","#, 44, 3, 0).as_bytes());
    let (r, w) = try_load(&p);
    assert!(r.unwrap_err().message.contains("no triangles"));
    assert!(w.iter().any(|w| w.contains("points or lines")), "{w:?}");
}

fn base64(bytes: &[u8]) -> String {
    data_encoding::BASE64.encode(bytes)
}

#[test]
fn gltf_with_missing_or_short_buffers_is_an_error() {
    let d = tempfile::tempdir().unwrap();
    let bin = tri_bin();
    // The .bin is missing.
    let msg =
        expect_err(&write(d.path(), "nobin.gltf", tri_json(r#""uri":"gone.bin","#, 44, 3, 4).as_bytes()), "gone.bin");
    assert!(msg.contains("buffer 0"), "{msg}");
    // The .bin is shorter than its byteLength.
    write(d.path(), "short.bin", &bin[..20]);
    expect_err(&write(d.path(), "short.gltf", tri_json(r#""uri":"short.bin","#, 44, 3, 4).as_bytes()), "byteLength 44");
    // byteLength is honest but the views claim more than the buffer.
    write(d.path(), "small.bin", &bin[..40]);
    expect_err(&write(d.path(), "views.gltf", tri_json(r#""uri":"small.bin","#, 40, 3, 4).as_bytes()), "buffer view");
    // The accessor claims more vertices than its view holds.
    write(d.path(), "tri.bin", &bin);
    expect_err(&write(d.path(), "count.gltf", tri_json(r#""uri":"tri.bin","#, 44, 4000, 4).as_bytes()), "accessor 0");
    expect_err(
        &write(d.path(), "huge.gltf", tri_json(r#""uri":"tri.bin","#, 44, usize::MAX / 2, 4).as_bytes()),
        "accessor 0",
    );
    // A GLB whose buffer points at a binary chunk it does not have.
    let mut no_chunk = glb(&tri_json("", 44, 3, 4), &[]);
    no_chunk.truncate(no_chunk.len() - 8);
    let total = no_chunk.len() as u32;
    no_chunk[8..12].copy_from_slice(&total.to_le_bytes());
    expect_err(&write(d.path(), "nochunk.glb", &no_chunk), "buffer 0");
    // Broken JSON and a wrong format are errors too.
    expect_err(&write(d.path(), "bad.gltf", b"{\"asset\": "), "invalid glTF");
    expect_err(&write(d.path(), "text.glb", b"hello world"), "invalid glTF");
}

#[test]
fn every_truncation_of_a_glb_is_an_error_never_a_panic() {
    let d = tempfile::tempdir().unwrap();
    let mut files = vec![("synthetic.glb", glb(&tri_json("", 44, 3, 4), &tri_bin()))];
    if let Some(models) = common::models_dir() {
        files.push(("Box.glb", std::fs::read(models.join("Box/Box.glb")).unwrap()));
    }
    for (name, bytes) in files {
        for cut in 0..bytes.len() {
            let p = write(d.path(), name, &bytes[..cut]);
            let (r, _) = try_load(&p);
            let e = r.err().unwrap_or_else(|| panic!("{name} cut at {cut} should fail"));
            assert!(e.message.contains(name), "{}", e.message);
        }
        let (r, _) = try_load(&write(d.path(), name, &bytes));
        assert!(r.is_ok(), "{name} whole");
    }
    // Larger real files: a few cuts each, including inside the binary chunk.
    if let Some(models) = common::models_dir() {
        for rel in ["Duck/Duck.glb", "Fox/Fox.glb"] {
            let bytes = std::fs::read(models.join(rel)).unwrap();
            for frac in [0.001, 0.01, 0.3, 0.7, 0.999] {
                let cut = (bytes.len() as f64 * frac) as usize;
                let p = write(d.path(), "cut.glb", &bytes[..cut]);
                assert!(try_load(&p).0.is_err(), "{rel} cut at {cut}");
            }
        }
    }
}

#[test]
fn obj_index_errors_and_nan_coordinates() {
    let d = tempfile::tempdir().unwrap();
    let verts = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\n";
    // Each names the file, the face's line and the column of the index.
    for (name, face, says) in [
        ("big.obj", "f 1 2 99", "big.obj:5:7: face index 99 is out of range: the file defines only 4 vertices"),
        ("zero.obj", "f 0 1 2", "zero.obj:5:3: face index 0 is invalid"),
        ("neg.obj", "f -1 -2 -99", "neg.obj:5:9: face index -99 is out of range: only 4 vertices are defined before"),
        ("word.obj", "f 1 2 x", "word.obj:5:7: face index `x` is not an integer"),
    ] {
        expect_err(&write(d.path(), name, format!("{verts}{face}\n").as_bytes()), says);
    }
    // Valid relative (negative) indices load.
    let (s, _) = try_load(&write(d.path(), "rel.obj", format!("{verts}f -4 -3 -2\n").as_bytes()));
    assert_eq!(s.unwrap().triangle_count(), 1);
    // A NaN vertex: its triangle is dropped with one warning giving counts; the rest loads.
    let p = write(d.path(), "nan.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv nan 1 0\nf 1 2 3\nf 2 4 3\nf 1 1 2\nl 1 2\n");
    let (s, w) = try_load(&p);
    assert_eq!(s.unwrap().triangle_count(), 1);
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(
        w[0].contains("nan.obj") && w[0].contains("1 with a NaN/infinite vertex") && w[0].contains("1 degenerate"),
        "{}",
        w[0]
    );
    // Only NaN or infinite triangles: nothing left, an error naming the file.
    expect_err(&write(d.path(), "allnan.obj", b"v nan 0 0\nv 1 0 0\nv 0 inf 0\nf 1 2 3\n"), "no triangles");
    // No faces at all, and binary garbage.
    expect_err(&write(d.path(), "nofaces.obj", b"v 0 0 0\nl 1 1\n"), "no triangles");
    let garbage: Vec<u8> = (0..4096u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8).collect();
    let (r, _) = try_load(&write(d.path(), "garbage.obj", &garbage));
    assert!(r.is_err());
}

#[test]
fn gltf_out_of_range_indices_are_dropped_with_a_warning() {
    let d = tempfile::tempdir().unwrap();
    let mut bin = tri_bin();
    // Two triangles' worth of indices: (0 1 2) and (0 1 7); the second is out of range.
    bin.truncate(36);
    for i in [0u16, 1, 2, 0, 1, 7] {
        bin.extend(i.to_le_bytes());
    }
    write(d.path(), "oor.bin", &bin);
    let json = tri_json(r#""uri":"oor.bin","#, 48, 3, 4)
        .replace(r#"{"buffer":0,"byteOffset":36,"byteLength":6}"#, r#"{"buffer":0,"byteOffset":36,"byteLength":12}"#)
        .replace(r#""count":3,"type":"SCALAR""#, r#""count":6,"type":"SCALAR""#);
    let (s, w) = try_load(&write(d.path(), "oor.gltf", json.as_bytes()));
    assert_eq!(s.unwrap().triangle_count(), 1);
    assert!(w.len() == 1 && w[0].contains("1 with an out-of-range index"), "{w:?}");
}
