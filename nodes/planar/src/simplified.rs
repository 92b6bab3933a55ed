//! The stages `threshold` (a planar map and its optimized priorities to a [`Simplified`] drawing,
//! SPEC 6) and `simplified_image` (its picture, paper figure 6c).

use std::sync::Arc;

use regionink_core::stage::{outputs, typed_input};
use regionink_core::{
    Buffers, Context, Image, ImageData, Inputs, Lines, Outputs, Params, PortSpec, Priorities, Simplified, Stage,
    StageError, Value, ValueKind,
};
use serde::{Deserialize, Serialize};
use tiny_skia::Pixmap;

use crate::debug::stroke_curves;
use crate::stage::{buffers_in, map_in};
use crate::threshold::{RegionColours, TAU, colour_by_patch, colour_by_surface, threshold_with};

/// The input `priorities`.
pub fn priorities_in(inputs: &Inputs) -> Result<&Arc<Priorities>, StageError> {
    typed_input(inputs, "priorities")
}
fn simplified_in(inputs: &Inputs) -> Result<&Arc<Simplified>, StageError> {
    typed_input(inputs, "simplified")
}

/// Parameters of `threshold`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Params)]
#[serde(default, deny_unknown_fields)]
pub struct ThresholdParams {
    /// priorities below this are deleted
    #[param(min = 0.0, max = 1.0)]
    pub tau: f32,
    /// seed of the original regions' colours, as planar_image's seed
    pub colour_seed: u64,
    /// silhouettes before details: keep the outline of a part of an object that would merge into
    /// what encloses it while lines inside it are kept (false: every variable below tau goes)
    pub silhouettes: bool,
    /// how region colours are keyed: ByRegion (each region of the frame its own) | BySurface (by
    /// the object and the way its surface faces, so a region keeps its colour from frame to frame)
    /// | ByPatch (by the surface patch it shows most, steadier still; needs the `lines` input)
    pub colours: RegionColours,
}

impl Default for ThresholdParams {
    fn default() -> Self {
        Self { tau: TAU, colour_seed: 0, silhouettes: true, colours: RegionColours::ByRegion }
    }
}

/// The `threshold` stage.
pub struct ThresholdStage;

impl Stage for ThresholdStage {
    type Params = ThresholdParams;
    fn name(&self) -> &'static str {
        "threshold"
    }
    // 6: in a shot, kept interior curves drawn without the run their keyframes deleted at a free end.
    fn version(&self) -> u32 {
        6
    }
    fn doc(&self) -> &'static str {
        "Thresholds optimized priorities (SPEC 6): deletes every variable below tau, merges the regions a deleted \
         curve separated (transitively), rebuilds the planar map from the kept curves alone and checks that its \
         regions are exactly the merged ones; per region: its original parts, area, depth range, mean normal and \
         the colour of its largest part. Silhouettes before details (on by default): the outline of a part of an \
         object that would merge into what encloses it is kept while lines inside it are kept; the summary's \
         restored_outlines counts them."
    }
    fn inputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![
            PortSpec::new("map", ValueKind::PlanarMap, "the map the priorities were optimized on"),
            PortSpec::new("priorities", ValueKind::Priorities, "the optimized priorities"),
            PortSpec::new("buffers", ValueKind::Buffers, "the buffers the map was built with (depths, normals)"),
            PortSpec::new(
                "lines",
                ValueKind::Lines,
                "the lines the map was built from (their surface patches: `colours: ByPatch`)",
            )
            .optional(),
        ]
    }
    fn outputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("simplified", ValueKind::Simplified, "kept curves and merged regions")]
    }
    fn run(&self, _ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let (map, priorities, buffers) = (map_in(inputs)?, priorities_in(inputs)?, buffers_in(inputs)?);
        let patches = if p.colours == RegionColours::ByPatch { Some(patches_in(inputs, buffers)?) } else { None };
        let mut s = threshold_with(map, priorities, buffers, p.tau, p.colour_seed, p.silhouettes)?;
        match (p.colours, patches) {
            (RegionColours::BySurface, _) => colour_by_surface(map, &mut s, buffers),
            (RegionColours::ByPatch, Some(patches)) => colour_by_patch(map, &mut s, buffers, patches),
            _ => {}
        }
        Ok(outputs([("simplified", Value::Simplified(Arc::new(s)))]))
    }
}

/// The surface patches `colours: ByPatch` reads: the `lines` input's, with buffers that name
/// their triangles.
fn patches_in<'a>(inputs: &'a Inputs, buffers: &Buffers) -> Result<&'a [u32], StageError> {
    let lines: &Arc<Lines> = typed_input(inputs, "lines").map_err(|_| {
        StageError::param(
            "colours",
            "ByPatch colours regions by the surface patches of the lines: connect the `lines` input (the lines the \
             map was built from)",
        )
    })?;
    if lines.patches.is_empty() || buffers.triangle.is_empty() {
        return Err(StageError::param(
            "colours",
            "ByPatch needs the surface patches of `extract_lines` and buffers with triangle ids from `render_buffers` \
             (loaded buffers and lines carry none): use BySurface",
        ));
    }
    Ok(&lines.patches)
}

/// What `simplified_image` draws.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum SimplifiedPicture {
    /// Merged regions in their transferred colours, kept curves in black (paper figure 6c).
    #[default]
    RegionsAndLines,
    /// Merged regions only.
    Regions,
    /// Kept curves, black on white.
    Lines,
}

/// Parameters of `simplified_image`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, Params)]
#[serde(default, deny_unknown_fields)]
pub struct SimplifiedImageParams {
    /// RegionsAndLines | Regions | Lines
    pub picture: SimplifiedPicture,
}

/// An opaque pixmap as an RGBA image value.
pub fn opaque_image(pixmap: Pixmap) -> Value {
    let (w, h) = (pixmap.width(), pixmap.height());
    // Opaque background: premultiplied equals straight alpha.
    Value::Image(Arc::new(Image { width: w, height: h, data: ImageData::Rgba8(pixmap.take()) }))
}

/// A white pixmap of `width` x `height` (at least 1 x 1).
pub fn white_pixmap(width: u32, height: u32) -> Result<Pixmap, StageError> {
    let mut pixmap = Pixmap::new(width.max(1), height.max(1))
        .ok_or_else(|| StageError::new(format!("cannot allocate a {width} x {height} picture")))?;
    pixmap.fill(tiny_skia::Color::WHITE);
    Ok(pixmap)
}

/// Draws a simplified drawing at image resolution.
pub fn simplified_picture(s: &Simplified, which: SimplifiedPicture) -> Result<Pixmap, StageError> {
    let map = &s.map;
    let mut pixmap = white_pixmap(map.width, map.height)?;
    if which != SimplifiedPicture::Lines {
        let l = &map.labels;
        if !l.labels.is_empty() {
            let (w, h) = (map.width as usize, map.height as usize);
            let scale = f64::from(l.scale);
            let data = pixmap.data_mut();
            for y in 0..h {
                let ly = (((y as f64 + 0.5) * scale) as usize).min(l.height as usize - 1);
                for x in 0..w {
                    let lx = (((x as f64 + 0.5) * scale) as usize).min(l.width as usize - 1);
                    let region = l.labels[ly * l.width as usize + lx] as usize;
                    let [r, g, b] = s.regions.get(region).map_or([255; 3], |r| r.colour);
                    data[(y * w + x) * 4..(y * w + x) * 4 + 4].copy_from_slice(&[r, g, b, 255]);
                }
            }
        }
    }
    if which != SimplifiedPicture::Regions {
        stroke_curves(&mut pixmap, map, 1.0, &|_| Some([0, 0, 0, 255]));
    }
    Ok(pixmap)
}

/// The `simplified_image` stage.
pub struct SimplifiedImageStage;

impl Stage for SimplifiedImageStage {
    type Params = SimplifiedImageParams;
    fn name(&self) -> &'static str {
        "simplified_image"
    }
    fn version(&self) -> u32 {
        1
    }
    fn doc(&self) -> &'static str {
        "Draws a simplified drawing at image resolution (paper figure 6c): the merged regions in the colours \
         transferred from their largest original region (the colours planar_image draws the original map in \
         with the same seed) and the kept curves as 1 px black lines."
    }
    fn inputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("simplified", ValueKind::Simplified, "the simplified drawing")]
    }
    fn outputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("image", ValueKind::Image, "the picture, RGBA")]
    }
    fn run(&self, _ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let s = simplified_in(inputs)?;
        Ok(outputs([("image", opaque_image(simplified_picture(s, p.picture)?))]))
    }
}
