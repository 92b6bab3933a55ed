//! The stages: `planar_map`, `prefilter`, and the debug pictures `planar_image` and
//! `write_planar_svg`.

use std::sync::Arc;

use glam::DVec2;
use regionink_core::stage::{outputs, typed_input, write_sink};
use regionink_core::{
    Buffers, Context, ImageData, Inputs, Lines, Outputs, Params, PlanarMap, PortSpec, Stage, StageError, Value,
    ValueKind,
};
use serde::{Deserialize, Serialize};

use crate::build::{LongerReach, Tolerances, build_topology, build_topology_reaching, segments_of};
use crate::correspond::{between_keyframes, need_lines};
use crate::debug::{Picture, picture, svg};
use crate::labels::finish;
use crate::prefilter::{Coherence, PrefilterParams, prefilter_coherent};

/// Parameters of `planar_map`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Params)]
#[serde(default, deny_unknown_fields)]
pub struct PlanarMapParams {
    /// px; a dangling end within this distance of a line or the frame snaps onto it, closing
    /// T-junctions that miss by under a pixel (0 is off)
    #[param(min = 0.0, max = 100.0)]
    pub snap_tolerance: f64,
    /// px; points closer than this merge (0 merges identical points only)
    #[param(min = 0.0, max = 10.0)]
    pub merge_distance: f64,
    /// px; a dangling end that stops short of a line straight ahead of it, within this distance,
    /// extends onto it (an occluded line ends where its visibility flips, up to a pixel or two
    /// before the contour that hides it), and one that ends beside another dangling end joins
    /// it (0 is off)
    #[param(min = 0.0, max = 100.0)]
    pub extend_tolerance: f64,
}

impl Default for PlanarMapParams {
    fn default() -> Self {
        Self { snap_tolerance: 0.5, merge_distance: 0.05, extend_tolerance: 2.0 }
    }
}

impl PlanarMapParams {
    /// As clean-up tolerances.
    pub fn tolerances(&self) -> Tolerances {
        Tolerances {
            snap_tolerance: self.snap_tolerance,
            merge_distance: self.merge_distance,
            extend_tolerance: self.extend_tolerance,
        }
    }
}

fn lines_in(inputs: &Inputs) -> Result<&Arc<Lines>, StageError> {
    typed_input(inputs, "lines")
}
pub(crate) fn buffers_in(inputs: &Inputs) -> Result<&Arc<Buffers>, StageError> {
    typed_input(inputs, "buffers")
}
pub(crate) fn map_in(inputs: &Inputs) -> Result<&Arc<PlanarMap>, StageError> {
    typed_input(inputs, "map")
}

/// Buffers must cover the image at their scale.
fn check_sizes(width: u32, height: u32, b: &Buffers) -> Result<(), StageError> {
    let (ew, eh) = ((f64::from(width) * f64::from(b.scale)).round(), (f64::from(height) * f64::from(b.scale)).round());
    if (f64::from(b.width) - ew).abs() > 1.0 || (f64::from(b.height) - eh).abs() > 1.0 {
        return Err(StageError::new(format!(
            "the buffers ({} x {} at scale {}) are not of the {width} x {height} image the lines were drawn in",
            b.width, b.height, b.scale
        )));
    }
    Ok(())
}

/// The `planar_map` stage.
pub struct PlanarMapStage;

/// Builds the planar map of `lines` with `buffers` (the function behind `planar_map`).
pub fn planar_map(lines: &Lines, buffers: &Buffers, p: &PlanarMapParams) -> Result<PlanarMap, StageError> {
    check_sizes(lines.width, lines.height, buffers)?;
    let segments = segments_of(lines);
    let map = finish(build_topology(lines.width, lines.height, &segments, p.tolerances())?, buffers)?;
    let leaked = leaked_area(&map);
    if leaked < LEAK_SHARE * f64::from(lines.width) * f64::from(lines.height) || p.extend_tolerance <= 0.0 {
        return Ok(map);
    }
    // An object's outline is open (a line stops short of the one it meets by more than
    // `extend_tolerance`) and part of the object is one region with the background: the ends
    // that leave the gap reach farther, and the map that closes the leak is taken.
    let ends = leaking_ends(&map, buffers, leaked);
    if ends.is_empty() {
        return Ok(map);
    }
    for factor in [1.5, 2.0, 3.0] {
        let longer = LongerReach::new(ends.iter().copied(), p.extend_tolerance * factor);
        let topo = build_topology_reaching(lines.width, lines.height, &segments, p.tolerances(), &longer)?;
        let again = finish(topo, buffers)?;
        if leaked_area(&again) * 2.0 < leaked {
            return Ok(again);
        }
    }
    Ok(map)
}

/// A map leaks when its background regions hold this share of the frame in object pixels.
const LEAK_SHARE: f64 = 1e-3;

/// px; an end is at the object's edge when object and background pixels both lie this close.
const EDGE_RADIUS: f64 = 3.0;

/// The dangling ends that may leave a leak open: the free ends of curves inside a background
/// region holding at least a tenth of the `leaked` object pixels, where the object meets the
/// background (an interior line's end, all object around it, keeps its reach).
fn leaking_ends(map: &PlanarMap, buffers: &Buffers, leaked: f64) -> Vec<DVec2> {
    let leaking: Vec<bool> = map
        .regions
        .iter()
        .map(|r| r.background && r.area * (1.0 - f64::from(r.background_fraction)) >= 0.1 * leaked)
        .collect();
    let mut ends_at = vec![0u32; map.vertices.len()];
    for c in map.curves.iter().filter(|c| !c.closed) {
        if let (Some(&a), Some(&b)) = (c.vertices.first(), c.vertices.last()) {
            ends_at[a as usize] += 1;
            ends_at[b as usize] += 1;
        }
    }
    let mut ends: Vec<DVec2> = map
        .curves
        .iter()
        .filter(|c| !c.closed && c.left == c.right && leaking.get(c.left as usize).copied().unwrap_or(false))
        .flat_map(|c| [c.vertices.first().copied(), c.vertices.last().copied()])
        .flatten()
        .filter(|&v| ends_at[v as usize] == 1)
        .map(|v| map.vertices[v as usize])
        .filter(|&q| at_the_object_edge(buffers, q, EDGE_RADIUS))
        .collect();
    ends.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    ends.dedup();
    ends
}

/// Whether buffer pixels of the object and of the background both lie within `radius` image px
/// of `p`.
fn at_the_object_edge(buffers: &Buffers, p: DVec2, radius: f64) -> bool {
    let scale = f64::from(buffers.scale);
    let (bw, bh) = (i64::from(buffers.width), i64::from(buffers.height));
    let (cx, cy, r) = (p.x * scale, p.y * scale, radius * scale);
    let (x0, x1) = (((cx - r).floor() as i64).max(0), ((cx + r).ceil() as i64).min(bw - 1));
    let (y0, y1) = (((cy - r).floor() as i64).max(0), ((cy + r).ceil() as i64).min(bh - 1));
    let (mut object, mut background) = (false, false);
    for y in y0..=y1 {
        for x in x0..=x1 {
            let (dx, dy) = (x as f64 + 0.5 - cx, y as f64 + 0.5 - cy);
            if dx * dx + dy * dy > r * r {
                continue;
            }
            let i = (y * bw + x) as usize;
            if buffers.is_background(i) || !buffers.depth[i].is_finite() {
                background = true;
            } else {
                object = true;
            }
            if object && background {
                return true;
            }
        }
    }
    false
}

/// The object pixels' area (px²) inside background regions.
fn leaked_area(map: &PlanarMap) -> f64 {
    map.regions.iter().filter(|r| r.background).map(|r| r.area * (1.0 - f64::from(r.background_fraction))).sum()
}

impl Stage for PlanarMapStage {
    type Params = PlanarMapParams;
    fn name(&self) -> &'static str {
        "planar_map"
    }
    // 3: points within 1e-6 px of a segment always split it (the clean-up's step 5).
    // 6: a map whose background regions hold object pixels is built again with a longer reach.
    // 7: ... for the ends at the object's edge inside those regions only.
    fn version(&self) -> u32 {
        7
    }
    fn doc(&self) -> &'static str {
        "Builds the planar map of a drawing (SPEC 3): the constrained Delaunay triangulation of every visible \
         segment and the image frame (crossings split), regions across non-constraint edges, curves between \
         junctions with their left and right regions, one variable per adjacent region pair and per interior \
         curve, and per region its area, neighbours, island flag, background flag and depth percentiles from a \
         label image at depth-buffer resolution. Extensions of the paper: near-duplicate points merge and \
         dangling ends within snap_tolerance snap onto the line or frame they miss, and ends that stop \
         short of a line straight ahead, or beside another end (within extend_tolerance), join it; when the \
         background regions still hold object pixels (over 0.1 % of the frame: an object's outline left \
         open), the map is built again with the free ends inside those regions, where the object meets the \
         background, reaching 1.5, 2 or 3 times as far, and the first that halves the leak is taken."
    }
    fn inputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![
            PortSpec::new("lines", ValueKind::Lines, "the visible lines"),
            PortSpec::new("buffers", ValueKind::Buffers, "the depth buffer the lines were extracted with"),
        ]
    }
    fn outputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("map", ValueKind::PlanarMap, "regions, curves and variables")]
    }
    fn run(&self, ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let (lines, buffers) = (lines_in(inputs)?, buffers_in(inputs)?);
        let map = planar_map(lines, buffers, p)?;
        if map.stats.non_finite_segments > 0 {
            ctx.warn(format!("{} segment(s) with a non-finite coordinate were dropped", map.stats.non_finite_segments));
        }
        if map.stats.unclaimed_pixels > 0 {
            ctx.warn(format!("{} label pixel(s) were claimed by no triangle", map.stats.unclaimed_pixels));
        }
        Ok(outputs([("map", Value::PlanarMap(Arc::new(map)))]))
    }
}

/// The `prefilter` stage.
pub struct PrefilterStage;

impl Stage for PrefilterStage {
    type Params = PrefilterParams;
    fn name(&self) -> &'static str {
        "prefilter"
    }
    fn version(&self) -> u32 {
        3
    }
    fn doc(&self) -> &'static str {
        "Simplifies a planar map before optimization (SPEC 4, paper 3.5): deletes interior curves shorter than \
         sqrt(alpha), islands with area below alpha (with the curves around them) and, as an extension, \
         sub-pixel slivers (merged into the neighbour they share the longest boundary with), until nothing \
         changes; rebuilds the map and draws one z per variable uniformly in [0.1, 0.2] from the seed. Over a \
         shot, `keyframe_stride` keeps it coherent (SPEC 9): every frame but frame 0 decides with hysteresis \
         around what its keyframes deleted on the same mesh edges (matched through the `lines` input)."
    }
    fn inputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![
            PortSpec::new("map", ValueKind::PlanarMap, "the planar map"),
            PortSpec::new("buffers", ValueKind::Buffers, "the depth buffer (for the rebuilt map's labels)"),
            crate::correspond::lines_port(),
        ]
    }
    fn keyframes(&self, p: &Self::Params, frame: i64) -> Vec<i64> {
        if p.keyframe_stride == 0 { Vec::new() } else { regionink_core::chained_keyframes(frame, p.keyframe_stride) }
    }
    fn outputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("map", ValueKind::PlanarMap, "the prefiltered map, with its initial z")]
    }
    fn run(&self, ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let (map, buffers) = (map_in(inputs)?, buffers_in(inputs)?);
        check_sizes(map.width, map.height, buffers)?;
        let coherence = coherence_of(ctx, inputs, p)?;
        let out = prefilter_coherent(map, buffers, p, coherence.as_ref(), &|| ctx.check_cancelled())?;
        Ok(outputs([("map", Value::PlanarMap(Arc::new(out)))]))
    }
}

/// What this frame's keyframes deleted, for its prefilter (none at frame 0 or without
/// `keyframe_stride`).
fn coherence_of(ctx: &Context, inputs: &Inputs, p: &PrefilterParams) -> Result<Option<Coherence>, StageError> {
    let frame = ctx.frame().frame;
    let asked = PrefilterStage.keyframes(p, frame);
    if asked.is_empty() {
        return Ok(None);
    }
    let lines: &Arc<Lines> = typed_input(inputs, "lines").map_err(|_| need_lines())?;
    let keyframes = ctx.keyframes();
    let handed: Vec<i64> = keyframes.iter().map(|k| k.frame).collect();
    let between = between_keyframes(frame, &asked, &handed)?;
    let mut seen = Vec::with_capacity(keyframes.len());
    for k in keyframes {
        let input = typed_input::<PlanarMap>(&k.inputs, "map")?;
        let key_lines = typed_input::<Lines>(&k.inputs, "lines").map_err(|_| need_lines())?;
        let Some(Value::PlanarMap(output)) = k.outputs.get("map") else {
            return Err(StageError::new(format!("keyframe {} gave no prefiltered map", k.frame)));
        };
        seen.push((input.as_ref(), key_lines.as_ref(), output.as_ref()));
    }
    Ok(Some(Coherence::new(lines, &seen, between)))
}

/// Parameters of `planar_image`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, Params)]
#[serde(default, deny_unknown_fields)]
pub struct PlanarImageParams {
    /// Regions | Topology
    pub picture: Picture,
    /// seed of the colours
    pub seed: u64,
}

/// The `planar_image` stage.
pub struct PlanarImageStage;

impl Stage for PlanarImageStage {
    type Params = PlanarImageParams;
    fn name(&self) -> &'static str {
        "planar_image"
    }
    fn version(&self) -> u32 {
        1
    }
    fn doc(&self) -> &'static str {
        "Draws a planar map at image resolution (paper figure 6): `Regions`, one random colour per region from \
         the label image; `Topology`, the curves as 2 px strokes on white, one random colour per variable."
    }
    fn inputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("map", ValueKind::PlanarMap, "the planar map")]
    }
    fn outputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("image", ValueKind::Image, "the picture, RGBA")]
    }
    fn run(&self, _ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let map = map_in(inputs)?;
        let rgba = picture(map, p.picture, p.seed).map_err(StageError::new)?;
        Ok(outputs([("image", Value::image(map.width, map.height, ImageData::Rgba8(rgba)))]))
    }
}

/// Parameters of `write_planar_svg`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, Params)]
#[serde(default, deny_unknown_fields)]
pub struct WritePlanarSvgParams {
    /// output SVG file, relative to the graph folder
    #[param(required, writes = "SVG")]
    pub path: String,
    /// Regions | Topology
    pub picture: Picture,
    /// seed of the colours
    pub seed: u64,
}

/// The `write_planar_svg` stage.
pub struct WritePlanarSvgStage;

impl Stage for WritePlanarSvgStage {
    type Params = WritePlanarSvgParams;
    fn name(&self) -> &'static str {
        "write_planar_svg"
    }
    fn version(&self) -> u32 {
        1
    }
    fn doc(&self) -> &'static str {
        "Writes a planar map as SVG: `Regions`, each region's triangles as one filled path in a random colour; \
         `Topology`, each curve as a polyline coloured by its variable (with data-curve / data-variable attributes)."
    }
    fn inputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("map", ValueKind::PlanarMap, "the planar map")]
    }
    fn run(&self, ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let map = map_in(inputs)?;
        write_sink(ctx, &p.path, || Ok(svg(map, p.picture, p.seed).into_bytes()))
    }
}
