//! Materials through `load_mesh` and `render_buffers`: glTF base colour factors and textures
//! (sampler filter and wrap, KHR_texture_transform, UV sets) on small files written here, OBJ
//! `.mtl` libraries with `Kd` and `map_Kd` (read through the Context, errors located), and the
//! albedo and material-id buffers, perspective-correct, on those and on the real models.

mod common;

use std::path::{Path, PathBuf};

use glam::DVec3;
use regionink_core::{Buffers, Camera, Context, Filter, Scene, Wrap};
use regionink_scene::load_mesh::{UpAxis, load_scene};
use regionink_scene::rasterize_scene;
use serde_json::{Value as Json, json};

/// A PNG of `w` x `h` RGBA texels.
fn png(w: u32, h: u32, texel: impl Fn(u32, u32) -> [u8; 4]) -> Vec<u8> {
    let img = image::RgbaImage::from_fn(w, h, |x, y| image::Rgba(texel(x, y)));
    let mut out = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png).unwrap();
    out
}

/// 2 x 2 texels: red, green / blue, white (sRGB 255s, so linear 1.0 too).
const QUADRANTS: [[u8; 4]; 4] = [[255, 0, 0, 255], [0, 255, 0, 255], [0, 0, 255, 255], [255, 255, 255, 255]];

fn quadrants_png() -> Vec<u8> {
    png(2, 2, |x, y| QUADRANTS[(y * 2 + x) as usize])
}

fn b64(bytes: &[u8]) -> String {
    data_encoding::BASE64.encode(bytes)
}

/// A glTF of one quad in the plane `z = 0` from (-1, -1) to (1, 1) (its top edge at `top_z`
/// in depth), UVs (0, 0) at the top left to (1, 1) at the bottom right, textured with the
/// quadrants image through `texture_info` and `sampler`.
fn quad_gltf(dir: &Path, top_z: f32, texture_info: Json, sampler: Json) -> PathBuf {
    let positions: [f32; 12] = [-1.0, -1.0, 0.0, 1.0, -1.0, 0.0, 1.0, 1.0, top_z, -1.0, 1.0, top_z];
    let uvs: [f32; 8] = [0.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0];
    let indices: [u16; 6] = [0, 1, 2, 0, 2, 3];
    let mut bin: Vec<u8> = positions.iter().flat_map(|v| v.to_le_bytes()).collect();
    bin.extend(uvs.iter().flat_map(|v| v.to_le_bytes()));
    bin.extend(indices.iter().flat_map(|v| v.to_le_bytes()));
    // A second UV set, all at the image's top-right texel (green), after the indices.
    bin.extend([0.9f32, 0.1, 0.9, 0.1, 0.9, 0.1, 0.9, 0.1].iter().flat_map(|v| v.to_le_bytes()));
    let doc = json!({
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_texture_transform"],
        "buffers": [{"byteLength": bin.len(), "uri": format!("data:application/octet-stream;base64,{}", b64(&bin))}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 48},
            {"buffer": 0, "byteOffset": 48, "byteLength": 32},
            {"buffer": 0, "byteOffset": 80, "byteLength": 12},
            {"buffer": 0, "byteOffset": 92, "byteLength": 32},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
             "min": [-1.0, -1.0, top_z.min(0.0)], "max": [1.0, 1.0, top_z.max(0.0)]},
            {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
            {"bufferView": 2, "componentType": 5123, "count": 6, "type": "SCALAR"},
            {"bufferView": 3, "componentType": 5126, "count": 4, "type": "VEC2"},
        ],
        "images": [{"uri": format!("data:image/png;base64,{}", b64(&quadrants_png()))}],
        "samplers": [sampler],
        "textures": [{"source": 0, "sampler": 0}],
        "materials": [{"name": "paint", "pbrMetallicRoughness": {
            "baseColorFactor": [0.5, 1.0, 1.0, 1.0], "baseColorTexture": texture_info}}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1, "TEXCOORD_1": 3}, "indices": 2, "material": 0}]}],
        "nodes": [{"mesh": 0}],
    });
    let path = dir.join("quad.gltf");
    std::fs::write(&path, doc.to_string()).unwrap();
    path
}

fn front_camera(size: u32) -> Camera {
    Camera::look_at(DVec3::new(0.0, 0.0, 3.0), DVec3::ZERO, DVec3::Y, 60.0, size, size).unwrap()
}

fn load(path: &Path) -> (Scene, Context) {
    let ctx = common::ctx(path.parent().unwrap());
    let scene = load_scene(&ctx, path, UpAxis::Y).unwrap();
    (scene, ctx)
}

fn albedo(b: &Buffers, x: u32, y: u32) -> [f32; 3] {
    b.albedo_at((y * b.width + x) as usize)
}

fn close(a: [f32; 3], b: [f32; 3]) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-3)
}

#[test]
fn a_gltf_texture_is_sampled_with_its_factor_sampler_and_transform() {
    let dir = tempfile::tempdir().unwrap();
    let nearest_clamp = json!({"magFilter": 9728, "minFilter": 9728, "wrapS": 33071, "wrapT": 33071});
    let path = quad_gltf(dir.path(), 0.0, json!({"index": 0}), nearest_clamp.clone());
    let (scene, _) = load(&path);
    let m = &scene.materials[0];
    assert_eq!((m.name.as_str(), m.base_colour), ("paint", [0.5, 1.0, 1.0, 1.0]));
    let t = m.texture.as_ref().unwrap();
    assert_eq!(
        (t.sampler.mag, t.sampler.wrap_s, t.sampler.wrap_t),
        (Filter::Nearest, Wrap::ClampToEdge, Wrap::ClampToEdge)
    );
    assert_eq!(scene.objects[0].triangle_materials, [0, 0]);
    assert_eq!((scene.textures[0].width, scene.textures[0].height), (2, 2));

    // Seen from the front, each quarter of the quad shows its texel times the factor.
    let b = rasterize_scene(&common::ctx(dir.path()), &scene, &front_camera(64), 1.0).unwrap();
    assert_eq!((b.albedo.len(), b.material.len()), (64 * 64, 64 * 64));
    let (lo, hi) = (24, 40); // inside the quad's quarters, away from the texel edges
    assert!(close(albedo(&b, lo, lo), [0.5, 0.0, 0.0]), "{:?}", albedo(&b, lo, lo)); // red, halved
    assert!(close(albedo(&b, hi, lo), [0.0, 1.0, 0.0]));
    assert!(close(albedo(&b, lo, hi), [0.0, 0.0, 1.0]));
    assert!(close(albedo(&b, hi, hi), [0.5, 1.0, 1.0]));
    assert_eq!(b.material[(lo * 64 + lo) as usize], 1);
    assert_eq!((albedo(&b, 0, 0), b.material[0]), ([0.0; 3], 0), "background");

    // KHR_texture_transform: u shifted by half the image, repeating: the quarters swap sides.
    let shifted = json!({"index": 0, "extensions": {"KHR_texture_transform": {"offset": [0.5, 0.0]}}});
    let path = quad_gltf(dir.path(), 0.0, shifted, json!({"magFilter": 9728, "minFilter": 9728}));
    let (scene, _) = load(&path);
    let b = rasterize_scene(&common::ctx(dir.path()), &scene, &front_camera(64), 1.0).unwrap();
    assert!(close(albedo(&b, lo, lo), [0.0, 1.0, 0.0]), "{:?}", albedo(&b, lo, lo));
    assert!(close(albedo(&b, hi, lo), [0.5, 0.0, 0.0]));

    // The texture names UV set 1 (all at the top-right texel): green everywhere; the
    // extension's own texCoord overrides the texture's.
    let set1 = json!({"index": 0, "texCoord": 1});
    let path = quad_gltf(dir.path(), 0.0, set1, json!({"magFilter": 9728, "minFilter": 9728}));
    let (scene, _) = load(&path);
    let b = rasterize_scene(&common::ctx(dir.path()), &scene, &front_camera(64), 1.0).unwrap();
    assert!(close(albedo(&b, lo, lo), [0.0, 1.0, 0.0]) && close(albedo(&b, hi, hi), [0.0, 1.0, 0.0]));
    let back_to_0 = json!({"index": 0, "texCoord": 1, "extensions": {"KHR_texture_transform": {"texCoord": 0}}});
    let path = quad_gltf(dir.path(), 0.0, back_to_0, json!({"magFilter": 9728, "minFilter": 9728}));
    let (scene, _) = load(&path);
    let b = rasterize_scene(&common::ctx(dir.path()), &scene, &front_camera(64), 1.0).unwrap();
    assert!(close(albedo(&b, lo, lo), [0.5, 0.0, 0.0]));

    // Bilinear at the quad's centre: the mean of the four texels.
    let path = quad_gltf(dir.path(), 0.0, json!({"index": 0}), json!({"magFilter": 9729}));
    let (scene, _) = load(&path);
    let cam = Camera::look_at(DVec3::new(0.0, 0.0, 3.0), DVec3::ZERO, DVec3::Y, 60.0, 65, 65).unwrap();
    let b = rasterize_scene(&common::ctx(dir.path()), &scene, &cam, 1.0).unwrap();
    let mid = albedo(&b, 32, 32);
    assert!((mid[0] - 0.25).abs() < 0.02 && (mid[1] - 0.5).abs() < 0.02, "{mid:?}");
}

#[test]
fn albedo_is_perspective_correct() {
    // The quad's top edge leans away (z = -4): the row where v = 0.5 (world y = 0 at z = -2) is
    // not the middle of its screen extent, as an affine interpolation would put it.
    let dir = tempfile::tempdir().unwrap();
    let sampler = json!({"magFilter": 9728, "minFilter": 9728, "wrapS": 33071, "wrapT": 33071});
    let path = quad_gltf(dir.path(), -4.0, json!({"index": 0}), sampler);
    let (scene, _) = load(&path);
    let size = 200u32;
    let cam = front_camera(size);
    let b = rasterize_scene(&common::ctx(dir.path()), &scene, &cam, 1.0).unwrap();
    let k = cam.focal_px();
    let row_of = |y: f64, z: f64| f64::from(size) / 2.0 - k * y / (3.0 - z);
    let boundary = row_of(0.0, -2.0); // world (x, 0, -2): where v crosses 0.5
    let x = size / 2 - 20; // left half: red above the boundary, blue below
    for y in 0..size {
        let i = (y * size + x) as usize;
        if b.is_background(i) || (f64::from(y) + 0.5 - boundary).abs() < 1.5 {
            continue;
        }
        let want = if f64::from(y) + 0.5 < boundary { [0.5, 0.0, 0.0] } else { [0.0, 0.0, 1.0] };
        assert!(close(albedo(&b, x, y), want), "row {y} (boundary {boundary:.1}): {:?}", albedo(&b, x, y));
    }
    let top = row_of(1.0, -4.0);
    let bottom = row_of(-1.0, 0.0);
    assert!((boundary - (top + bottom) / 2.0).abs() > 10.0, "the test must tell perspective from affine");
}

#[test]
fn obj_materials_come_from_its_mtl_library() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::create_dir(d.join("tex")).unwrap();
    // 8 x 8 texels in four single-coloured quarters (OBJ textures are read bilinearly).
    std::fs::write(d.join("tex/q.png"), png(8, 8, |x, y| QUADRANTS[((y / 4) * 2 + x / 4) as usize])).unwrap();
    std::fs::write(d.join("two.mtl"), "newmtl plain\nKd 0.2 0.4 0.6\n\nnewmtl textured\nKd 1 1 1\nmap_Kd tex/q.png\n")
        .unwrap();
    // Two unit squares side by side sharing an edge; the right one textured. The shared edge's
    // vertices have different texture coordinates on each side: they are split there.
    let obj = "mtllib two.mtl\n\
        v -1 -1 0\nv 0 -1 0\nv 0 1 0\nv -1 1 0\nv 1 -1 0\nv 1 1 0\n\
        vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n\
        usemtl plain\nf 1 2 3 4\n\
        usemtl textured\nf 2/1 5/2 6/3 3/4\n";
    std::fs::write(d.join("two.obj"), obj).unwrap();
    let (scene, ctx) = load(&d.join("two.obj"));
    let names: Vec<&str> = scene.materials.iter().map(|m| m.name.as_str()).collect();
    assert_eq!(names, ["plain", "textured", "default"]);
    assert_eq!(scene.materials[0].base_colour, [0.2, 0.4, 0.6, 1.0]);
    assert_eq!(scene.textures.len(), 1);
    let o = &scene.objects[0];
    assert_eq!(o.triangle_materials, [0, 0, 1, 1]);
    assert_eq!(o.positions.len(), 8, "the shared edge is split by its texture coordinates");
    // OBJ's v runs up; textures are read top-down.
    let t = o.triangles[2];
    assert_eq!(o.uvs[t[0] as usize], glam::Vec2::new(0.0, 1.0));
    let reads: Vec<PathBuf> = ctx.records().reads.iter().map(|r| r.path.clone()).collect();
    assert!(
        reads.iter().any(|p| p.ends_with("two.mtl")) && reads.iter().any(|p| p.ends_with("tex/q.png")),
        "{reads:?}"
    );

    let cam = Camera::look_at(DVec3::new(0.0, 0.0, 3.0), DVec3::ZERO, DVec3::Y, 60.0, 128, 64).unwrap();
    let b = rasterize_scene(&common::ctx(d), &scene, &cam, 1.0).unwrap();
    // 18.5 pixels per unit: the left square spans x 45..64, the right one 64..82, y 13..51.
    let left = b.albedo_at(32 * 128 + 55);
    assert!(close(left, [0.2, 0.4, 0.6]), "{left:?}");
    // The right square's top-left quarter (uv near 0, 0) is red.
    let i = 18 * 128 + 68;
    assert!(close(b.albedo_at(i), [1.0, 0.0, 0.0]), "{:?}", b.albedo_at(i));
    assert_eq!((b.material[32 * 128 + 55], b.material[i]), (1, 2));
}

#[test]
fn obj_material_problems_are_located() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
    let err = |name: &str, text: &str| {
        std::fs::write(d.join(name), text).unwrap();
        load_scene(&common::ctx(d), &d.join(name), UpAxis::Y).unwrap_err().message
    };
    let e = err("a.obj", &format!("mtllib nowhere.mtl\n{tri}f 1 2 3\n"));
    assert!(e.contains("a.obj:1:8: cannot read material library `nowhere.mtl`"), "{e}");
    std::fs::write(d.join("m.mtl"), "newmtl m\nKd 1 0 0\nmap_Kd missing.png\n").unwrap();
    let e = err("b.obj", &format!("mtllib m.mtl\n{tri}usemtl m\nf 1 2 3\n"));
    assert!(e.contains("missing.png"), "{e}");
    std::fs::write(d.join("ok.mtl"), "newmtl m\nKd 1 0 0\n").unwrap();
    let e = err("c.obj", &format!("mtllib ok.mtl\n{tri}vt 0 0\nf 1/1 2/1 3/7\n"));
    assert!(e.contains("c.obj:6:11: texture index 7 is out of range"), "{e}");
    // An unknown material is a warning, its faces the default.
    std::fs::write(d.join("d.obj"), format!("mtllib ok.mtl\n{tri}usemtl nope\nf 1 2 3\n")).unwrap();
    let ctx = common::ctx(d);
    let scene = load_scene(&ctx, &d.join("d.obj"), UpAxis::Y).unwrap();
    assert_eq!(scene.objects[0].triangle_materials, [1]);
    assert!(ctx.records().warnings.iter().any(|w| w.contains("nope")));
    // Without a library nothing changes: no materials, positions as tobj gave them.
    std::fs::write(d.join("e.obj"), format!("{tri}vt 0 0\nf 1/1 2/1 3/1\n")).unwrap();
    let scene = load_scene(&common::ctx(d), &d.join("e.obj"), UpAxis::Y).unwrap();
    assert!(scene.materials.is_empty() && scene.objects[0].uvs.is_empty());
    assert_eq!(scene.objects[0].positions.len(), 3);
}

#[test]
fn real_models_keep_their_paint() {
    let Some(models) = common::models_dir() else { return };
    // Box: one red material, no texture.
    let (scene, _) = load(&models.join("Box/Box.glb"));
    assert_eq!(scene.materials[0].name, "Red");
    assert_eq!(scene.materials[0].base_colour, [0.8, 0.0, 0.0, 1.0]);
    // Duck: its texture (a yellow duck), minified with NEAREST_MIPMAP_LINEAR's nearest.
    let (scene, _) = load(&models.join("Duck/Duck.glb"));
    let t = scene.materials[0].texture.as_ref().unwrap();
    assert_eq!((t.sampler.min, t.sampler.mag), (Filter::Nearest, Filter::Linear));
    assert_eq!((scene.textures[0].width, scene.textures[0].height), (512, 512));
    let o = &scene.objects[0];
    assert_eq!(o.uvs.len(), o.positions.len());
    let (lo, hi) = scene.bounds().unwrap();
    let c = ((lo + hi) / 2.0).as_dvec3();
    let cam = Camera::look_at(c + DVec3::new(1.5, 0.6, 2.5), c, DVec3::Y, 40.0, 240, 160).unwrap();
    let b = rasterize_scene(&common::ctx(&models), &scene, &cam, 1.0).unwrap();
    let (mut sum, mut n) = ([0.0f64; 3], 0);
    for i in (0..b.object.len()).filter(|&i| !b.is_background(i)) {
        let a = b.albedo_at(i);
        (0..3).for_each(|k| sum[k] += f64::from(a[k]));
        n += 1;
    }
    let mean = sum.map(|s| s / f64::from(n));
    assert!(mean[0] > 0.6 && mean[1] > 0.3 && mean[2] < 0.1, "a yellow duck, got linear {mean:?}");
}
