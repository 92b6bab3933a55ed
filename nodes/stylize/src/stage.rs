//! The stages `stylize` (a drawing to a [`Styled`] scene) and `composite` (a scene to a picture,
//! PNG and SVG).

use std::sync::Arc;

use regionink_core::stage::{input, outputs, typed_input, write_sink};
use regionink_core::{
    Context, ImageData, Inputs, Lines, Outputs, ParamIssue, Params, PortSpec, Simplified, Stage, StageError, Styled,
    Value, ValueKind,
};
use serde::{Deserialize, Serialize};

use crate::composite::{SvgStrokes, check_size, rasterize_styled, styled_svg};
use crate::style::{StyleParams, stylize_on};
use crate::surface::Surface;

pub use regionink_planar::unsimplified;

/// The `stylize` stage.
pub struct StylizeStage;

fn drawing(inputs: &Inputs, port: &str, colour_seed: u64) -> Result<Arc<Simplified>, StageError> {
    let value = input(inputs, port)?;
    if let Some(s) = value.as_simplified() {
        return Ok(s.clone());
    }
    let map = value
        .as_planar_map()
        .ok_or_else(|| StageError::new(format!("input `{port}` is neither Simplified nor a PlanarMap")))?;
    let buffers = inputs.get("buffers").and_then(Value::as_buffers).ok_or_else(|| {
        StageError::new(format!(
            "input `{port}` is a PlanarMap: connect `buffers` (the buffers it was built with) for its regions' normals"
        ))
    })?;
    Ok(Arc::new(unsimplified(map, buffers, colour_seed)?))
}

impl Stage for StylizeStage {
    type Params = StyleParams;
    fn name(&self) -> &'static str {
        "stylize"
    }
    fn version(&self) -> u32 {
        3
    }
    fn doc(&self) -> &'static str {
        "Stylizes a drawing (SPEC 7): kept curves chained through junctions into strokes, the stroke modifiers \
         applied in order (Smooth, Wobble, Width, Taper, Sketchy, Colour, Opacity), regions filled by the region \
         style (None, Transferred, Palette, Shaded, Toon) inside the same displaced curves the strokes follow. \
         With `fills_from` (a PlanarMap), the fills are that map's regions on its own geometry instead: the naive \
         comparison of paper figure 8b. Wobble and Sketchy with `space: Surface` read their noise on the model's \
         rest-pose surface through the `lines` input, so it moves with the object in a sequence."
    }
    fn validate(&self, p: &Self::Params) -> Vec<ParamIssue> {
        p.issues().into_iter().map(|(name, msg)| ParamIssue::new(name, msg)).collect()
    }
    fn inputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![
            PortSpec::any_of(
                "drawing",
                &[ValueKind::Simplified, ValueKind::PlanarMap],
                "the drawing to stylize: a thresholded one, or a planar map taken as it is",
            ),
            PortSpec::new("buffers", ValueKind::Buffers, "the buffers the maps were built with (for PlanarMap inputs)")
                .optional(),
            PortSpec::new(
                "fills_from",
                ValueKind::PlanarMap,
                "fill this map's regions on its own geometry instead (naive comparison, figure 8b)",
            )
            .optional(),
            PortSpec::new(
                "lines",
                ValueKind::Lines,
                "the lines the drawing was built from: where `space: Surface` noise finds the surface",
            )
            .optional(),
        ]
    }
    fn outputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("styled", ValueKind::Styled, "fills and strokes as vectors")]
    }
    fn run(&self, _ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let s = drawing(inputs, "drawing", p.colour_seed)?;
        let fills = match inputs.get("fills_from") {
            Some(_) => Some(drawing(inputs, "fills_from", s.colour_seed)?),
            None => None,
        };
        if let Some(f) = &fills
            && (f.map.width, f.map.height) != (s.map.width, s.map.height)
        {
            return Err(StageError::new(format!(
                "`fills_from` is {} x {} but `drawing` is {} x {}",
                f.map.width, f.map.height, s.map.width, s.map.height
            )));
        }
        // The surface is looked up only when a modifier reads it.
        let surface = match (p.uses_surface(), inputs.get("lines")) {
            (false, _) => None,
            (true, Some(_)) => Some(Surface::new(typed_input::<Lines>(inputs, "lines")?).ok_or_else(|| {
                StageError::new("the `lines` input does not say how large the scene is (not extracted from a scene)")
            })?),
            (true, None) => {
                return Err(StageError::param(
                    "strokes",
                    "a modifier with `space: Surface` reads the surface through the extracted lines: connect the \
                     `lines` input (the lines the planar map was built from)",
                ));
            }
        };
        let styled = stylize_on(&s, p, fills.as_deref(), surface.as_ref());
        Ok(outputs([("styled", Value::Styled(Arc::new(styled)))]))
    }
}

/// Parameters of `composite`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Params)]
#[serde(default, deny_unknown_fields)]
pub struct CompositeParams {
    /// output pixels per drawing pixel (4 gives 7680 x 4320 from 1920 x 1080)
    pub scale: f64,
    /// PNG file to write, relative to the graph folder
    #[param(writes = "PNG")]
    pub png: String,
    /// SVG file to write, relative to the graph folder
    #[param(writes = "SVG")]
    pub svg: String,
    /// the SVG's strokes: Outlines (the PNG's filled outline polygons, exact) | CentreLines (editable `<path
    /// fill="none">` centre lines, round caps and joins, one stroke-width: the length-weighted mean of the
    /// width profile, the whole profile in `data-widths`)
    pub svg_strokes: SvgStrokes,
}

impl Default for CompositeParams {
    fn default() -> Self {
        Self { scale: 1.0, png: String::new(), svg: String::new(), svg_strokes: SvgStrokes::Outlines }
    }
}

/// The `composite` stage.
pub struct CompositeStage;

/// PNG bytes of straight RGBA8 pixels, with the one encoder setting of `regionink_draw`.
pub fn encode_png(width: u32, height: u32, rgba: &[u8]) -> Result<Vec<u8>, String> {
    regionink_draw::encode_png(width, height, rgba, regionink_draw::PngColour::Rgba8)
}

impl Stage for CompositeStage {
    type Params = CompositeParams;
    fn name(&self) -> &'static str {
        "composite"
    }
    fn version(&self) -> u32 {
        // 2: the SVG's paper, fills and strokes are Inkscape layers.
        2
    }
    fn doc(&self) -> &'static str {
        "Composites a styled drawing: paper, fills, strokes, anti-aliased (tiny-skia) at any scale; outputs the \
         picture and optionally writes it as PNG and as SVG (three Inkscape layers, paper, fills and strokes; one \
         path per region, id region-N, and per stroke, id curves-A-B-..., -pass-K for sketchy overdraw; strokes \
         as the PNG's outline polygons, or with `svg_strokes: CentreLines` as editable centre lines)."
    }
    fn validate(&self, p: &Self::Params) -> Vec<ParamIssue> {
        let mut issues = Vec::new();
        if !(p.scale.is_finite() && p.scale > 0.0 && p.scale <= 16.0) {
            issues.push(ParamIssue::new("scale", format!("must be in (0, 16], got {}", p.scale)));
        }
        if !p.png.trim().is_empty() && p.png.trim() == p.svg.trim() {
            issues.push(ParamIssue::new("svg", "png and svg name the same file"));
        }
        issues
    }
    fn inputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("styled", ValueKind::Styled, "the styled drawing")]
    }
    fn outputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("image", ValueKind::Image, "the picture, straight RGBA")]
    }
    fn run(&self, ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let styled: &Arc<Styled> = typed_input(inputs, "styled")?;
        check_size(styled, p.scale).map_err(|e| StageError::new(format!("parameter `scale`: {e}")))?;
        let (w, h, rgba) = rasterize_styled(styled, p.scale).map_err(StageError::new)?;
        if !p.png.trim().is_empty() {
            write_sink(ctx, &p.png, || encode_png(w, h, &rgba))?;
        }
        if !p.svg.trim().is_empty() {
            write_sink(ctx, &p.svg, || Ok(styled_svg(styled, p.svg_strokes).into_bytes()))?;
        }
        Ok(outputs([("image", Value::image(w, h, ImageData::Rgba8(rgba)))]))
    }
}
