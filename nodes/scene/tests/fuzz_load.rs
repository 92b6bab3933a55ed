//! Fuzz-style property tests of `load_mesh` (`load_scene`): random OBJ text (v / vn / vt / f /
//! l / o / g lines with negative, zero, out-of-range, huge and malformed indices, NaN, infinite
//! and overflowing coordinates, truncated lines and files), and random mutations of a small
//! valid glTF (accessor counts, offsets, types and views, buffer lengths and URIs, strides,
//! modes, node hierarchies, sparse blocks, camera projections) written as `.gltf` with a
//! `data:` buffer, `.gltf` with an external buffer, or `.glb`, then with bytes flipped, cut or
//! overwritten; and the same for a small animated glTF (a skin, a morph target, an animated
//! camera; LINEAR, STEP and CUBICSPLINE channels) loaded with its animation playing at a random
//! time. Loading must give `Ok` (every triangle valid) or an `Err` naming the file, never
//! panic.
//!
//! Cases: `REGIONINK_FUZZ_CASES` per test (defaults below, ~29 s for the file in the dev profile
//! on two busy cores); the seed is fixed (`REGIONINK_FUZZ_SEED` picks another), and no failure file
//! is written: a crash found here becomes an explicit unit test next to the fixed code.
//!
//! ```text
//! REGIONINK_FUZZ_CASES=100000 cargo test --release -p regionink-scene --test fuzz_load -- --nocapture
//! ```

use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

use proptest::prelude::*;
use proptest::sample::{Index, select};
use regionink_core::{Context, Scene, StageError};
use regionink_scene::load_mesh::{AfterEnd, AnimationRef, Playback, UpAxis, load_scene, load_scene_at};
use serde_json::{Value, json};

mod common;
#[path = "../../../tests/common/fuzz.rs"]
mod fuzz;
use fuzz::{Tally, runner};

#[derive(Default)]
struct Counts {
    tally: Tally,
    /// Errors that are a third-party parser's panic, caught.
    caught_panics: AtomicUsize,
    /// Error kinds (the message without the path, cut short) and their counts.
    kinds: std::sync::Mutex<std::collections::BTreeMap<String, usize>>,
}

impl Counts {
    /// `Ok` with only valid triangles, or an `Err` naming the file.
    fn check(&self, path: &Path, r: &Result<Scene, StageError>) -> Result<(), TestCaseError> {
        self.tally.count(r);
        match r {
            Ok(scene) => {
                prop_assert!(scene.triangle_count() > 0);
                for o in &scene.objects {
                    let n = o.positions.len();
                    for t in &o.triangles {
                        prop_assert!(t.iter().all(|&i| (i as usize) < n), "{}: index out of range", o.name);
                        prop_assert!(t[0] != t[1] && t[1] != t[2] && t[0] != t[2], "{}: repeated index", o.name);
                        prop_assert!(t.iter().all(|&i| o.positions[i as usize].is_finite()), "{}: non-finite", o.name);
                    }
                }
            }
            Err(e) => {
                if e.message.contains("parser failed") {
                    self.caught_panics.fetch_add(1, Ordering::Relaxed);
                }
                let name = path.file_name().unwrap().to_string_lossy();
                prop_assert!(e.message.contains(&*name), "the error does not name the file: {}", e.message);
                let kind: String = e.message.replace(&path.display().to_string(), "").chars().take(48).collect();
                *self.kinds.lock().unwrap().entry(kind).or_default() += 1;
            }
        }
        Ok(())
    }

    fn report(&self, name: &str, cases: u32, start: std::time::Instant) {
        let caught = self.caught_panics.load(Ordering::Relaxed);
        self.tally.report(name, cases, start, &format!(" ({caught} of them caught parser panics)"));
        let kinds = self.kinds.lock().unwrap();
        let mut top: Vec<_> = kinds.iter().collect();
        top.sort_by(|a, b| b.1.cmp(a.1));
        for (kind, n) in top.into_iter().take(8) {
            eprintln!("  {n:>7}  {kind}");
        }
    }
}

fn load(path: &Path, up: bool) -> Result<Scene, StageError> {
    let ctx = Context::detached("fuzz", path.parent().unwrap());
    load_scene(&ctx, path, if up { UpAxis::Z } else { UpAxis::Y })
}

// ---------------------------------------------------------------------------------------------
// OBJ

fn obj_number() -> impl Strategy<Value = String> {
    prop_oneof![
        40 => (-100.0..100.0f32).prop_map(|f| f.to_string()),
        6 => (-3i32..=3).prop_map(|i| i.to_string()),
        1 => select(vec![
            "nan", "NaN", "-nan", "inf", "-inf", "infinity", "1e39", "-1e39", "3.4028236e38", "1e-46", "-0", "1e308",
            "0x10", "1.2.3", "+5", "1e", "--1", "", "x", "1,5", "٣",
        ])
        .prop_map(str::to_string),
    ]
}

fn obj_index() -> impl Strategy<Value = String> {
    prop_oneof![
        24 => (1i64..=8).prop_map(|i| i.to_string()),
        6 => (-3i64..=-1).prop_map(|i| i.to_string()),
        1 => (-12i64..=12).prop_map(|i| i.to_string()),
        1 => select(vec![
            "9", "99", "4294967295", "4294967296", "-4294967297", "99999999999", "9223372036854775807",
            "-9223372036854775808", "18446744073709551616", "1.5", "a", "", "+1", "1e2",
        ])
        .prop_map(str::to_string),
    ]
}

fn obj_corner() -> impl Strategy<Value = String> {
    (obj_index(), obj_index(), 0u8..6).prop_map(|(i, j, how)| match how {
        0..=2 => i,
        3 => format!("{i}/{j}"),
        4 => format!("{i}//{j}"),
        _ => format!("{i}/{j}/{j}"),
    })
}

fn obj_line() -> impl Strategy<Value = String> {
    prop_oneof![
        8 => prop::collection::vec(obj_number(), 3).prop_map(|n| format!("v {}", n.join(" "))),
        1 => prop::collection::vec(obj_number(), 0..6).prop_map(|n| format!("v {}", n.join(" "))),
        1 => prop::collection::vec(obj_number(), 0..4).prop_map(|n| format!("vn {}", n.join(" "))),
        1 => prop::collection::vec(obj_number(), 0..4).prop_map(|n| format!("vt {}", n.join(" "))),
        8 => prop::collection::vec(obj_corner(), 0..7).prop_map(|c| format!("f {}", c.join(" "))),
        1 => prop::collection::vec(obj_index(), 0..4).prop_map(|c| format!("l {}", c.join(" "))),
        1 => prop::collection::vec(obj_index(), 0..3).prop_map(|c| format!("p {}", c.join(" "))),
        2 => select(vec![
            "o a", "o", "g b", "g", "g a b", "s off", "s 1", "usemtl m", "mtllib m.mtl", "# comment", "", "  ", "\t",
            "f", "v", "\\", "v 1 2 3 \\", "f 1 2 \\", "vp 0.5", "cstype bezier", "o \u{0}", "g é",
        ])
        .prop_map(str::to_string),
        1 => "[ -~]{0,30}",
    ]
}

/// Eight plain vertices (so that most small indices exist), then random lines.
fn obj_text() -> impl Strategy<Value = Vec<u8>> {
    let plain = prop::collection::vec((-10.0..10.0f32, -10.0..10.0f32, -10.0..10.0f32), 8)
        .prop_map(|v| v.iter().map(|(x, y, z)| format!("v {x} {y} {z}")).collect::<Vec<_>>());
    (plain, prop::collection::vec(obj_line(), 0..24), any::<bool>(), prop::option::weighted(0.2, any::<Index>()))
        .prop_map(|(mut lines, more, crlf, cut)| {
            lines.extend(more);
            let mut text = lines.join(if crlf { "\r\n" } else { "\n" }).into_bytes();
            if let Some(cut) = cut {
                text.truncate(cut.index(text.len() + 1));
            }
            text
        })
}

// ---------------------------------------------------------------------------------------------
// glTF

/// Four vertices (48 bytes of f32) then six u16 indices (12 bytes): two triangles.
fn base_bin() -> Vec<u8> {
    let mut b = Vec::new();
    for v in [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.5] {
        b.extend(v.to_le_bytes());
    }
    for i in [0u16, 1, 2, 2, 1, 3] {
        b.extend(i.to_le_bytes());
    }
    b
}

/// A valid document: two placed meshes (one indexed, one sparse-only and non-indexed), a
/// child node, a camera and every optional structure the loader reads.
fn base_doc() -> Value {
    json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0, 1]}],
        "nodes": [
            {"mesh": 0, "name": "quad", "translation": [1.0, 2.0, 3.0], "children": [2]},
            {"camera": 0, "translation": [0.0, 0.0, 5.0], "rotation": [0.0, 0.0, 0.0, 1.0]},
            {"mesh": 1, "scale": [1.0, -1.0, 1.0]}
        ],
        "cameras": [{"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.1}}],
        "meshes": [
            {"primitives": [
                {"attributes": {"POSITION": 0}, "indices": 1, "mode": 4},
                {"attributes": {"POSITION": 0}, "indices": 1, "mode": 5}
            ]},
            {"name": "sparse", "primitives": [{"attributes": {"POSITION": 2}}]}
        ],
        "buffers": [{"byteLength": 60}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 48, "byteStride": 12},
            {"buffer": 0, "byteOffset": 48, "byteLength": 12}
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
             "min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 0.5]},
            {"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"},
            {"componentType": 5126, "count": 3, "type": "VEC3",
             "min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 0.0],
             "sparse": {"count": 2,
                        "indices": {"bufferView": 1, "byteOffset": 2, "componentType": 5123},
                        "values": {"bufferView": 0, "byteOffset": 12}}}
        ]
    })
}

/// The places a mutation can change.
const PATHS: &[&str] = &[
    "accessors.0.count",
    "accessors.0.byteOffset",
    "accessors.0.bufferView",
    "accessors.0.componentType",
    "accessors.0.type",
    "accessors.0.normalized",
    "accessors.1.count",
    "accessors.1.byteOffset",
    "accessors.1.componentType",
    "accessors.1.type",
    "accessors.1.bufferView",
    "accessors.2.count",
    "accessors.2.componentType",
    "accessors.2.sparse.count",
    "accessors.2.sparse.indices.byteOffset",
    "accessors.2.sparse.indices.componentType",
    "accessors.2.sparse.indices.bufferView",
    "accessors.2.sparse.values.byteOffset",
    "accessors.2.sparse.values.bufferView",
    "accessors.2.bufferView",
    "bufferViews.0.byteOffset",
    "bufferViews.0.byteLength",
    "bufferViews.0.byteStride",
    "bufferViews.0.buffer",
    "bufferViews.1.byteOffset",
    "bufferViews.1.byteLength",
    "bufferViews.1.byteStride",
    "buffers.0.byteLength",
    "buffers.0.uri",
    "meshes.0.primitives.0.mode",
    "meshes.0.primitives.0.indices",
    "meshes.0.primitives.0.attributes.POSITION",
    "meshes.0.primitives.1.mode",
    "meshes.1.primitives.0.mode",
    "meshes.1.primitives.0.indices",
    "nodes.0.children",
    "nodes.0.mesh",
    "nodes.0.matrix",
    "nodes.0.scale",
    "nodes.0.rotation",
    "nodes.0.translation",
    "nodes.1.camera",
    "nodes.1.children",
    "nodes.1.rotation",
    "nodes.2.children",
    "nodes.2.matrix",
    "nodes.2.skin",
    "scene",
    "scenes.0.nodes",
    "scenes",
    "cameras.0.type",
    "cameras.0.perspective.yfov",
    "cameras.0.perspective",
    "extensionsUsed",
    "extensionsRequired",
    "asset.version",
];

fn json_value() -> impl Strategy<Value = Value> {
    let number = prop_oneof![
        select(vec![
            0i64,
            1,
            2,
            3,
            4,
            5,
            6,
            7,
            8,
            9,
            11,
            12,
            13,
            16,
            24,
            36,
            47,
            48,
            59,
            60,
            61,
            64,
            252,
            255,
            256,
            5120,
            5121,
            5122,
            5123,
            5125,
            5126,
            65535,
            65536,
            2147483647,
            2147483648,
            4294967295,
            4294967296,
            1 << 40,
            1 << 53,
            i64::MAX,
            -1,
            -4,
        ])
        .prop_map(Value::from),
        Just(Value::from(u64::MAX)),
        Just(Value::from(u64::MAX / 24)),
        Just(Value::from(usize::MAX / 2)),
        (-1e6..1e6f64).prop_map(Value::from),
        select(vec![0.5f64, -0.0, 1e308, -1e308, 1e-310, 3.25]).prop_map(Value::from),
    ];
    let leaf = prop_oneof![
        6 => number.clone(),
        1 => select(vec![
            "VEC3", "VEC2", "VEC4", "SCALAR", "MAT4", "MAT2", "x", "", "2.0", "1.0", "orthographic", "perspective",
            "missing.bin", "buf.bin", "../buf.bin", "data:application/octet-stream;base64,AAAA",
            "data:application/octet-stream;base64,@@@", "data:,", "data:nocomma", "http://example.invalid/b.bin",
            "%zz", "dir/", "KHR_texture_transform", "KHR_draco_mesh_compression",
        ])
        .prop_map(Value::from),
        1 => any::<bool>().prop_map(Value::from),
        1 => Just(Value::Null),
    ];
    let nested = leaf.clone().prop_recursive(2, 20, 16, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..17).prop_map(Value::from),
            prop::collection::vec(((0usize..3).prop_map(|i| ["yfov", "xmag", "nodes"][i]), inner), 0..3)
                .prop_map(|kv| Value::Object(kv.into_iter().map(|(k, v)| (k.to_string(), v)).collect()),),
        ]
    });
    prop_oneof![8 => leaf, 1 => nested]
}

fn set_path(doc: &mut Value, path: &str, value: Option<Value>) {
    let mut cur = doc;
    let parts: Vec<&str> = path.split('.').collect();
    for (k, part) in parts.iter().enumerate() {
        let last = k + 1 == parts.len();
        let next = match cur {
            Value::Object(map) => {
                if last {
                    match value {
                        Some(v) => {
                            map.insert(part.to_string(), v);
                        }
                        None => {
                            map.remove(*part);
                        }
                    }
                    return;
                }
                map.get_mut(*part)
            }
            Value::Array(list) => {
                let Ok(i) = part.parse::<usize>() else { return };
                if last {
                    if let (Some(slot), Some(v)) = (list.get_mut(i), value) {
                        *slot = v;
                    }
                    return;
                }
                list.get_mut(i)
            }
            _ => None,
        };
        match next {
            Some(n) => cur = n,
            None => return,
        }
    }
}

#[derive(Clone, Copy, Debug)]
enum Container {
    /// `.gltf` with the buffer as a `data:` URI.
    DataUri,
    /// `.gltf` with the buffer in `buf.bin` beside it.
    External,
    /// `.glb`.
    Glb,
}

#[derive(Clone, Debug)]
enum ByteEdit {
    Flip(Index, u8),
    Truncate(Index),
    Insert(Index, Vec<u8>),
    /// A little-endian u32 written over four bytes (GLB lengths, chunk types, counts).
    Word(Index, u32),
}

fn byte_edit() -> impl Strategy<Value = ByteEdit> {
    prop_oneof![
        3 => (any::<Index>(), 1u8..=255).prop_map(|(i, x)| ByteEdit::Flip(i, x)),
        1 => any::<Index>().prop_map(ByteEdit::Truncate),
        1 => (any::<Index>(), prop::collection::vec(any::<u8>(), 1..8)).prop_map(|(i, b)| ByteEdit::Insert(i, b)),
        2 => (any::<Index>(), prop_oneof![
            select(vec![0u32, 1, 2, 3, 12, 19, 20, 0x4E4F534A, 0x004E4942, 0x7FFF_FFFF, 0xFFFF_FFFF]),
            any::<u32>(),
        ]).prop_map(|(i, w)| ByteEdit::Word(i, w)),
    ]
}

fn apply_bytes(bytes: &mut Vec<u8>, e: &ByteEdit) {
    let n = bytes.len();
    if n == 0 {
        return;
    }
    match e {
        ByteEdit::Flip(i, x) => bytes[i.index(n)] ^= x,
        ByteEdit::Truncate(i) => bytes.truncate(i.index(n)),
        ByteEdit::Insert(i, b) => {
            let a = i.index(n + 1);
            bytes.splice(a..a, b.iter().copied());
        }
        ByteEdit::Word(i, w) => {
            let a = i.index(n);
            for (k, b) in w.to_le_bytes().into_iter().enumerate() {
                if let Some(slot) = bytes.get_mut(a + k) {
                    *slot = b;
                }
            }
        }
    }
}

fn base64(bytes: &[u8]) -> String {
    data_encoding::BASE64.encode(bytes)
}

/// A GLB of `json` and `bin`, the binary chunk padded to 4 bytes as the format wants.
fn glb(json: &[u8], bin: &[u8]) -> Vec<u8> {
    let mut bin = bin.to_vec();
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    common::glb(json, &bin)
}

#[derive(Clone, Debug)]
struct GltfCase {
    edits: Vec<(&'static str, Option<Value>)>,
    bin_edits: Vec<ByteEdit>,
    container: Container,
    file_edits: Vec<ByteEdit>,
    up: bool,
}

fn gltf_case() -> impl Strategy<Value = GltfCase> {
    (
        prop::collection::vec((select(PATHS), prop::option::weighted(0.85, json_value())), 0..5),
        prop::collection::vec(byte_edit(), 0..3),
        prop_oneof![Just(Container::DataUri), Just(Container::External), Just(Container::Glb)],
        prop_oneof![3 => Just(Vec::new()), 1 => prop::collection::vec(byte_edit(), 1..4)],
        any::<bool>(),
    )
        .prop_map(|(edits, bin_edits, container, file_edits, up)| GltfCase {
            edits,
            bin_edits,
            container,
            file_edits,
            up,
        })
}

/// Writes the case into `dir`; returns the model's path.
fn write_gltf(dir: &Path, c: &GltfCase) -> std::path::PathBuf {
    let mut bin = base_bin();
    for e in &c.bin_edits {
        apply_bytes(&mut bin, e);
    }
    let mut doc = base_doc();
    match c.container {
        Container::DataUri => {
            set_path(
                &mut doc,
                "buffers.0.uri",
                Some(Value::from(format!("data:application/octet-stream;base64,{}", base64(&bin)))),
            );
        }
        Container::External => {
            std::fs::write(dir.join("buf.bin"), &bin).unwrap();
            set_path(&mut doc, "buffers.0.uri", Some(Value::from("buf.bin")));
        }
        Container::Glb => {}
    }
    for (path, value) in &c.edits {
        set_path(&mut doc, path, value.clone());
    }
    let json = serde_json::to_vec(&doc).unwrap();
    let (name, mut bytes) = match c.container {
        Container::Glb => ("m.glb", glb(&json, &bin)),
        _ => ("m.gltf", json),
    };
    for e in &c.file_edits {
        apply_bytes(&mut bytes, e);
    }
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

#[test]
fn random_obj_never_panics() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.obj");
    let counts = Counts::default();
    let start = std::time::Instant::now();
    let mut runner = runner(30_000, 21);
    let cases = runner.config().cases;
    let result = runner.run(&(obj_text(), any::<bool>()), |(text, up)| {
        std::fs::write(&path, &text).unwrap();
        counts.check(&path, &load(&path, up))
    });
    counts.report("fuzz_load obj", cases, start);
    result.unwrap();
}

#[test]
fn mutated_gltf_never_panics() {
    let dir = tempfile::tempdir().unwrap();
    // The unmutated model loads, in each container.
    for container in [Container::DataUri, Container::External, Container::Glb] {
        let c = GltfCase { edits: Vec::new(), bin_edits: Vec::new(), container, file_edits: Vec::new(), up: false };
        let path = write_gltf(dir.path(), &c);
        let scene = load(&path, false).unwrap_or_else(|e| panic!("{container:?}: {}", e.message));
        assert_eq!(scene.objects.len(), 2, "{container:?}");
        assert_eq!(scene.cameras.len(), 1, "{container:?}");
    }
    let counts = Counts::default();
    let start = std::time::Instant::now();
    let mut runner = runner(30_000, 22);
    let cases = runner.config().cases;
    let result = runner.run(&gltf_case(), |c| {
        let path = write_gltf(dir.path(), &c);
        counts.check(&path, &load(&path, c.up))
    });
    counts.report("fuzz_load gltf", cases, start);
    result.unwrap();
}

// ---------------------------------------------------------------------------------------------
// Animated glTF

/// The blocks of the animated model's buffer, in order: name, accessor JSON (without its view),
/// and the bytes.
fn animated_blocks() -> Vec<(Value, Vec<u8>)> {
    let f = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    let h = std::f32::consts::FRAC_1_SQRT_2;
    let mut ibm = glam::Mat4::IDENTITY.to_cols_array().to_vec();
    ibm.extend(glam::Mat4::from_translation(glam::Vec3::X).inverse().to_cols_array());
    let mut cubic = Vec::new();
    for v in [[0.0f32, 0.0, 0.0], [0.0, 0.0, 5.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 6.0], [0.0, 0.0, 0.0]] {
        cubic.extend(v);
    }
    let acc = |ty: &str, ct: u32, count: usize| json!({"componentType": ct, "count": count, "type": ty});
    let mut pos = acc("VEC3", 5126, 4);
    pos["min"] = json!([0.0, 0.0, 0.0]);
    pos["max"] = json!([2.0, 1.0, 0.0]);
    vec![
        (pos, f(&[0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 1.0, 0.0, 2.0, 1.0, 0.0])),
        (acc("SCALAR", 5123, 6), [0u16, 1, 2, 2, 1, 3].iter().flat_map(|i| i.to_le_bytes()).collect()),
        (acc("SCALAR", 5126, 2), f(&[0.0, 1.0])),
        (acc("VEC3", 5126, 2), f(&[0.0, 0.0, 0.0, 0.0, 1.0, 0.0])),
        (acc("VEC4", 5126, 2), f(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, h, h])),
        (acc("SCALAR", 5126, 2), f(&[0.0, 1.0])),
        (acc("VEC4", 5121, 4), vec![0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0]),
        (acc("VEC4", 5126, 4), f(&[1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.5, 0.5, 0.0, 0.0])),
        (acc("MAT4", 5126, 2), f(&ibm)),
        (acc("VEC3", 5126, 4), f(&[0.0, 0.0, 1.0].repeat(4))),
        (acc("VEC3", 5126, 6), f(&cubic)),
    ]
}

/// The animated model's buffer and a valid document for it: a skinned, morphed quad (node 0)
/// on two joints (nodes 1 and 2) and a camera (node 3), all moved by animation 0.
fn animated_base() -> (Vec<u8>, Value) {
    let mut bin = Vec::new();
    let (mut views, mut accessors) = (Vec::new(), Vec::new());
    for (i, (mut accessor, bytes)) in animated_blocks().into_iter().enumerate() {
        views.push(json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len()}));
        bin.extend(bytes);
        accessor["bufferView"] = json!(i);
        accessors.push(accessor);
    }
    let sampler = |input: usize, output: usize, interpolation: &str| json!({"input": input, "output": output, "interpolation": interpolation});
    let channel =
        |sampler: usize, node: usize, path: &str| json!({"sampler": sampler, "target": {"node": node, "path": path}});
    let doc = json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0, 1, 3]}],
        "nodes": [
            {"mesh": 0, "skin": 0, "name": "quad"},
            {"children": [2]},
            {"translation": [1.0, 0.0, 0.0]},
            {"camera": 0, "translation": [0.0, 0.0, 5.0]}
        ],
        "cameras": [{"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.1}}],
        "skins": [{"joints": [1, 2], "inverseBindMatrices": 8}],
        "meshes": [{"weights": [0.5], "primitives": [{
            "attributes": {"POSITION": 0, "JOINTS_0": 6, "WEIGHTS_0": 7}, "indices": 1, "targets": [{"POSITION": 9}]
        }]}],
        "animations": [{"name": "move",
            "samplers": [sampler(2, 3, "LINEAR"), sampler(2, 4, "LINEAR"), sampler(2, 5, "STEP"), sampler(2, 10, "CUBICSPLINE")],
            "channels": [channel(0, 1, "translation"), channel(1, 2, "rotation"), channel(2, 0, "weights"), channel(3, 3, "translation")]
        }],
        "buffers": [{"byteLength": bin.len()}],
        "bufferViews": views,
        "accessors": accessors,
    });
    (bin, doc)
}

/// The places a mutation of the animated model can change.
const ANIMATED_PATHS: &[&str] = &[
    "accessors.2.count",
    "accessors.2.componentType",
    "accessors.2.type",
    "accessors.3.count",
    "accessors.3.type",
    "accessors.4.componentType",
    "accessors.4.normalized",
    "accessors.4.count",
    "accessors.5.count",
    "accessors.5.componentType",
    "accessors.6.componentType",
    "accessors.6.type",
    "accessors.6.count",
    "accessors.7.componentType",
    "accessors.7.normalized",
    "accessors.7.count",
    "accessors.8.count",
    "accessors.8.type",
    "accessors.9.count",
    "accessors.9.bufferView",
    "accessors.10.count",
    "animations.0.samplers.0.interpolation",
    "animations.0.samplers.1.interpolation",
    "animations.0.samplers.2.interpolation",
    "animations.0.samplers.3.interpolation",
    "animations.0.samplers.1.input",
    "animations.0.samplers.1.output",
    "animations.0.samplers.2.output",
    "animations.0.channels.0.target.node",
    "animations.0.channels.1.target.path",
    "animations.0.channels.2.target.node",
    "animations.0.channels.2.target.path",
    "animations.0.channels.3.sampler",
    "animations.0.channels",
    "animations.0.samplers",
    "skins.0.joints",
    "skins.0.inverseBindMatrices",
    "nodes.0.skin",
    "nodes.0.weights",
    "nodes.1.children",
    "nodes.2.children",
    "nodes.2.matrix",
    "meshes.0.weights",
    "meshes.0.primitives.0.targets",
    "meshes.0.primitives.0.attributes.JOINTS_0",
    "meshes.0.primitives.0.attributes.WEIGHTS_0",
    "meshes.0.primitives.0.attributes.JOINTS_1",
    "bufferViews.2.byteLength",
    "bufferViews.4.byteOffset",
    "bufferViews.8.byteLength",
];

fn animated_value() -> impl Strategy<Value = Value> {
    prop_oneof![
        4 => json_value(),
        1 => select(vec!["LINEAR", "STEP", "CUBICSPLINE", "translation", "rotation", "scale", "weights", "MAT4"])
            .prop_map(Value::from),
        1 => prop::collection::vec((0u8..5).prop_map(Value::from), 0..4).prop_map(Value::from),
    ]
}

#[derive(Clone, Debug)]
struct AnimatedCase {
    edits: Vec<(&'static str, Option<Value>)>,
    bin_edits: Vec<ByteEdit>,
    glb: bool,
    time: f64,
    after_end: AfterEnd,
}

fn animated_case() -> impl Strategy<Value = AnimatedCase> {
    (
        prop::collection::vec((select(ANIMATED_PATHS), prop::option::weighted(0.85, animated_value())), 0..4),
        prop::collection::vec(byte_edit(), 0..3),
        any::<bool>(),
        prop_oneof![3 => -1.0..3.0f64, 1 => select(vec![0.0, 1.0, -1e300, 1e300, 0.5, 1e-300])],
        prop_oneof![Just(AfterEnd::Loop), Just(AfterEnd::Hold)],
    )
        .prop_map(|(edits, bin_edits, glb, time, after_end)| AnimatedCase {
            edits,
            bin_edits,
            glb,
            time,
            after_end,
        })
}

fn write_animated(dir: &Path, c: &AnimatedCase) -> std::path::PathBuf {
    let (mut bin, mut doc) = animated_base();
    for e in &c.bin_edits {
        apply_bytes(&mut bin, e);
    }
    if !c.glb {
        set_path(
            &mut doc,
            "buffers.0.uri",
            Some(Value::from(format!("data:application/octet-stream;base64,{}", base64(&bin)))),
        );
    }
    for (path, value) in &c.edits {
        set_path(&mut doc, path, value.clone());
    }
    let json = serde_json::to_vec(&doc).unwrap();
    let (name, bytes) = if c.glb { ("a.glb", glb(&json, &bin)) } else { ("a.gltf", json) };
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

fn load_animated(path: &Path, time: f64, after_end: AfterEnd) -> Result<Scene, StageError> {
    let ctx = Context::detached("fuzz", path.parent().unwrap());
    let playback = Playback { animation: AnimationRef::Index(0), after_end, time };
    load_scene_at(&ctx, path, UpAxis::Y, Some(&playback))
}

#[test]
fn mutated_animated_gltf_never_panics() {
    let dir = tempfile::tempdir().unwrap();
    // The unmutated model plays, in both containers, and moves.
    for glb in [false, true] {
        let c = AnimatedCase { edits: Vec::new(), bin_edits: Vec::new(), glb, time: 0.0, after_end: AfterEnd::Loop };
        let path = write_animated(dir.path(), &c);
        let at =
            |t: f64| load_animated(&path, t, AfterEnd::Hold).unwrap_or_else(|e| panic!("glb {glb}: {}", e.message));
        let (a, b) = (at(0.0), at(1.0));
        assert_eq!(a.cameras.len(), 1);
        assert_ne!(a.objects[0].positions, b.objects[0].positions, "glb {glb}: the skin moves");
        assert_ne!(a.cameras[0].eye, b.cameras[0].eye, "glb {glb}: the camera moves");
    }
    let counts = Counts::default();
    let start = std::time::Instant::now();
    let mut runner = runner(10_000, 23);
    let cases = runner.config().cases;
    let result = runner.run(&animated_case(), |c| {
        let path = write_animated(dir.path(), &c);
        counts.check(&path, &load_animated(&path, c.time, c.after_end))
    });
    counts.report("fuzz_load animated gltf", cases, start);
    result.unwrap();
}
