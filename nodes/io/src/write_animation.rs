//! `write_animation`: the sink that writes a frame range as one animated PNG (APNG), looping,
//! each frame shown `1 / fps` seconds: the shot's preview.
//!
//! Over a range the engine keeps each frame's picture (`gather_frame`: the pixels of
//! [`visualize`](crate::visualize::visualize) at `scale`, as RGBA) and writes the file once after
//! the last frame (`write_gathered`); run on one frame it writes a one-frame animation. Every
//! frame must have the first frame's size.

use regionink_core::stage::input;
use regionink_core::{Context, Inputs, Outputs, Params, PortSpec, Stage, StageError, ValueKind};
use serde::{Deserialize, Serialize};

use crate::visualize::{Channel, visualize_raster};

/// Parameters of `write_animation`.
#[derive(Serialize, Deserialize, Clone, Debug, Params)]
#[serde(default, deny_unknown_fields)]
pub struct WriteAnimationParams {
    /// output animated PNG (APNG) file, relative to the graph folder; one file for the range
    #[param(required, writes = "APNG")]
    pub path: String,
    /// for Buffers input: Depth | Normal | Object | Albedo | Material
    pub channel: Channel,
    /// resize factor when writing, box-filtered (0.5 makes a half-size preview)
    #[param(positive)]
    pub scale: f32,
}

impl Default for WriteAnimationParams {
    fn default() -> Self {
        Self { path: String::new(), channel: Channel::Depth, scale: 1.0 }
    }
}

/// The `write_animation` stage.
pub struct WriteAnimation;

/// A gathered frame: width and height (little-endian u32), then RGBA8 samples.
fn pack(width: u32, height: u32, rgba: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(8 + rgba.len());
    out.extend_from_slice(&width.to_le_bytes());
    out.extend_from_slice(&height.to_le_bytes());
    out.extend_from_slice(rgba);
    out
}

fn unpack(frame: &[u8]) -> Option<(u32, u32, &[u8])> {
    let w = u32::from_le_bytes(frame.get(0..4)?.try_into().ok()?);
    let h = u32::from_le_bytes(frame.get(4..8)?.try_into().ok()?);
    Some((w, h, &frame[8..]))
}

/// The frame delay of `fps` as the fraction APNG stores (1/24 s at 24 fps, 1001/30000 at
/// 29.97).
fn delay(fps: f64) -> (u16, u16) {
    if (fps - fps.round()).abs() < 1e-9 && (1.0..=65535.0).contains(&fps) {
        return (1, fps.round() as u16);
    }
    let den = (fps * 1000.0).round().clamp(1.0, 65535.0) as u16;
    (1000, den)
}

impl Stage for WriteAnimation {
    type Params = WriteAnimationParams;

    fn name(&self) -> &'static str {
        "write_animation"
    }
    fn version(&self) -> u32 {
        1
    }
    fn doc(&self) -> &'static str {
        "Writes the frames of a range as one looping animated PNG (APNG) at the graph's fps: images as \
         they are, buffers as write_png draws them, lines as black strokes on white; scale makes a \
         smaller preview. One file for the whole range, written after its last frame."
    }
    fn inputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::any_of(
            "image",
            &[ValueKind::Image, ValueKind::Buffers, ValueKind::Lines],
            "the picture of each frame",
        )]
    }
    fn gathers_frames(&self, _p: &Self::Params) -> bool {
        true
    }
    fn gather_frame(&self, _ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Vec<u8>, StageError> {
        let raster = visualize_raster(input(inputs, "image")?, p.channel, p.scale).map_err(StageError::new)?;
        let (w, h) = (raster.width, raster.height);
        let image = raster.into_rgba();
        let regionink_core::ImageData::Rgba8(rgba) = &image.data else {
            return Err(StageError::new("the picture is not RGBA"));
        };
        Ok(pack(w, h, rgba))
    }
    fn write_gathered(&self, ctx: &Context, frames: &[Vec<u8>], p: &Self::Params) -> Result<(), StageError> {
        let path = ctx.resolve(&p.path);
        let mut size = None;
        let mut pixels = Vec::with_capacity(frames.len());
        for (k, f) in frames.iter().enumerate() {
            let (w, h, rgba) = unpack(f).ok_or_else(|| StageError::new("a gathered frame is truncated"))?;
            match size {
                None => size = Some((w, h)),
                Some(s) if s != (w, h) => {
                    return Err(StageError::file(
                        &path,
                        format!("frame {k} of the range is {w} x {h}, the first was {} x {}", s.0, s.1),
                    ));
                }
                Some(_) => {}
            }
            pixels.push(rgba.to_vec());
        }
        let (w, h) = size.ok_or_else(|| StageError::file(&path, "no frame to write"))?;
        let bytes = regionink_draw::encode_apng(w, h, &pixels, delay(ctx.frame().fps))
            .map_err(|e| StageError::file(&path, e))?;
        ctx.write_file(&path, &bytes)
    }
    fn run(&self, ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let frame = self.gather_frame(ctx, inputs, p)?;
        self.write_gathered(ctx, &[frame], p)?;
        Ok(Outputs::new())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delays_are_exact_fractions_of_the_rate() {
        assert_eq!(delay(24.0), (1, 24));
        assert_eq!(delay(29.97), (1000, 29970));
        assert_eq!(delay(0.5), (1000, 500));
    }

    #[test]
    fn frames_pack_and_unpack() {
        let f = pack(2, 1, &[1, 2, 3, 4, 5, 6, 7, 8]);
        assert_eq!(unpack(&f), Some((2, 1, &[1u8, 2, 3, 4, 5, 6, 7, 8][..])));
        assert_eq!(unpack(&[1, 2]), None);
    }
}
