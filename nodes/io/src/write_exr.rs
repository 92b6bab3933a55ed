//! `write_exr`: the sink that writes [`Buffers`] or a float image as an OpenEXR file, for
//! inspection in standard tools and for exact (lossless `f32`) export.
//!
//! Owns the EXR layout of buffers, laid out for compositors (Nuke, Blender, Resolve) — one
//! scan-line layer at buffer resolution, constants and camera matrices in
//! [`crate::exr_layout`]:
//! - `Z` (`f32`): camera distance along the view axis (SPEC 1's `zc`, [`Buffers::view_depth`]),
//!   **finite everywhere**: background pixels hold [`BACKGROUND_Z`] = `1e10`, Blender's own value
//!   for "nothing", so a depth-of-field or fog node never meets an infinity.
//! - `A` (`f32`): coverage, 1 on objects and 0 on background: what marks the background.
//! - `N.X`, `N.Y`, `N.Z` (`f32`): the unit world-space normal, zero on background.
//! - `id` (`uint`): object index + 1, `0` on background (an integer channel, exact for any id).
//! - When the buffers have materials: `albedo.R`, `albedo.G`, `albedo.B` (`f32`, linear base
//!   colour; a layer `albedo` in Nuke and Blender, not the image's beauty `R G B`) and
//!   `material` (`uint`: material index + 1, 0 on background and the default material).
//!
//! Header attributes: `regionink_depth_range` (`V2f`, the distances normalized depth 0 and 1
//! stand for), `regionink_scale` (`float`, buffer pixels per image pixel), and, when the buffers
//! carry their camera, OpenEXR's standard `worldToCamera` and `worldToNDC` (`M44f`), so that
//! `load_exr` gets the buffers back whole: camera (its image being the buffers' size divided by
//! the scale, rounded), scale and normalized depth.
//!
//! A `GrayF32` image becomes one channel `Y`. An 8-bit RGBA image is refused (write it with
//! `write_png`). Channels are stored in OpenEXR's order (by name, bytewise: `A N.X N.Y N.Z Z
//! albedo.B albedo.G albedo.R id material`). Compression `Zip` (default, lossless ZIP over 16
//! scan lines) or `None`. Deterministic: same value, same bytes.

use regionink_core::stage::{input, write_sink};
use regionink_core::{
    Buffers, Context, Image, ImageData, Inputs, Outputs, Params, PortSpec, Stage, StageError, Value, ValueKind,
};
use serde::{Deserialize, Serialize};

pub use crate::codec::ExrCompression;
use crate::codec::{check_buffers, check_image, encode_exr, encode_exr_layer};
use crate::exr_layout::{BACKGROUND_Z, DEPTH_RANGE_ATTRIBUTE, SCALE_ATTRIBUTE, buffers_matrices, to_floats};

/// Parameters of `write_exr`.
#[derive(Serialize, Deserialize, Clone, Debug, Params)]
#[serde(default, deny_unknown_fields)]
pub struct WriteExrParams {
    /// output EXR file, relative to the graph folder
    #[param(required, writes = "EXR")]
    pub path: String,
    /// None | Zip (lossless)
    pub compression: ExrCompression,
}

impl Default for WriteExrParams {
    fn default() -> Self {
        Self { path: String::new(), compression: ExrCompression::Zip }
    }
}

/// The `write_exr` stage.
pub struct WriteExr;

impl Stage for WriteExr {
    type Params = WriteExrParams;

    fn name(&self) -> &'static str {
        "write_exr"
    }
    // 2: the compositor layout: Z camera distance (background 1e10), A coverage, id as uint,
    // albedo and material, the camera as worldToCamera / worldToNDC.
    fn version(&self) -> u32 {
        2
    }
    fn doc(&self) -> &'static str {
        "Writes buffers as an OpenEXR file compositors read: Z (camera distance along the view axis, \
         background 1e10), A (1 on objects, 0 on background), N.X/N.Y/N.Z (world normal), id (uint: \
         object index + 1), with materials albedo.R/G/B (linear) and material (uint), the camera as the \
         standard worldToCamera and worldToNDC header matrices; a float image as one channel Y."
    }
    fn inputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::any_of(
            "image",
            &[ValueKind::Buffers, ValueKind::Image],
            "the buffers, or a float (GrayF32) image, to write",
        )]
    }
    fn run(&self, ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let value = input(inputs, "image")?;
        write_sink(ctx, &p.path, || render_exr(value, p.compression))
    }
}

/// The EXR bytes `write_exr` writes for `value`.
pub fn render_exr(value: &Value, compression: ExrCompression) -> Result<Vec<u8>, String> {
    match value {
        Value::Buffers(b) => buffers_exr(b, compression),
        Value::Image(image) => image_exr(image, compression),
        other => Err(format!("write_exr takes Buffers or a GrayF32 Image, got {}", other.kind())),
    }
}

fn buffers_exr(b: &Buffers, compression: ExrCompression) -> Result<Vec<u8>, String> {
    use exr::image::FlatSamples::{F32, U32};
    use exr::meta::attribute::AttributeValue;
    check_buffers(b)?;
    let n = b.object.len();
    let z = (0..n).map(|i| if b.is_background(i) { BACKGROUND_Z } else { b.view_depth(b.depth[i]) }).collect();
    let normal = |k: usize| F32(b.normal.iter().map(|n| n[k]).collect());
    let mut channels = vec![
        ("Z", F32(z)),
        ("A", F32((0..n).map(|i| if b.is_background(i) { 0.0 } else { 1.0 }).collect())),
        ("N.X", normal(0)),
        ("N.Y", normal(1)),
        ("N.Z", normal(2)),
        ("id", U32(b.object.clone())),
    ];
    if !b.albedo.is_empty() {
        for (k, name) in ["albedo.R", "albedo.G", "albedo.B"].into_iter().enumerate() {
            channels.push((name, F32(b.albedo.iter().map(|a| a[k]).collect())));
        }
    }
    if !b.material.is_empty() {
        channels.push(("material", U32(b.material.clone())));
    }
    let mut attributes = exr::meta::header::LayerAttributes::default();
    if let Some((w2c, w2n)) = buffers_matrices(b) {
        attributes.world_to_camera = Some(to_floats(w2c));
        attributes.world_to_normalized_device = Some(to_floats(w2n));
    }
    let [near, far] = b.depth_range;
    let custom = [
        (DEPTH_RANGE_ATTRIBUTE, AttributeValue::FloatVec2(exr::math::Vec2(near, far))),
        (SCALE_ATTRIBUTE, AttributeValue::F32(b.scale)),
    ];
    encode_exr_layer(b.width, b.height, channels, compression, attributes, &custom)
}

fn image_exr(image: &Image, compression: ExrCompression) -> Result<Vec<u8>, String> {
    check_image(image)?;
    match &image.data {
        ImageData::GrayF32(d) => encode_exr(image.width, image.height, vec![("Y", d.clone())], compression),
        ImageData::Rgba8(_) => {
            Err("write_exr takes a float (GrayF32) image; this is an 8-bit RGBA image: write it with write_png".into())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rgba_images_and_empty_paths_are_refused() {
        let v = Value::image(1, 1, ImageData::Rgba8(vec![0; 4]));
        assert!(render_exr(&v, ExrCompression::Zip).unwrap_err().contains("write it with write_png"));
        let issues = regionink_core::stage::param_issues(&WriteExr, &WriteExrParams::default());
        assert_eq!(issues[0].param, "path");
    }
}
