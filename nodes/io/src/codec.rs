//! Byte-level encoding and decoding shared by the sinks and `exec`: PNG and EXR rasters, and the
//! JSON / RON payloads of values.
//!
//! Owns: the size checks around the one PNG encoder setting (`regionink_draw::png`, which every
//! stage that writes a PNG uses, so the same pixels always give the same bytes), the EXR layout (scan lines, increasing line order, single-threaded so block order never
//! depends on scheduling), the consistency checks of [`Image`] and [`Buffers`] (a length that
//! disagrees with `width x height` is an error here, never an index panic later), and the JSON
//! form of `Buffers`, whose background depth `+inf` becomes `null` and comes back as `+inf`.
//!
//! Functions return plain `String` errors; callers wrap them in a `StageError` naming the file.

use std::io::Cursor;

use image::ImageFormat;
use regionink_core::{Buffers, Camera, Image, ImageData, Scene, Value, ValueKind};
pub(crate) use regionink_draw::PngColour;
use serde::{Deserialize, Serialize};

/// The largest width or height any stage here writes or accepts (PNG allows 2^31 - 1, but a
/// bigger raster is a mistake, usually a wild `scale`).
pub(crate) const MAX_SIDE: u32 = 1 << 16;

/// Checks that an image has a non-zero size no larger than [`MAX_SIDE`] and as many samples as
/// pixels.
pub(crate) fn check_image(image: &Image) -> Result<(), String> {
    check_size(image.width, image.height)?;
    let pixels = image.width as usize * image.height as usize;
    let (len, per) = match &image.data {
        ImageData::Rgba8(d) => (d.len(), 4),
        ImageData::GrayF32(d) => (d.len(), 1),
    };
    if len != pixels * per {
        return Err(format!(
            "image data has {len} samples, expected {} for {} x {} pixels x {per} channel(s)",
            pixels * per,
            image.width,
            image.height
        ));
    }
    Ok(())
}

/// Checks that buffers have a non-zero size and rasters of `width x height` pixels each.
pub(crate) fn check_buffers(b: &Buffers) -> Result<(), String> {
    check_size(b.width, b.height)?;
    let pixels = b.width as usize * b.height as usize;
    for (name, len) in [("depth", b.depth.len()), ("normal", b.normal.len()), ("object", b.object.len())] {
        if len != pixels {
            return Err(format!("buffers `{name}` has {len} pixels, expected {pixels} ({} x {})", b.width, b.height));
        }
    }
    for (name, len) in [("albedo", b.albedo.len()), ("material", b.material.len()), ("triangle", b.triangle.len())] {
        if len != 0 && len != pixels {
            return Err(format!(
                "buffers `{name}` has {len} pixels, expected {pixels} ({} x {}) or none",
                b.width, b.height
            ));
        }
    }
    Ok(())
}

fn check_size(width: u32, height: u32) -> Result<(), String> {
    if width == 0 || height == 0 {
        return Err(format!("empty raster ({width} x {height} pixels)"));
    }
    if width > MAX_SIDE || height > MAX_SIDE {
        return Err(format!("raster of {width} x {height} pixels is larger than {MAX_SIDE} per side"));
    }
    Ok(())
}

/// Encodes 8-bit samples as a PNG of at most [`MAX_SIDE`] a side, with the one encoder setting
/// ([`regionink_draw::encode_png`]): deterministic, no metadata chunks.
pub(crate) fn encode_png(width: u32, height: u32, samples: &[u8], colour: PngColour) -> Result<Vec<u8>, String> {
    check_size(width, height)?;
    regionink_draw::encode_png(width, height, samples, colour)
}

/// Decodes any PNG (any colour type and bit depth) to a straight 8-bit RGBA image.
pub(crate) fn decode_png(bytes: &[u8]) -> Result<Image, String> {
    let decoded =
        image::load_from_memory_with_format(bytes, ImageFormat::Png).map_err(|e| format!("not a readable PNG: {e}"))?;
    let rgba = decoded.to_rgba8();
    let image = Image { width: rgba.width(), height: rgba.height(), data: ImageData::Rgba8(rgba.into_raw()) };
    check_image(&image)?;
    Ok(image)
}

/// EXR compression, as the `compression` parameter of `write_exr` names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum ExrCompression {
    /// Uncompressed scan lines: largest files, fastest.
    None,
    /// Lossless ZIP over blocks of 16 scan lines.
    #[default]
    Zip,
}

/// Encodes full-resolution `f32` channels (each `width x height` samples, row-major) as a
/// single-layer scan-line EXR with no attributes of ours: [`encode_exr_layer`] for images.
pub(crate) fn encode_exr(
    width: u32,
    height: u32,
    channels: Vec<(&str, Vec<f32>)>,
    compression: ExrCompression,
) -> Result<Vec<u8>, String> {
    let channels = channels.into_iter().map(|(name, samples)| (name, exr::image::FlatSamples::F32(samples))).collect();
    encode_exr_layer(width, height, channels, compression, exr::meta::header::LayerAttributes::default(), &[])
}

/// Encodes full-resolution channels of any sample type (each `width x height` samples,
/// row-major) as a single-layer scan-line EXR with the standard `attributes` and at most two
/// `custom` ones in its header. Channels are stored in the alphabetical order OpenEXR
/// requires, whatever order they are given in.
///
/// The exr crate keeps custom attributes in a `HashMap` per layer and per image and writes
/// them in its iteration order, which changes from run to run: with one in each map (the first
/// in the layer's, the second in the image's) the bytes are the same every time. A third would
/// make them depend on the process, so it is refused.
pub(crate) fn encode_exr_layer(
    width: u32,
    height: u32,
    channels: Vec<(&str, exr::image::FlatSamples)>,
    compression: ExrCompression,
    mut attributes: exr::meta::header::LayerAttributes,
    custom: &[(&str, exr::meta::attribute::AttributeValue)],
) -> Result<Vec<u8>, String> {
    use exr::prelude::*;
    check_size(width, height)?;
    if custom.len() > 2 || !attributes.other.is_empty() {
        return Err("at most two custom EXR attributes, passed apart, keep the bytes deterministic".into());
    }
    let size = Vec2(width as usize, height as usize);
    if let Some((name, samples)) = channels.iter().find(|(_, s)| s.len() != size.area()) {
        return Err(format!("channel `{name}` has {} samples, expected {}", samples.len(), size.area()));
    }
    let list: Vec<AnyChannel<FlatSamples>> =
        channels.into_iter().map(|(name, samples)| AnyChannel::new(name, samples)).collect();
    let encoding = Encoding {
        compression: match compression {
            ExrCompression::None => Compression::Uncompressed,
            ExrCompression::Zip => Compression::ZIP16,
        },
        blocks: Blocks::ScanLines,
        line_order: LineOrder::Increasing,
    };
    if let Some((name, value)) = custom.first() {
        attributes.other.insert(Text::from(*name), value.clone());
    }
    let layer = Layer::new(size, attributes, encoding, AnyChannels::sort(SmallVec::from_vec(list)));
    let mut image = exr::image::Image::from_layer(layer);
    if let Some((name, value)) = custom.get(1) {
        image.attributes.other.insert(Text::from(*name), value.clone());
    }
    let mut out = Cursor::new(Vec::new());
    // Blocks are compressed in parallel and written in line order: the bytes do not depend on threads.
    image.write().to_buffered(&mut out).map_err(|e| format!("cannot encode EXR: {e}"))?;
    Ok(out.into_inner())
}

/// Decodes the first layer of an EXR into a `GrayF32` image: its channel `Y`, or its only
/// channel when it has one (any sample type, converted to `f32`).
pub(crate) fn decode_exr_gray(bytes: &[u8]) -> Result<regionink_core::Image, String> {
    use exr::prelude::*;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .non_parallel()
        .from_buffered(Cursor::new(bytes))
        .map_err(|e| format!("not a readable EXR: {e}"))?;
    let layer = &image.layer_data;
    let list = &layer.channel_data.list;
    let channel =
        list.iter().find(|c| c.name.eq("Y")).or(if list.len() == 1 { list.first() } else { None }).ok_or_else(
            || {
                let names: Vec<String> = list.iter().map(|c| c.name.to_string()).collect();
                format!("EXR has channels [{}]; expected a channel `Y` or a single channel", names.join(", "))
            },
        )?;
    let (w, h) = (layer.size.width(), layer.size.height());
    let (Ok(width), Ok(height)) = (u32::try_from(w), u32::try_from(h)) else {
        return Err(format!("EXR of {w} x {h} pixels is too large"));
    };
    let image = regionink_core::Image {
        width,
        height,
        data: ImageData::GrayF32(channel.sample_data.values_as_f32().collect()),
    };
    check_image(&image)?;
    Ok(image)
}

/// `Buffers` as JSON carries it: background depth (`+inf`, or any non-finite value) is `null`.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct BuffersJson {
    width: u32,
    height: u32,
    scale: f32,
    depth: Vec<Option<f32>>,
    depth_range: [f32; 2],
    normal: Vec<[f32; 3]>,
    object: Vec<u32>,
    #[serde(default)]
    albedo: Vec<[f32; 3]>,
    #[serde(default)]
    material: Vec<u32>,
    #[serde(default)]
    triangle: Vec<u32>,
    #[serde(default)]
    camera: Option<regionink_core::Camera>,
}

/// The payload of a value (the struct inside the `Value`) as JSON. Non-finite floats become
/// `null` (serde_json's rule); `Buffers` background depth is therefore `null`.
pub(crate) fn payload_json(value: &Value, pretty: bool) -> Result<Vec<u8>, String> {
    fn to<T: Serialize + ?Sized>(v: &T, pretty: bool) -> serde_json::Result<Vec<u8>> {
        if pretty {
            let mut out = serde_json::to_vec_pretty(v)?;
            out.push(b'\n');
            Ok(out)
        } else {
            serde_json::to_vec(v)
        }
    }
    let result = match value {
        Value::Scene(s) => to(&**s, pretty),
        Value::Camera(c) => to(&**c, pretty),
        Value::Buffers(b) => to(&**b, pretty),
        Value::Image(i) => to(&**i, pretty),
        Value::Lines(l) => to(&**l, pretty),
        Value::PlanarMap(p) => to(&**p, pretty),
        Value::Priorities(p) => to(&**p, pretty),
        Value::Simplified(s) => to(&**s, pretty),
        Value::Styled(s) => to(&**s, pretty),
        Value::Data(d) => to(&**d, pretty),
    };
    result.map_err(|e| format!("cannot serialize {} as JSON: {e}", value.kind()))
}

/// The payload of a value as one line of RON (non-finite floats stay `inf` / `NaN`).
pub(crate) fn payload_ron(value: &Value) -> Result<Vec<u8>, String> {
    let result = match value {
        Value::Scene(s) => ron::to_string(&**s),
        Value::Camera(c) => ron::to_string(&**c),
        Value::Buffers(b) => ron::to_string(&**b),
        Value::Image(i) => ron::to_string(&**i),
        Value::Lines(l) => ron::to_string(&**l),
        Value::PlanarMap(p) => ron::to_string(&**p),
        Value::Priorities(p) => ron::to_string(&**p),
        Value::Simplified(s) => ron::to_string(&**s),
        Value::Styled(s) => ron::to_string(&**s),
        Value::Data(d) => ron::to_string(&**d),
    };
    result.map(String::into_bytes).map_err(|e| format!("cannot serialize {} as RON: {e}", value.kind()))
}

/// Parses the JSON payload of a value of `kind` (for `Data`: any JSON). For `Buffers`, `null`
/// depth is background (`+inf`). The result is checked for consistency.
pub(crate) fn value_from_json(kind: ValueKind, bytes: &[u8]) -> Result<Value, String> {
    fn parse<T: serde::de::DeserializeOwned>(bytes: &[u8], kind: ValueKind) -> Result<T, String> {
        serde_json::from_slice(bytes).map_err(|e| format!("not a valid {kind} in JSON: {e}"))
    }
    let value = match kind {
        ValueKind::Scene => Value::Scene(parse::<Scene>(bytes, kind)?.into()),
        ValueKind::Camera => Value::Camera(parse::<Camera>(bytes, kind)?.into()),
        ValueKind::Buffers => {
            let b: BuffersJson = parse(bytes, kind)?;
            let buffers = Buffers {
                width: b.width,
                height: b.height,
                scale: b.scale,
                depth: b.depth.into_iter().map(|d| d.unwrap_or(f32::INFINITY)).collect(),
                depth_range: b.depth_range,
                normal: b.normal,
                object: b.object,
                albedo: b.albedo,
                material: b.material,
                triangle: b.triangle,
                camera: b.camera,
            };
            check_buffers(&buffers)?;
            Value::Buffers(buffers.into())
        }
        ValueKind::Image => {
            let image: Image = parse(bytes, kind)?;
            check_image(&image)?;
            Value::Image(image.into())
        }
        ValueKind::Lines => Value::Lines(parse::<regionink_core::Lines>(bytes, kind)?.into()),
        ValueKind::PlanarMap => Value::PlanarMap(parse::<regionink_core::PlanarMap>(bytes, kind)?.into()),
        ValueKind::Priorities => Value::Priorities(parse::<regionink_core::Priorities>(bytes, kind)?.into()),
        ValueKind::Simplified => Value::Simplified(parse::<regionink_core::Simplified>(bytes, kind)?.into()),
        ValueKind::Styled => Value::Styled(parse::<regionink_core::Styled>(bytes, kind)?.into()),
        ValueKind::Data => Value::Data(parse::<serde_json::Value>(bytes, kind)?.into()),
    };
    Ok(value)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn buffers() -> Buffers {
        Buffers {
            width: 2,
            height: 1,
            scale: 1.0,
            depth: vec![0.25, f32::INFINITY],
            depth_range: [1.0, 3.0],
            normal: vec![[0.0, 0.0, 1.0], [0.0; 3]],
            object: vec![1, 0],
            ..Default::default()
        }
    }

    #[test]
    fn buffers_survive_json_with_infinite_background() {
        let value = Value::Buffers(buffers().into());
        let json = payload_json(&value, false).unwrap();
        let text = String::from_utf8(json.clone()).unwrap();
        assert!(text.contains("\"depth\":[0.25,null]"), "{text}");
        let back = value_from_json(ValueKind::Buffers, &json).unwrap();
        assert_eq!(back.as_buffers().unwrap().as_ref(), &buffers());
    }

    #[test]
    fn inconsistent_rasters_are_errors() {
        let mut b = buffers();
        b.normal.pop();
        assert_eq!(check_buffers(&b).unwrap_err(), "buffers `normal` has 1 pixels, expected 2 (2 x 1)");
        let img = Image { width: 2, height: 2, data: ImageData::Rgba8(vec![0; 15]) };
        assert!(check_image(&img).unwrap_err().contains("15 samples, expected 16"));
        let empty = Image { width: 0, height: 2, data: ImageData::GrayF32(vec![]) };
        assert!(check_image(&empty).unwrap_err().contains("empty raster"));
    }

    #[test]
    fn png_and_exr_round_trip() {
        let rgba: Vec<u8> = (0..2 * 3 * 4).map(|i| (i * 10) as u8).collect();
        let png = encode_png(2, 3, &rgba, PngColour::Rgba8).unwrap();
        let back = decode_png(&png).unwrap();
        assert_eq!(back, Image { width: 2, height: 3, data: ImageData::Rgba8(rgba) });
        assert!(decode_png(b"not a png").unwrap_err().starts_with("not a readable PNG"));

        let gray = vec![0.5, -1.0, f32::INFINITY, 1e-30];
        let exr = encode_exr(2, 2, vec![("Y", gray.clone())], ExrCompression::Zip).unwrap();
        let back = decode_exr_gray(&exr).unwrap();
        assert_eq!(back, Image { width: 2, height: 2, data: ImageData::GrayF32(gray) });
        assert!(decode_exr_gray(b"nope").unwrap_err().starts_with("not a readable EXR"));
    }

    #[test]
    fn exr_with_several_channels_and_no_y_is_refused() {
        let exr = encode_exr(1, 1, vec![("R", vec![1.0]), ("G", vec![2.0])], ExrCompression::None).unwrap();
        assert_eq!(
            decode_exr_gray(&exr).unwrap_err(),
            "EXR has channels [G, R]; expected a channel `Y` or a single channel"
        );
    }
}
