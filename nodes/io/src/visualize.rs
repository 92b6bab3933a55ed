//! `visualize`: turns an [`Image`] or one channel of [`Buffers`] into an 8-bit RGBA [`Image`]
//! value, so that graphs can feed buffers to image stages (the `exec` plugin, compositing).
//!
//! Owns the visualizations (the only place they are defined); `write_png` writes exactly the
//! pixels [`visualize`] returns, in the smallest PNG colour type that holds them:
//! - **Image** `Rgba8`: as is. `GrayF32`: `0..1 → 0..255` (rounded, clamped), non-finite samples
//!   white; grey.
//! - **Buffers, `channel: Depth`**: grey, near dark and far light: normalized depth
//!   `0..=1 → 0..=`[`DEPTH_FAR_GREY`], so the farthest object stays distinguishable from the
//!   background, which is white (255). A non-finite depth on an object pixel is white too.
//! - **`Normal`**: RGB `n * 0.5 + 0.5`, background white.
//! - **`Object`**: a distinct colour per object id from a fixed palette ([`object_colour`]:
//!   golden-ratio hue steps, saturation and value varied by a hash of the id, never white),
//!   background white.
//! - **`Albedo`**: the linear base colour ([`Buffers::albedo_at`]: white on objects when the
//!   scene has no materials) encoded as sRGB (the standard transfer function, rounded),
//!   background white.
//! - **`Material`**: a distinct colour per material id from the object palette
//!   ([`object_colour`] of the material index + 1), the default material (id 0 on an object)
//!   [`DEFAULT_MATERIAL_GREY`] grey, background white.
//!
//! - **Lines**: black anti-aliased 1 px strokes on white ([`crate::lines_picture::draw_lines`]), drawn
//!   at `scale` times the image size directly (no resampling); grey.
//!
//! `channel` only matters for `Buffers`. `scale` resizes after visualizing, with an area-weighted
//! box filter: output size is `round(size x scale)` (at least 1), and each output pixel is the
//! overlap-weighted mean of the source pixels it covers (e.g. buffers rendered at 2x shown at
//! image size with `scale: 0.5` average 2 x 2 blocks; object colours are averaged as colours,
//! which is what a viewer wants on edges; RGBA is averaged straight, alpha included).
//!
//! The `visualize` stage outputs RGBA: grey is expanded to `(v, v, v, 255)` and RGB to
//! `(r, g, b, 255)`. `write_png` encodes grey as `L8` and RGB as `Rgb8`; decoded to RGBA, its file
//! holds the same pixels as `visualize`'s output for the same input, `channel` and `scale`.
//!
//! Deterministic: integer rounding of `f64` arithmetic in a fixed order, no threads.

use std::sync::Arc;

use regionink_core::stage::{input, outputs};
use regionink_core::{
    Buffers, Context, Image, ImageData, Inputs, Outputs, Params, PortSpec, Stage, StageError, Value, ValueKind,
};
use serde::{Deserialize, Serialize};

use crate::codec::{MAX_SIDE, check_buffers, check_image};

/// Grey level of normalized depth 1 (the farthest visible object); background is 255.
pub const DEPTH_FAR_GREY: f32 = 224.0;

/// Grey of object pixels with the default material in the `Material` view (background is 255).
pub const DEFAULT_MATERIAL_GREY: u8 = 192;

/// Which raster of a `Buffers` input to draw.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Channel {
    /// Normalized depth as grey.
    #[default]
    Depth,
    /// Normals as RGB.
    Normal,
    /// Object ids as palette colours.
    Object,
    /// Base colour (linear) as sRGB.
    Albedo,
    /// Material ids as palette colours.
    Material,
}

/// Parameters of `visualize`.
#[derive(Serialize, Deserialize, Clone, Debug, Params)]
#[serde(default, deny_unknown_fields)]
pub struct VisualizeParams {
    /// for Buffers input: Depth | Normal | Object | Albedo | Material
    pub channel: Channel,
    /// resize factor, box-filtered (0.5 shows 2x buffers at image size)
    #[param(positive)]
    pub scale: f32,
}

impl Default for VisualizeParams {
    fn default() -> Self {
        Self { channel: Channel::Depth, scale: 1.0 }
    }
}

/// The `visualize` stage.
pub struct Visualize;

impl Stage for Visualize {
    type Params = VisualizeParams;

    fn name(&self) -> &'static str {
        "visualize"
    }
    fn version(&self) -> u32 {
        1
    }
    fn doc(&self) -> &'static str {
        "Turns an image, or one channel of buffers, into an 8-bit RGBA image with the pixels write_png \
         would write: depth as grey (near dark, far light), normals as RGB (n*0.5+0.5), object and \
         material ids as palette colours, albedo (linear) as sRGB; background white, alpha 255."
    }
    fn inputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::any_of(
            "image",
            &[ValueKind::Image, ValueKind::Buffers, ValueKind::Lines],
            "the image, buffers or lines to draw",
        )]
    }
    fn outputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("image", ValueKind::Image, "the visualization, 8-bit RGBA")]
    }
    fn run(&self, _ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let image = visualize(input(inputs, "image")?, p.channel, p.scale).map_err(StageError::new)?;
        Ok(outputs([("image", Value::Image(Arc::new(image)))]))
    }
}

/// The visualization of `value` (an `Image` or `Buffers`; `channel` picks the buffers' raster)
/// resized by `scale`, as an 8-bit RGBA image: the pixels `write_png` writes.
pub fn visualize(value: &Value, channel: Channel, scale: f32) -> Result<Image, String> {
    Ok(visualize_raster(value, channel, scale)?.into_rgba())
}

/// 8-bit samples, interleaved, row-major; `channels` is 1 (grey), 3 (RGB) or 4 (RGBA).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Raster {
    pub(crate) width: u32,
    pub(crate) height: u32,
    pub(crate) channels: usize,
    pub(crate) samples: Vec<u8>,
}

impl Raster {
    /// The same pixels as RGBA: grey and RGB get alpha 255.
    pub(crate) fn into_rgba(self) -> Image {
        let samples = match self.channels {
            1 => self.samples.iter().flat_map(|&v| [v, v, v, 255]).collect(),
            3 => self.samples.chunks_exact(3).flat_map(|c| [c[0], c[1], c[2], 255]).collect(),
            _ => self.samples,
        };
        Image { width: self.width, height: self.height, data: ImageData::Rgba8(samples) }
    }
}

/// The one visualization behind [`visualize`] and `write_png`, before expansion to RGBA.
pub(crate) fn visualize_raster(value: &Value, channel: Channel, scale: f32) -> Result<Raster, String> {
    let raster = match value {
        Value::Image(image) => visualize_image(image)?,
        Value::Buffers(b) => visualize_buffers(b, channel)?,
        // Lines are drawn at the requested size directly: crisp strokes, no resampling.
        Value::Lines(lines) => {
            let image = crate::lines_picture::draw_lines(lines, scale)?;
            let ImageData::Rgba8(rgba) = image.data else { return Err("line drawing is not RGBA".into()) };
            // Opaque black on white: every pixel is grey.
            let samples = rgba.chunks_exact(4).map(|c| c[0]).collect();
            return Ok(Raster { width: image.width, height: image.height, channels: 1, samples });
        }
        other => {
            return Err(format!("can only visualize an Image, Buffers or Lines, got {}", other.kind()));
        }
    };
    resize(&raster, scale)
}

/// `0..1 → 0..max` rounded; non-finite → 255.
fn unit_to_u8(x: f32, max: f32) -> u8 {
    if x.is_finite() { (x.clamp(0.0, 1.0) * max).round() as u8 } else { 255 }
}

fn visualize_image(image: &Image) -> Result<Raster, String> {
    check_image(image)?;
    let (channels, samples) = match &image.data {
        ImageData::Rgba8(d) => (4, d.clone()),
        ImageData::GrayF32(d) => (1, d.iter().map(|&v| unit_to_u8(v, 255.0)).collect()),
    };
    Ok(Raster { width: image.width, height: image.height, channels, samples })
}

fn visualize_buffers(b: &Buffers, channel: Channel) -> Result<Raster, String> {
    check_buffers(b)?;
    let n = b.object.len();
    let (channels, samples) = match channel {
        Channel::Depth => {
            (1, (0..n).map(|i| if b.is_background(i) { 255 } else { unit_to_u8(b.depth[i], DEPTH_FAR_GREY) }).collect())
        }
        Channel::Normal => {
            let mut out = Vec::with_capacity(n * 3);
            for i in 0..n {
                if b.is_background(i) {
                    out.extend([255; 3]);
                } else {
                    out.extend(b.normal[i].map(|c| unit_to_u8(c * 0.5 + 0.5, 255.0)));
                }
            }
            (3, out)
        }
        Channel::Object => {
            let mut out = Vec::with_capacity(n * 3);
            for &id in &b.object {
                out.extend(if id == 0 { [255; 3] } else { object_colour(id) });
            }
            (3, out)
        }
        Channel::Albedo => {
            let mut out = Vec::with_capacity(n * 3);
            for i in 0..n {
                out.extend(if b.is_background(i) { [255; 3] } else { b.albedo_at(i).map(linear_to_srgb8) });
            }
            (3, out)
        }
        Channel::Material => {
            let mut out = Vec::with_capacity(n * 3);
            for i in 0..n {
                out.extend(match b.material_at(i) {
                    _ if b.is_background(i) => [255; 3],
                    0 => [DEFAULT_MATERIAL_GREY; 3],
                    id => object_colour(id),
                });
            }
            (3, out)
        }
    };
    Ok(Raster { width: b.width, height: b.height, channels, samples })
}

/// A linear colour component as an 8-bit sRGB value (IEC 61966-2-1's transfer function,
/// clamped to 0..1, rounded); a non-finite component is 0.
pub fn linear_to_srgb8(c: f32) -> u8 {
    if !c.is_finite() {
        return 0;
    }
    let c = f64::from(c.clamp(0.0, 1.0));
    let v = if c <= 0.003_130_8 { 12.92 * c } else { 1.055 * c.powf(1.0 / 2.4) - 0.055 };
    (v * 255.0).round().clamp(0.0, 255.0) as u8
}

/// The palette colour of object id `id` (> 0): hue steps by the golden ratio so consecutive ids
/// differ most, saturation 0.45..0.9 and value 0.55..0.9 vary with a hash of the id. Never white.
pub fn object_colour(id: u32) -> [u8; 3] {
    // splitmix32-style finalizer: a fixed, well-mixed hash.
    let mut h = id.wrapping_mul(0x9E37_79B9);
    h ^= h >> 16;
    h = h.wrapping_mul(0x85EB_CA6B);
    h ^= h >> 13;
    h = h.wrapping_mul(0xC2B2_AE35);
    h ^= h >> 16;
    let hue = (id as f64 * 0.618_033_988_749_895).fract() * 6.0;
    let s = 0.45 + 0.45 * ((h & 0xff) as f64 / 255.0);
    let v = 0.55 + 0.35 * (((h >> 8) & 0xff) as f64 / 255.0);
    let sector = (hue.floor() as u32).min(5);
    let f = hue - sector as f64;
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    let (r, g, b) = match sector {
        0 => (v, t, p),
        1 => (q, v, p),
        2 => (p, v, t),
        3 => (p, q, v),
        4 => (t, p, v),
        _ => (v, p, q),
    };
    [r, g, b].map(|c| (c * 255.0).round() as u8)
}

/// Area-weighted box resize to `round(size x scale)` (at least 1 pixel per side).
fn resize(src: &Raster, scale: f32) -> Result<Raster, String> {
    if !scale.is_finite() || scale <= 0.0 {
        return Err(format!("scale must be a finite number > 0, got {scale}"));
    }
    if scale == 1.0 {
        return Ok(src.clone());
    }
    let target = |side: u32| (side as f64 * scale as f64).round().max(1.0);
    let (tw, th) = (target(src.width), target(src.height));
    if tw > MAX_SIDE as f64 || th > MAX_SIDE as f64 {
        return Err(format!("scale {scale} makes a {tw} x {th} image, larger than {MAX_SIDE} pixels per side"));
    }
    let (tw, th) = (tw as u32, th as u32);
    if (tw, th) == (src.width, src.height) {
        return Ok(src.clone());
    }
    // Per output column / row: the source pixels it overlaps, with their overlap lengths.
    fn spans(src: u32, dst: u32) -> Vec<Vec<(usize, f64)>> {
        let ratio = src as f64 / dst as f64;
        (0..dst)
            .map(|o| {
                let (a, b) = (o as f64 * ratio, (o as f64 + 1.0) * ratio);
                let first = a.floor() as usize;
                let last = (b.ceil() as usize).min(src as usize);
                (first..last)
                    .filter_map(|s| {
                        let w = (b.min(s as f64 + 1.0) - a.max(s as f64)).max(0.0);
                        (w > 0.0).then_some((s, w))
                    })
                    .collect()
            })
            .collect()
    }
    let (xs, ys) = (spans(src.width, tw), spans(src.height, th));
    let c = src.channels;
    let row = src.width as usize * c;
    let mut samples = Vec::with_capacity(tw as usize * th as usize * c);
    let mut acc = vec![0.0f64; c];
    for ys_o in &ys {
        for xs_o in &xs {
            acc.iter_mut().for_each(|a| *a = 0.0);
            let mut total = 0.0;
            for &(sy, wy) in ys_o {
                for &(sx, wx) in xs_o {
                    let w = wx * wy;
                    total += w;
                    let at = sy * row + sx * c;
                    for (k, a) in acc.iter_mut().enumerate() {
                        *a += w * src.samples[at + k] as f64;
                    }
                }
            }
            samples.extend(acc.iter().map(
                |a| {
                    if total > 0.0 { (a / total).round().clamp(0.0, 255.0) as u8 } else { 255 }
                },
            ));
        }
    }
    Ok(Raster { width: tw, height: th, channels: c, samples })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::write_png::{WritePng, WritePngParams};

    fn raster(width: u32, height: u32, samples: Vec<u8>) -> Raster {
        Raster { width, height, channels: 1, samples }
    }

    /// 3 x 2 buffers: objects 1, 2, 3, two background pixels, and an object pixel whose depth
    /// is not finite.
    fn buffers() -> Buffers {
        Buffers {
            width: 3,
            height: 2,
            scale: 1.0,
            depth: vec![0.0, 0.5, f32::INFINITY, 1.0, f32::NAN, f32::INFINITY],
            depth_range: [2.0, 6.5],
            normal: vec![[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0; 3], [0.0, -1.0, 0.0], [0.5, -0.5, 0.0], [0.0; 3]],
            object: vec![1, 2, 0, 1, 3, 0],
            ..Default::default()
        }
    }

    fn run_visualize(value: Value, channel: Channel, scale: f32) -> Image {
        let dir = tempfile::tempdir().unwrap();
        let ctx = Context::detached("vis", dir.path());
        let out = Visualize.run(&ctx, &outputs([("image", value)]), &VisualizeParams { channel, scale }).unwrap();
        assert_eq!(out.keys().collect::<Vec<_>>(), ["image"]);
        assert!(ctx.records().writes.is_empty() && ctx.records().reads.is_empty(), "visualize touches no file");
        out["image"].as_image().expect("an Image output").as_ref().clone()
    }

    /// Runs the real `write_png` stage and decodes its file as RGBA with the `image` crate.
    fn write_png_rgba(value: Value, channel: Channel, scale: f32) -> (image::ColorType, Image) {
        let dir = tempfile::tempdir().unwrap();
        let ctx = Context::detached("png", dir.path());
        let p = WritePngParams { path: "x.png".into(), channel, scale };
        WritePng.run(&ctx, &outputs([("image", value)]), &p).unwrap();
        let decoded = image::open(dir.path().join("x.png")).unwrap();
        let rgba = decoded.to_rgba8();
        let image = Image { width: rgba.width(), height: rgba.height(), data: ImageData::Rgba8(rgba.into_raw()) };
        (decoded.color(), image)
    }

    #[test]
    fn output_pixels_equal_the_decoded_png_write_png_writes() {
        let b = Value::Buffers(Arc::new(buffers()));
        let mut with_materials = buffers();
        with_materials.albedo = vec![[0.5, 0.2, 0.9], [1.0; 3], [0.0; 3], [0.0, 0.01, 0.3], [2.0, -1.0, 0.5], [0.0; 3]];
        with_materials.material = vec![1, 0, 0, 2, 1, 0];
        let m = Value::Buffers(Arc::new(with_materials));
        for (channel, color) in [
            (Channel::Depth, image::ColorType::L8),
            (Channel::Normal, image::ColorType::Rgb8),
            (Channel::Object, image::ColorType::Rgb8),
            (Channel::Albedo, image::ColorType::Rgb8),
            (Channel::Material, image::ColorType::Rgb8),
        ] {
            for scale in [1.0, 0.5] {
                assert_eq!(run_visualize(m.clone(), channel, scale), write_png_rgba(m.clone(), channel, scale).1);
            }
            for scale in [1.0, 0.5, 0.7, 2.0, 3.3] {
                let shown = run_visualize(b.clone(), channel, scale);
                let (written_color, written) = write_png_rgba(b.clone(), channel, scale);
                assert_eq!(written_color, color, "{channel:?}: write_png keeps its colour type");
                assert_eq!(shown, written, "{channel:?} at scale {scale}");
                assert_eq!(shown, visualize(&b, channel, scale).unwrap());
            }
        }
        // Images too: RGBA as is (also averaged by the box filter), float images as grey.
        let rgba: Vec<u8> = (0..3 * 2 * 4).map(|i| (i * 11 + 3) as u8).collect();
        let gray = vec![0.0, 0.5, 1.0, -3.0, 7.0, f32::NAN];
        for v in [Value::image(3, 2, ImageData::Rgba8(rgba.clone())), Value::image(3, 2, ImageData::GrayF32(gray))] {
            for scale in [1.0, 0.5, 1.7] {
                assert_eq!(
                    run_visualize(v.clone(), Channel::Normal, scale),
                    write_png_rgba(v.clone(), Channel::Normal, scale).1
                );
            }
        }
        let out = run_visualize(Value::image(3, 2, ImageData::Rgba8(rgba.clone())), Channel::Object, 1.0);
        assert_eq!(out.data, ImageData::Rgba8(rgba), "an RGBA image at scale 1 passes through");
    }

    #[test]
    fn grey_and_rgb_are_expanded_to_opaque_rgba() {
        let b = Value::Buffers(Arc::new(buffers()));
        let far = DEPTH_FAR_GREY as u8;
        let depth = visualize(&b, Channel::Depth, 1.0).unwrap();
        assert_eq!((depth.width, depth.height), (3, 2));
        let px = |v: u8| [v, v, v, 255];
        let expected: Vec<u8> = [px(0), px(112), px(255), px(far), px(255), px(255)].concat();
        assert_eq!(depth.data, ImageData::Rgba8(expected));

        let objects = visualize(&b, Channel::Object, 1.0).unwrap();
        let ImageData::Rgba8(samples) = &objects.data else { panic!("RGBA") };
        let pixels: Vec<&[u8]> = samples.chunks(4).collect();
        let [r, g, bl] = object_colour(3);
        assert_eq!(pixels[4], [r, g, bl, 255]);
        assert_eq!(pixels[2], [255; 4], "background white, opaque");
        assert!(pixels.iter().all(|p| p[3] == 255));
    }

    #[test]
    fn albedo_is_srgb_and_materials_are_palette_colours_on_white() {
        let pixels = |v: &Value, channel| {
            let ImageData::Rgba8(s) = visualize(v, channel, 1.0).unwrap().data else { panic!("RGBA") };
            s.chunks(4).map(|p| [p[0], p[1], p[2]]).collect::<Vec<_>>()
        };
        // Without materials every object is the default material's white, and of the default material.
        let plain = Value::Buffers(Arc::new(buffers()));
        let grey = [DEFAULT_MATERIAL_GREY; 3];
        assert_eq!(pixels(&plain, Channel::Albedo), [[255; 3], [255; 3], [255; 3], [255; 3], [255; 3], [255; 3]]);
        assert_eq!(pixels(&plain, Channel::Material), [grey, grey, [255; 3], grey, grey, [255; 3]]);
        let mut b = buffers();
        b.albedo =
            vec![[0.5, 0.2, 0.0], [1.0; 3], [0.7; 3], [0.0031308, 0.04, 0.2159], [2.0, -1.0, f32::NAN], [0.0; 3]];
        b.material = vec![1, 0, 5, 2, 1, 0];
        let b = Value::Buffers(Arc::new(b));
        // sRGB of linear 0.5 is 188, of 0.2 is 124, of 0.2159 is 128: not the linear 128, 51, 55.
        assert_eq!(
            pixels(&b, Channel::Albedo),
            [[188, 124, 0], [255; 3], [255; 3], [10, 56, 128], [255, 0, 0], [255; 3]],
            "background white whatever its albedo; out-of-range components clamped"
        );
        assert_eq!(
            pixels(&b, Channel::Material),
            [object_colour(1), grey, [255; 3], object_colour(2), object_colour(1), [255; 3]]
        );
        assert_ne!(object_colour(1), object_colour(2));
    }

    #[test]
    fn output_is_deterministic_and_bad_inputs_are_errors() {
        let b = Value::Buffers(Arc::new(buffers()));
        for channel in [Channel::Depth, Channel::Normal, Channel::Object, Channel::Albedo, Channel::Material] {
            assert_eq!(visualize(&b, channel, 0.7).unwrap(), visualize(&b, channel, 0.7).unwrap());
        }
        let mut short = buffers();
        short.object.pop();
        let err = visualize(&Value::Buffers(Arc::new(short)), Channel::Depth, 1.0).unwrap_err();
        assert_eq!(err, "buffers `object` has 5 pixels, expected 6 (3 x 2)");
        let data = Value::Data(Arc::new(serde_json::json!({})));
        assert_eq!(
            visualize(&data, Channel::Depth, 1.0).unwrap_err(),
            "can only visualize an Image, Buffers or Lines, got Data"
        );
        let ctx = Context::detached("vis", std::path::Path::new("."));
        let p = VisualizeParams { scale: f32::NAN, ..Default::default() };
        let err = Visualize.run(&ctx, &outputs([("image", b)]), &p).unwrap_err();
        assert!(err.message.contains("scale must be a finite number > 0"), "{}", err.message);
    }

    #[test]
    fn validate_rejects_non_positive_or_non_finite_scale_naming_it() {
        for scale in [0.0, -0.0, -1.0, f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let issues =
                regionink_core::stage::param_issues(&Visualize, &VisualizeParams { scale, ..Default::default() });
            let names: Vec<&str> = issues.iter().map(|i| i.param.as_str()).collect();
            assert_eq!(names, ["scale"], "scale {scale}");
        }
        assert!(regionink_core::stage::param_issues(&Visualize, &VisualizeParams::default()).is_empty());
        assert!(
            regionink_core::stage::param_issues(&Visualize, &VisualizeParams { channel: Channel::Object, scale: 0.25 })
                .is_empty()
        );
        // Through the engine's parser: defaults, channel names, unknown fields.
        let stage: &dyn regionink_core::DynStage = &Visualize;
        let parsed = stage.parse_params("(channel: Normal, scale: 0.5)").unwrap();
        assert!(stage.validate(&parsed).is_empty());
        let parsed = stage.parse_params("(scale: -2.0)").unwrap();
        assert_eq!(stage.validate(&parsed)[0].param, "scale");
        assert!(stage.parse_params("(channel: Colour)").is_err());
        assert!(stage.parse_params("(path: \"x.png\")").is_err());
    }

    #[test]
    fn ports_take_image_buffers_or_lines_and_give_an_image() {
        let p = VisualizeParams::default();
        let inputs = Stage::inputs(&Visualize, &p);
        assert_eq!(inputs.len(), 1);
        assert_eq!((inputs[0].name.as_str(), inputs[0].kinds_text().as_str()), ("image", "Image | Buffers | Lines"));
        assert!(!inputs[0].optional);
        let outs = Stage::outputs(&Visualize, &p);
        assert_eq!(outs.len(), 1);
        assert_eq!((outs[0].name.as_str(), outs[0].kinds.as_slice()), ("image", &[ValueKind::Image][..]));
    }

    #[test]
    fn halving_averages_two_by_two_blocks() {
        let src = raster(4, 2, vec![0, 100, 10, 10, 200, 100, 20, 21]);
        let out = resize(&src, 0.5).unwrap();
        assert_eq!(out, raster(2, 1, vec![100, 15]));
    }

    #[test]
    fn doubling_replicates_and_odd_factors_weight_by_overlap() {
        let src = raster(2, 1, vec![10, 200]);
        assert_eq!(resize(&src, 2.0).unwrap(), raster(4, 2, vec![10, 10, 200, 200, 10, 10, 200, 200]));
        // 3 -> 2 pixels: each output covers 1.5 source pixels.
        let src = raster(3, 1, vec![0, 90, 180]);
        assert_eq!(resize(&src, 2.0 / 3.0).unwrap(), raster(2, 1, vec![30, 150]));
        // Tiny images never shrink below one pixel.
        assert_eq!(resize(&raster(1, 1, vec![7]), 0.01).unwrap(), raster(1, 1, vec![7]));
        assert!(resize(&raster(1, 1, vec![7]), 1e9).unwrap_err().contains("larger than"));
    }

    #[test]
    fn palette_is_fixed_distinct_and_never_white() {
        let colours: Vec<[u8; 3]> = (1..=64).map(object_colour).collect();
        for (i, a) in colours.iter().enumerate() {
            assert_ne!(*a, [255; 3]);
            for b in &colours[i + 1..] {
                assert_ne!(a, b);
            }
        }
        assert_eq!(object_colour(1), object_colour(1));
    }
}
