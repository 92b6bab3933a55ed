//! `write_png`: the sink that writes an [`Image`](regionink_core::Image) or a visualization of
//! one channel of [`Buffers`](regionink_core::Buffers) as an 8-bit PNG.
//!
//! The pixels are those of [`visualize`](crate::visualize::visualize) (the `visualize` stage),
//! defined in [`crate::visualize`]; this module only encodes them, in the smallest colour type
//! that holds them: RGBA images as RGBA, float images and `channel: Depth` as 8-bit greyscale,
//! `Normal` and `Object` as RGB. `scale` resizes with the same box filter. Encoding is
//! deterministic: same value and parameters, same bytes.

use regionink_core::stage::{input, write_sink};
use regionink_core::{Context, Inputs, Outputs, Params, PortSpec, Stage, StageError, Value, ValueKind};
use serde::{Deserialize, Serialize};

use crate::codec::{PngColour, encode_png};
use crate::visualize::visualize_raster;
pub use crate::visualize::{Channel, DEPTH_FAR_GREY, object_colour};

/// Parameters of `write_png`.
#[derive(Serialize, Deserialize, Clone, Debug, Params)]
#[serde(default, deny_unknown_fields)]
pub struct WritePngParams {
    /// output PNG file, relative to the graph folder
    #[param(required, writes = "PNG")]
    pub path: String,
    /// for Buffers input: Depth | Normal | Object | Albedo | Material
    pub channel: Channel,
    /// resize factor when writing, box-filtered (0.5 writes 2x buffers at image size)
    #[param(positive)]
    pub scale: f32,
}

impl Default for WritePngParams {
    fn default() -> Self {
        Self { path: String::new(), channel: Channel::Depth, scale: 1.0 }
    }
}

/// The `write_png` stage.
pub struct WritePng;

impl Stage for WritePng {
    type Params = WritePngParams;

    fn name(&self) -> &'static str {
        "write_png"
    }
    fn version(&self) -> u32 {
        1
    }
    fn doc(&self) -> &'static str {
        "Writes an image as an 8-bit PNG, or visualizes one channel of buffers: depth as grey (near dark, \
         far light), normals as RGB (n*0.5+0.5), object and material ids as palette colours, albedo as sRGB; \
         or draws lines as black 1 px anti-aliased strokes; background white."
    }
    fn inputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::any_of(
            "image",
            &[ValueKind::Image, ValueKind::Buffers, ValueKind::Lines],
            "the image, buffers or lines to write",
        )]
    }
    fn run(&self, ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let value = input(inputs, "image")?;
        write_sink(ctx, &p.path, || render_png(value, p))
    }
}

/// The PNG bytes `write_png` writes for `value`: the pixels of
/// [`visualize`](crate::visualize::visualize), grey as `L8` and RGB as `Rgb8`.
pub fn render_png(value: &Value, p: &WritePngParams) -> Result<Vec<u8>, String> {
    let raster = visualize_raster(value, p.channel, p.scale)?;
    let color = match raster.channels {
        1 => PngColour::L8,
        3 => PngColour::Rgb8,
        _ => PngColour::Rgba8,
    };
    encode_png(raster.width, raster.height, &raster.samples, color)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validate_names_the_parameter() {
        let p = WritePngParams { path: " ".into(), scale: f32::NAN, ..Default::default() };
        let issues = regionink_core::stage::param_issues(&WritePng, &p);
        let names: Vec<&str> = issues.iter().map(|i| i.param.as_str()).collect();
        assert_eq!(names, ["path", "scale"]);
        assert!(
            regionink_core::stage::param_issues(
                &WritePng,
                &WritePngParams { path: "a.png".into(), ..Default::default() }
            )
            .is_empty()
        );
    }
}
