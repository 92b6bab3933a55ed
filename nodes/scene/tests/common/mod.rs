//! Helpers shared by the integration tests: where the real models are, and summaries of
//! stage outputs for snapshots.
#![allow(dead_code)]

use std::path::Path;

use regionink_core::{Buffers, Context, Scene};
use serde_json::{Value, json};

#[allow(unused_imports)]
pub use regionink_scene::reference::{freestyle_dir, models_dir};

pub fn ctx(dir: &Path) -> Context {
    Context::detached("test", dir)
}

/// Rounds to 4 decimals, without negative zero.
pub fn r4(x: f64) -> f64 {
    let r = (x * 1e4).round() / 1e4;
    if r == 0.0 { 0.0 } else { r }
}

pub fn v4(v: [f64; 3]) -> Value {
    json!([r4(v[0]), r4(v[1]), r4(v[2])])
}

/// Counts, names and bounds of a scene.
pub fn scene_summary(scene: &Scene) -> Value {
    let (lo, hi) = scene.bounds().expect("non-empty scene");
    json!({
        "objects": scene.objects.iter().map(|o| json!({
            "name": o.name, "triangles": o.triangles.len(), "vertices": o.positions.len(),
        })).collect::<Vec<_>>(),
        "triangles": scene.triangle_count(),
        "vertices": scene.vertex_count(),
        "bounds_min": v4(lo.as_dvec3().to_array()),
        "bounds_max": v4(hi.as_dvec3().to_array()),
        "cameras": scene.cameras.iter().map(|c| json!({
            "name": c.name, "eye": v4(c.eye.to_array()), "forward": v4(c.forward.to_array()),
            "up": v4(c.up.to_array()), "yfov_deg": c.yfov_deg.map(r4),
        })).collect::<Vec<_>>(),
    })
}

/// The object buffer sampled at the centres of a 32 x 18 grid: `.` background, else the object
/// index (0-9, then a-z) of the visible object.
pub fn ascii_objects(b: &Buffers) -> Vec<String> {
    let (w, h) = (b.width as usize, b.height as usize);
    (0..18)
        .map(|gy| {
            (0..32)
                .map(|gx| {
                    let x = (gx * w + w / 2) / 32;
                    let y = (gy * h + h / 2) / 18;
                    match b.object[y * w + x] {
                        0 => '.',
                        o => char::from_digit((o - 1) % 36, 36).unwrap_or('#'),
                    }
                })
                .collect()
        })
        .collect()
}

/// Buffer statistics: size, coverage, depth range, pixels per object, mean depth, a hash of the
/// object ids and the 32 x 18 object raster.
pub fn buffer_summary(b: &Buffers) -> Value {
    let n = b.object.len();
    let covered = b.object.iter().filter(|&&o| o != 0).count();
    let mut per_object = std::collections::BTreeMap::new();
    for &o in &b.object {
        if o != 0 {
            *per_object.entry(o - 1).or_insert(0usize) += 1;
        }
    }
    let mean_depth = b.depth.iter().filter(|d| d.is_finite()).map(|&d| d as f64).sum::<f64>() / covered.max(1) as f64;
    // Hash of the object ids only (integers; float rasters are compared in the tests).
    let bytes: Vec<u8> = b.object.iter().flat_map(|o| o.to_le_bytes()).collect();
    json!({
        "width": b.width, "height": b.height, "scale": b.scale,
        "coverage": r4(covered as f64 / n as f64),
        "depth_range": [r4(b.depth_range[0] as f64), r4(b.depth_range[1] as f64)],
        "mean_depth": r4(mean_depth),
        "pixels_per_object": per_object.iter().map(|(k, v)| (k.to_string(), json!(v))).collect::<serde_json::Map<_, _>>(),
        "object_ids_blake3": regionink_core::hex(&regionink_core::hash_bytes(&bytes))[..16].to_string(),
        "objects_32x18": ascii_objects(b),
    })
}

/// A GLB container of `json` (padded with spaces to 4 bytes) and the binary chunk `bin` as given
/// (unpadded, so a test can make it malformed).
pub fn glb(json: &[u8], bin: &[u8]) -> Vec<u8> {
    let mut j = json.to_vec();
    while !j.len().is_multiple_of(4) {
        j.push(b' ');
    }
    let total = 12 + 8 + j.len() + 8 + bin.len();
    let mut out = b"glTF".to_vec();
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((j.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(&j);
    out.extend((bin.len() as u32).to_le_bytes());
    out.extend(b"BIN\0");
    out.extend(bin);
    out
}
