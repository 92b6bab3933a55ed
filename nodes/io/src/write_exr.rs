//! `write_exr`: the sink that writes [`Buffers`] or a float image as an OpenEXR file, for
//! inspection in standard tools and for exact (lossless `f32`) export.
//!
//! Owns the EXR layout of buffers — one scan-line layer, all channels `f32`, at buffer
//! resolution:
//! - `Z`: normalized depth, object pixels `0` (nearest) ..= `1` (farthest). **Background pixels
//!   stay `+inf`**, exactly as in [`Buffers::depth`] (viewers show them as the brightest value;
//!   mask with `id == 0`). The camera distances depth 0 and 1 stand for are stored in the header
//!   attribute `regionink_depth_range` (`V2f`: near, far).
//! - `N.X`, `N.Y`, `N.Z`: the unit world-space normal, zero on background.
//! - `id`: object index + 1 as `f32` (exact up to 2^24 objects), `0` on background.
//!
//! A `GrayF32` image becomes one channel `Y`. An 8-bit RGBA image is refused (write it with
//! `write_png`). Channels are stored in OpenEXR's alphabetical order (`N.X N.Y N.Z Z id`).
//! Compression `Zip` (default, lossless ZIP over 16 scan lines) or `None`. Encoding is
//! single-threaded and deterministic: same value, same bytes.

use regionink_core::stage::{input, write_sink};
use regionink_core::{
    Buffers, Context, Image, ImageData, Inputs, Outputs, Params, PortSpec, Stage, StageError, Value, ValueKind,
};
use serde::{Deserialize, Serialize};

pub use crate::codec::ExrCompression;
use crate::codec::{check_buffers, check_image, encode_exr};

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
    fn version(&self) -> u32 {
        1
    }
    fn doc(&self) -> &'static str {
        "Writes buffers as an OpenEXR file with f32 channels Z (normalized depth, background +inf), \
         N.X/N.Y/N.Z (normal) and id (object index + 1, 0 on background); a float image as one channel Y."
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
    check_buffers(b)?;
    let normal = |k: usize| b.normal.iter().map(|n| n[k]).collect::<Vec<f32>>();
    let channels = vec![
        ("Z", b.depth.clone()),
        ("N.X", normal(0)),
        ("N.Y", normal(1)),
        ("N.Z", normal(2)),
        ("id", b.object.iter().map(|&o| o as f32).collect()),
    ];
    encode_exr(b.width, b.height, channels, compression, Some(b.depth_range))
}

fn image_exr(image: &Image, compression: ExrCompression) -> Result<Vec<u8>, String> {
    check_image(image)?;
    match &image.data {
        ImageData::GrayF32(d) => encode_exr(image.width, image.height, vec![("Y", d.clone())], compression, None),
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
