//! The sinks called directly, as the engine calls them: `write_png`, `write_exr`, `write_json`
//! on synthetic values, read back with independent decoders (the `image` and `exr` crates,
//! serde_json).

use std::path::Path;
use std::sync::Arc;

use glam::DVec3;
use regionink_core::stage::outputs;
use regionink_core::{Buffers, Camera, Context, Image, ImageData, Inputs, Stage, Value};
use regionink_io::write_png::{DEPTH_FAR_GREY, object_colour};
use regionink_io::{
    Channel, ExrCompression, WriteExr, WriteExrParams, WriteJson, WriteJsonParams, WritePng, WritePngParams,
};

/// 3 x 2 buffers: objects 1, 2, 3 and two background pixels.
fn buffers() -> Buffers {
    Buffers {
        width: 3,
        height: 2,
        scale: 1.0,
        depth: vec![0.0, 0.5, f32::INFINITY, 1.0, 0.25, f32::INFINITY],
        depth_range: [2.0, 6.5],
        normal: vec![[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0; 3], [0.0, -1.0, 0.0], [0.5, -0.5, 0.0], [0.0; 3]],
        object: vec![1, 2, 0, 1, 3, 0],
        ..Default::default()
    }
}

fn one(port: &str, value: Value) -> Inputs {
    outputs([(port, value)])
}

fn png_params(path: &str, channel: Channel, scale: f32) -> WritePngParams {
    WritePngParams { path: path.into(), channel, scale }
}

/// Runs write_png and decodes the file: (width, height, channels, samples).
fn write_and_decode_png(dir: &Path, value: Value, p: &WritePngParams) -> (u32, u32, image::ColorType, Vec<u8>) {
    let ctx = Context::detached("png", dir);
    let out = WritePng.run(&ctx, &one("image", value), p).unwrap();
    assert!(out.is_empty(), "sinks have no outputs");
    let path = ctx.resolve(&p.path);
    assert_eq!(ctx.records().writes[0].path, path, "the write goes through the context");
    let img = image::open(&path).unwrap();
    (img.width(), img.height(), img.color(), img.as_bytes().to_vec())
}

#[test]
fn depth_is_grey_near_dark_far_light_background_white() {
    let dir = tempfile::tempdir().unwrap();
    let v = Value::Buffers(Arc::new(buffers()));
    let (w, h, color, px) = write_and_decode_png(dir.path(), v, &png_params("depth.png", Channel::Depth, 1.0));
    assert_eq!((w, h, color), (3, 2, image::ColorType::L8));
    let far = DEPTH_FAR_GREY as u8;
    assert_eq!(px, vec![0, 112, 255, far, 56, 255]);
    assert!(far < 255, "the farthest object stays distinguishable from the background");
}

#[test]
fn normals_are_rgb_half_plus_half_background_white() {
    let dir = tempfile::tempdir().unwrap();
    let v = Value::Buffers(Arc::new(buffers()));
    let (w, h, color, px) = write_and_decode_png(dir.path(), v, &png_params("n.png", Channel::Normal, 1.0));
    assert_eq!((w, h, color), (3, 2, image::ColorType::Rgb8));
    let pixels: Vec<&[u8]> = px.chunks(3).collect();
    assert_eq!(
        pixels,
        [&[128, 128, 255][..], &[255, 128, 128], &[255, 255, 255], &[128, 0, 128], &[191, 64, 128], &[255, 255, 255]]
    );
}

#[test]
fn object_ids_get_palette_colours_background_white() {
    let dir = tempfile::tempdir().unwrap();
    let v = Value::Buffers(Arc::new(buffers()));
    let (_, _, color, px) = write_and_decode_png(dir.path(), v, &png_params("id.png", Channel::Object, 1.0));
    assert_eq!(color, image::ColorType::Rgb8);
    let pixels: Vec<[u8; 3]> = px.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
    let white = [255; 3];
    assert_eq!(pixels, [object_colour(1), object_colour(2), white, object_colour(1), object_colour(3), white]);
    assert!(pixels[0] != pixels[1] && pixels[1] != pixels[4] && pixels[0] != pixels[4]);
    // The palette is part of the output format: pin it.
    let palette: Vec<String> = (1..=8)
        .map(|id| {
            let [r, g, b] = object_colour(id);
            format!("{id}: #{r:02x}{g:02x}{b:02x}")
        })
        .collect();
    insta::assert_snapshot!(palette.join("\n"));
}

#[test]
fn half_scale_box_filters_double_resolution_buffers_to_image_size() {
    // 4 x 2 buffers at scale 2, written at image size (2 x 1).
    let b = Buffers {
        width: 4,
        height: 2,
        scale: 2.0,
        depth: vec![0.0, 0.0, 1.0, f32::INFINITY, 0.0, 0.0, 1.0, f32::INFINITY],
        depth_range: [1.0, 2.0],
        normal: vec![[0.0, 0.0, 1.0]; 8],
        object: vec![1, 1, 2, 0, 1, 1, 2, 0],
        ..Default::default()
    };
    let dir = tempfile::tempdir().unwrap();
    let v = Value::Buffers(Arc::new(b));
    let (w, h, _, px) = write_and_decode_png(dir.path(), v.clone(), &png_params("d.png", Channel::Depth, 0.5));
    assert_eq!((w, h), (2, 1));
    // Left: four near pixels. Right: two far (224) and two background (255) pixels.
    assert_eq!(px, vec![0, ((224.0f64 + 255.0) / 2.0).round() as u8]);
    let (_, _, _, px) = write_and_decode_png(dir.path(), v, &png_params("o.png", Channel::Object, 0.5));
    let c = object_colour(2);
    let mean = |k: usize| ((c[k] as f64 + 255.0) / 2.0).round() as u8;
    assert_eq!(px, [object_colour(1).to_vec(), vec![mean(0), mean(1), mean(2)]].concat());
}

#[test]
fn images_are_written_as_is_and_float_images_mapped_to_grey() {
    let dir = tempfile::tempdir().unwrap();
    let rgba: Vec<u8> = (0..2 * 2 * 4).map(|i| (i * 16 + 3) as u8).collect();
    let v = Value::image(2, 2, ImageData::Rgba8(rgba.clone()));
    let (w, h, color, px) = write_and_decode_png(dir.path(), v, &png_params("rgba.png", Channel::Depth, 1.0));
    assert_eq!((w, h, color, px), (2, 2, image::ColorType::Rgba8, rgba));

    let v = Value::image(3, 2, ImageData::GrayF32(vec![0.0, 0.5, 1.0, -3.0, 7.0, f32::NAN]));
    let (_, _, color, px) = write_and_decode_png(dir.path(), v, &png_params("f.png", Channel::Depth, 1.0));
    assert_eq!(color, image::ColorType::L8);
    assert_eq!(px, vec![0, 128, 255, 0, 255, 255]);
}

#[test]
fn png_output_is_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let ctx = Context::detached("png", dir.path());
    for channel in [Channel::Depth, Channel::Normal, Channel::Object] {
        let p = png_params("a.png", channel, 0.7);
        let v = one("image", Value::Buffers(Arc::new(buffers())));
        WritePng.run(&ctx, &v, &p).unwrap();
        let first = std::fs::read(dir.path().join("a.png")).unwrap();
        WritePng.run(&ctx, &v, &p).unwrap();
        assert_eq!(first, std::fs::read(dir.path().join("a.png")).unwrap(), "{channel:?}");
    }
}

#[test]
fn bad_values_are_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let ctx = Context::detached("png", dir.path());
    let mut b = buffers();
    b.object.pop();
    let err = WritePng
        .run(&ctx, &one("image", Value::Buffers(Arc::new(b))), &png_params("x.png", Channel::Depth, 1.0))
        .unwrap_err();
    let msg = err.message.replace(&dir.path().display().to_string(), "[dir]");
    insta::assert_snapshot!(msg, @"[dir]/x.png: buffers `object` has 5 pixels, expected 6 (3 x 2)");
    assert!(!dir.path().join("x.png").exists());

    let empty = Value::Image(Arc::new(Image { width: 0, height: 0, data: ImageData::Rgba8(vec![]) }));
    let err = WritePng.run(&ctx, &one("image", empty), &png_params("e.png", Channel::Depth, 1.0)).unwrap_err();
    assert!(err.message.ends_with("e.png: empty raster (0 x 0 pixels)"), "{}", err.message);

    // The target is a folder.
    std::fs::create_dir(dir.path().join("taken.png")).unwrap();
    let v = Value::image(1, 1, ImageData::Rgba8(vec![1, 2, 3, 4]));
    let err = WritePng.run(&ctx, &one("image", v), &png_params("taken.png", Channel::Depth, 1.0)).unwrap_err();
    assert!(err.message.contains("taken.png: cannot write"), "{}", err.message);
}

fn read_exr(path: &Path) -> exr::image::Image<exr::image::Layer<exr::image::AnyChannels<exr::image::FlatSamples>>> {
    exr::prelude::read_first_flat_layer_from_file(path).unwrap()
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn exr_of_buffers_is_the_compositor_layout_read_back_with_the_exr_crate() {
    use exr::image::FlatSamples;
    use exr::meta::attribute::AttributeValue;
    let dir = tempfile::tempdir().unwrap();
    let ctx = Context::detached("exr", dir.path());
    let b = buffers();
    for compression in [ExrCompression::Zip, ExrCompression::None] {
        let p = WriteExrParams { path: "out/buffers.exr".into(), compression };
        WriteExr.run(&ctx, &one("image", Value::Buffers(Arc::new(b.clone()))), &p).unwrap();
        let image = read_exr(&dir.path().join("out/buffers.exr"));
        let layer = &image.layer_data;
        assert_eq!((layer.size.width(), layer.size.height()), (3, 2));
        let list = &layer.channel_data.list;
        let names: Vec<String> = list.iter().map(|c| c.name.to_string()).collect();
        assert_eq!(names, ["A", "N.X", "N.Y", "N.Z", "Z", "id"], "no albedo or material without materials");
        let f32s = |k: usize| match &list[k].sample_data {
            FlatSamples::F32(v) => v.clone(),
            other => panic!("{}: {other:?} is not f32", names[k]),
        };
        let normal = |k: usize| b.normal.iter().map(|n| n[k]).collect::<Vec<_>>();
        assert_eq!(f32s(0), [1.0, 1.0, 0.0, 1.0, 1.0, 0.0], "A: coverage, 0 on background");
        assert_eq!(bits(&f32s(1)), bits(&normal(0)));
        assert_eq!(bits(&f32s(2)), bits(&normal(1)));
        assert_eq!(bits(&f32s(3)), bits(&normal(2)));
        // Z: camera distance over depth_range [2, 6.5]; background 1e10, finite.
        assert_eq!(f32s(4), [2.0, 4.25, 1e10, 6.5, 3.125, 1e10]);
        assert_eq!(list[5].sample_data, FlatSamples::U32(vec![1, 2, 0, 1, 3, 0]), "id: an unsigned-integer channel");
        let attr = |name: &str| {
            let name = exr::prelude::Text::from(name);
            layer.attributes.other.get(&name).or(image.attributes.other.get(&name))
        };
        assert_eq!(attr("regionink_depth_range"), Some(&AttributeValue::FloatVec2(exr::math::Vec2(2.0, 6.5))));
        assert_eq!(attr("regionink_scale"), Some(&AttributeValue::F32(1.0)));
        assert!(layer.attributes.world_to_camera.is_none(), "no camera, no matrices");
        assert_eq!(
            layer.encoding.compression,
            match compression {
                ExrCompression::Zip => exr::compression::Compression::ZIP16,
                ExrCompression::None => exr::compression::Compression::Uncompressed,
            }
        );
    }
}

#[test]
fn exr_of_buffers_with_materials_and_a_camera_has_albedo_material_and_the_standard_matrices() {
    use exr::image::FlatSamples;
    let dir = tempfile::tempdir().unwrap();
    let ctx = Context::detached("exr", dir.path());
    let mut b = buffers();
    b.albedo = vec![[0.5, 0.25, 1.0], [0.1, 0.2, 0.3], [0.0; 3], [1.0; 3], [0.0, 0.5, 0.0], [0.0; 3]];
    b.material = vec![1, 0, 0, 2, 1, 0];
    // A 1.5 x 1 image seen at 2 buffer pixels per image pixel (the 3 x 2 buffers).
    b.scale = 2.0;
    b.camera = Some(Camera::look_at(DVec3::new(1.0, 2.0, 5.0), DVec3::ZERO, DVec3::Y, 40.0, 3, 2).unwrap());
    let p = WriteExrParams { path: "m.exr".into(), ..Default::default() };
    let v = one("image", Value::Buffers(Arc::new(b.clone())));
    WriteExr.run(&ctx, &v, &p).unwrap();
    let first = std::fs::read(dir.path().join("m.exr")).unwrap();
    WriteExr.run(&ctx, &v, &p).unwrap();
    assert_eq!(first, std::fs::read(dir.path().join("m.exr")).unwrap(), "same buffers, same bytes");
    let image = read_exr(&dir.path().join("m.exr"));
    let layer = &image.layer_data;
    let list = &layer.channel_data.list;
    let names: Vec<String> = list.iter().map(|c| c.name.to_string()).collect();
    assert_eq!(names, ["A", "N.X", "N.Y", "N.Z", "Z", "albedo.B", "albedo.G", "albedo.R", "id", "material"]);
    let channel = |name: &str| &list[names.iter().position(|n| n == name).unwrap()].sample_data;
    assert_eq!(channel("albedo.R"), &FlatSamples::F32(vec![0.5, 0.1, 0.0, 1.0, 0.0, 0.0]));
    assert_eq!(channel("albedo.B"), &FlatSamples::F32(vec![1.0, 0.3, 0.0, 1.0, 0.0, 0.0]));
    assert_eq!(channel("material"), &FlatSamples::U32(vec![1, 0, 0, 2, 1, 0]));
    // worldToCamera takes the eye to the origin and a point ahead to +z (OpenEXR's camera space:
    // x right, y up, z forward); worldToNDC takes what the camera projects to pixel (px, py) to
    // (px / W, py / H), rows as Imath stores them (row vectors, translation last).
    let camera = b.camera.as_ref().unwrap();
    let apply = |m: &[f32; 16], p: DVec3| {
        let m = m.map(f64::from);
        let v = [p.x, p.y, p.z, 1.0];
        let out: Vec<f64> = (0..4).map(|j| (0..4).map(|i| v[i] * m[i * 4 + j]).sum()).collect();
        DVec3::new(out[0] / out[3], out[1] / out[3], out[2] / out[3])
    };
    let w2c = layer.attributes.world_to_camera.expect("worldToCamera");
    let w2n = layer.attributes.world_to_normalized_device.expect("worldToNDC");
    assert!(apply(&w2c, camera.eye).length() < 1e-6);
    let ahead = camera.eye + camera.forward * 3.0;
    assert!((apply(&w2c, ahead) - DVec3::new(0.0, 0.0, 3.0)).length() < 1e-5);
    let p = DVec3::new(0.2, 0.3, -0.1);
    assert!((apply(&w2c, p) - camera.to_camera(p)).length() < 1e-5);
    let px = camera.project(p).unwrap();
    let ndc = apply(&w2n, p);
    assert!((ndc.x - px.x / 3.0).abs() < 1e-5 && (ndc.y - px.y / 2.0).abs() < 1e-5, "{ndc} vs {px}");
    let attr = |name: &str| {
        let name = exr::prelude::Text::from(name);
        layer.attributes.other.get(&name).or(image.attributes.other.get(&name))
    };
    use exr::meta::attribute::AttributeValue;
    assert_eq!(attr("regionink_scale"), Some(&AttributeValue::F32(2.0)));
}

#[test]
fn exr_of_a_float_image_is_one_channel_y_and_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let ctx = Context::detached("exr", dir.path());
    let values: Vec<f32> = (0..64 * 40).map(|i| (i as f32 * 0.37).sin() * 100.0).collect();
    let v = one("image", Value::image(64, 40, ImageData::GrayF32(values.clone())));
    let p = WriteExrParams { path: "y.exr".into(), ..Default::default() };
    WriteExr.run(&ctx, &v, &p).unwrap();
    let first = std::fs::read(dir.path().join("y.exr")).unwrap();
    let image = read_exr(&dir.path().join("y.exr"));
    let list = &image.layer_data.channel_data.list;
    assert_eq!(list.len(), 1);
    assert_eq!(list[0].name.to_string(), "Y");
    assert_eq!(bits(&list[0].sample_data.values_as_f32().collect::<Vec<_>>()), bits(&values));
    WriteExr.run(&ctx, &v, &p).unwrap();
    assert_eq!(first, std::fs::read(dir.path().join("y.exr")).unwrap());

    let rgba = one("image", Value::image(1, 1, ImageData::Rgba8(vec![0; 4])));
    let err = WriteExr.run(&ctx, &rgba, &p).unwrap_err();
    assert!(err.message.contains("y.exr: write_exr takes a float (GrayF32) image"), "{}", err.message);
}

fn camera() -> Camera {
    Camera::look_at(DVec3::new(1.0, 2.0, 5.0), DVec3::ZERO, DVec3::Y, 40.0, 1920, 1080).unwrap()
}

#[test]
fn json_round_trips_payloads_deterministically() {
    let dir = tempfile::tempdir().unwrap();
    let ctx = Context::detached("json", dir.path());
    let cam = camera();
    let p = WriteJsonParams { path: "camera.json".into(), pretty: true };
    WriteJson.run(&ctx, &one("value", Value::Camera(Arc::new(cam.clone()))), &p).unwrap();
    let text = std::fs::read_to_string(dir.path().join("camera.json")).unwrap();
    let back: Camera = serde_json::from_str(&text).unwrap();
    assert_eq!(back, cam);
    assert!(text.ends_with("}\n") && text.contains("\n  \"vfov_deg\": 40.0,"), "{text}");

    let data = serde_json::json!({"b": [1, 2.5, null], "a": {"nested": "yes"}});
    let p = WriteJsonParams { path: "data.json".into(), pretty: false };
    WriteJson.run(&ctx, &one("value", Value::Data(Arc::new(data.clone()))), &p).unwrap();
    let first = std::fs::read(dir.path().join("data.json")).unwrap();
    assert_eq!(serde_json::from_slice::<serde_json::Value>(&first).unwrap(), data);
    insta::assert_snapshot!(String::from_utf8(first.clone()).unwrap(), @r#"{"a":{"nested":"yes"},"b":[1,2.5,null]}"#);
    WriteJson.run(&ctx, &one("value", Value::Data(Arc::new(data))), &p).unwrap();
    assert_eq!(first, std::fs::read(dir.path().join("data.json")).unwrap());

    // Non-finite floats become null: background depth of buffers.
    let p = WriteJsonParams { path: "buffers.json".into(), pretty: false };
    WriteJson.run(&ctx, &one("value", Value::Buffers(Arc::new(buffers()))), &p).unwrap();
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("buffers.json")).unwrap()).unwrap();
    assert_eq!(v["depth"], serde_json::json!([0.0, 0.5, null, 1.0, 0.25, null]));
    assert_eq!(v["object"], serde_json::json!([1, 2, 0, 1, 3, 0]));
}
