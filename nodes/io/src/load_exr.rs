//! `load_exr`: a depth pass from another tool (Blender, Nuke, a renderer) or from `write_exr`,
//! as [`Buffers`], so that lines drawn elsewhere (`load_svg`) get a planar map, depth
//! percentiles and region colours like extracted ones.
//!
//! **Channels.** The depth is the channel `channel` names (default `Z`), read as the camera
//! distance along the view axis (OpenEXR's and Blender's `Z`, SPEC 1's `zc`). A name matches a
//! channel of that full name (a multi-part file's parts prefix their channels with the part's
//! name and a dot), else the one channel ending in `.NAME`; for the default `Z` a Blender
//! multilayer file's `ViewLayer.Depth.Z` is found before any other `*.Z` (such as
//! `ViewLayer.Normal.Z`). A missing or ambiguous channel is an error that lists the file's
//! channels. The other rasters come from the depth channel's siblings (same prefix: `P` =
//! `ViewLayer.` for `ViewLayer.Depth.Z`, the part before the last dot otherwise), when present:
//! - coverage `PA` or `PCombined.A`;
//! - normals `PN.X/Y/Z` (`write_exr`) or `PNormal.X/Y/Z` (Blender), taken as world-space;
//! - object ids `Pid` (`write_exr`'s index + 1) or `PIndexOB(.X)` (Blender's pass index, + 1
//!   here, since Blender's default index is 0);
//! - albedo `Palbedo.R/G/B` or `PDiffCol.R/G/B`, linear; material ids `Pmaterial` or
//!   `PIndexMA(.X)`.
//!
//! Any sample type is accepted (`half`, `float`, `uint`); integer ids are read exactly.
//!
//! **Background.** A pixel is background when its depth is not finite, not positive or at least
//! `background_depth` (default `1e9`: Blender writes `1e10`, as `write_exr` does), or when the
//! file has a coverage channel and the pixel's is below one half. Object pixels get normalized
//! depth over their own range (`depth_range` = nearest and farthest object depth), as
//! `render_buffers` makes it.
//!
//! **What is derived when absent.** Object ids: every object pixel is object 1 (one object).
//! Camera: from OpenEXR's standard `worldToCamera` and `worldToNDC` header matrices
//! ([`crate::exr_layout`]), for an image of the buffers' size divided by the scale (rounded);
//! none without them (a warning says why matrices that are no camera are ignored). Normals:
//! with a camera, from the depth, the cross product of the unprojected neighbours (the one
//! nearer in depth on each axis), turned to face the eye; with neither normals nor camera,
//! zero. Albedo and material: empty (no materials).
//!
//! **Scale** (buffer pixels per image pixel): the `scale` parameter, else the file's
//! `regionink_scale` attribute, else 1.
//!
//! The file is read through `Context::read_file` (cached on its content, watched). Bad files
//! are errors naming the file: not an EXR, truncated, deep data, a raster larger than
//! [`MAX_SIDE`] a side or [`MAX_PIXELS`] in all (checked from the header before any pixel is
//! decoded), a part of another size than the depth's.

use std::io::Cursor;
use std::sync::Arc;

use glam::{DVec2, DVec3};
use regionink_core::stage::outputs;
use regionink_core::{
    Buffers, Camera, Context, Inputs, Outputs, ParamIssue, Params, PortSpec, Stage, StageError, Value, ValueKind,
};
use serde::{Deserialize, Serialize};

use crate::codec::MAX_SIDE;
use crate::exr_layout::{SCALE_ATTRIBUTE, camera_from_matrices, from_floats};

/// The most pixels a loaded EXR part may have (8192 x 8192).
pub const MAX_PIXELS: usize = 1 << 26;

/// Parameters of `load_exr`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Params)]
#[serde(default, deny_unknown_fields)]
pub struct LoadExrParams {
    /// EXR file with a depth pass, relative to the graph file's folder
    #[param(required)]
    pub path: String,
    /// the depth channel: a full name ("ViewLayer.Depth.Z") or the end of one ("Z" also finds Blender's "ViewLayer.Depth.Z")
    pub channel: String,
    /// buffer pixels per image pixel; unset: the file's regionink_scale attribute, else 1
    #[param(min = 0.01, max = 64.0)]
    pub scale: Option<f32>,
    /// depth at or beyond which a pixel is background (Blender writes 1e10 there)
    #[param(positive)]
    pub background_depth: f32,
}

impl Default for LoadExrParams {
    fn default() -> Self {
        Self { path: String::new(), channel: "Z".into(), scale: None, background_depth: 1e9 }
    }
}

/// The `load_exr` stage.
pub struct LoadExr;

impl Stage for LoadExr {
    type Params = LoadExrParams;

    fn name(&self) -> &'static str {
        "load_exr"
    }
    fn version(&self) -> u32 {
        1
    }
    fn doc(&self) -> &'static str {
        "Loads a depth pass (Blender's Z or ViewLayer.Depth.Z, write_exr's Z, or a named channel: camera \
         distance along the view axis) as buffers: background where the depth is non-finite or at least \
         background_depth, or the coverage A is below 0.5; normalized depth over the object pixels; object ids \
         from id / IndexOB when present, else 1 on every object pixel; normals from N.* / Normal.*, else derived \
         from the depth when the camera is known, else zero; the camera from the standard worldToCamera and \
         worldToNDC header matrices."
    }
    fn validate(&self, params: &Self::Params) -> Vec<ParamIssue> {
        let mut issues = Vec::new();
        if params.path.trim().is_empty() {
            issues.push(ParamIssue::new("path", "is required: the EXR file with the depth pass to load"));
        }
        if params.channel.trim().is_empty() {
            issues.push(ParamIssue::new("channel", "must name the depth channel (\"Z\" for Blender's depth pass)"));
        }
        issues
    }
    fn outputs(&self, _params: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new(
            "buffers",
            ValueKind::Buffers,
            "the depth pass as buffers (depth, objects, normals, camera)",
        )]
    }
    fn run(&self, ctx: &Context, _inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let path = ctx.resolve(&p.path);
        let bytes = ctx.read_file(&path)?;
        let loaded = load_exr_buffers(&bytes, p).map_err(|e| StageError::file(&path, e))?;
        for warning in loaded.warnings {
            ctx.warn(format!("{}: {warning}", path.display()));
        }
        Ok(outputs([("buffers", Value::Buffers(Arc::new(loaded.buffers)))]))
    }
}

/// What [`load_exr_buffers`] makes of a file.
pub struct LoadedExr {
    /// The buffers.
    pub buffers: Buffers,
    /// What was ignored, for the node's warnings.
    pub warnings: Vec<String>,
}

/// One channel of the file, under its full name.
struct Channel<'a> {
    name: String,
    layer: usize,
    samples: &'a exr::image::FlatSamples,
}

/// The buffers of an EXR file's bytes (the whole of `load_exr` but the file read).
pub fn load_exr_buffers(bytes: &[u8], p: &LoadExrParams) -> Result<LoadedExr, String> {
    use exr::prelude::{ReadChannels as _, ReadLayers as _};
    check_header(bytes)?;
    let image = exr::prelude::read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .all_layers()
        .all_attributes()
        .non_parallel()
        .from_buffered(Cursor::new(bytes))
        .map_err(|e| format!("not a readable EXR: {e}"))?;
    let layers = &image.layer_data;
    let mut channels = Vec::new();
    for (index, layer) in layers.iter().enumerate() {
        let prefix = layer.attributes.layer_name.as_ref().map(|n| format!("{n}.")).unwrap_or_default();
        for c in &layer.channel_data.list {
            channels.push(Channel { name: format!("{prefix}{}", c.name), layer: index, samples: &c.sample_data });
        }
    }
    let depth = find_depth(&channels, p.channel.trim())?;
    let layer = &layers[depth.layer];
    let (w, h) = (layer.size.width(), layer.size.height());
    let sibling_prefix = sibling_prefix(&depth.name);
    // A sibling: the first of `names` (after the prefix) that exists, of the depth's size.
    let sibling = |names: &[&str]| -> Result<Option<&Channel>, String> {
        for name in names {
            let full = format!("{sibling_prefix}{name}");
            if let Some(c) = channels.iter().find(|c| c.name == full) {
                let size = layers[c.layer].size;
                if (size.width(), size.height()) != (w, h) {
                    return Err(format!(
                        "channel `{full}` is {} x {} pixels, the depth `{}` {w} x {h}",
                        size.width(),
                        size.height(),
                        depth.name
                    ));
                }
                return Ok(Some(c));
            }
        }
        Ok(None)
    };
    let triple = |sets: &[[&str; 3]]| -> Result<Option<[&Channel; 3]>, String> {
        for set in sets {
            if let (Some(a), Some(b), Some(c)) = (sibling(&[set[0]])?, sibling(&[set[1]])?, sibling(&[set[2]])?) {
                return Ok(Some([a, b, c]));
            }
        }
        Ok(None)
    };
    let floats = |c: &Channel| -> Vec<f32> { c.samples.values_as_f32().collect() };

    let n = w * h;
    let z = floats(depth);
    let alpha = sibling(&["A", "Combined.A"])?.map(floats);
    let limit = p.background_depth;
    let foreground: Vec<bool> = (0..n)
        .map(|i| {
            let zi = z[i];
            zi.is_finite() && zi > 0.0 && zi < limit && alpha.as_ref().is_none_or(|a| a[i] >= 0.5)
        })
        .collect();
    let (mut zmin, mut zmax) = (f32::INFINITY, f32::NEG_INFINITY);
    for i in (0..n).filter(|&i| foreground[i]) {
        zmin = zmin.min(z[i]);
        zmax = zmax.max(z[i]);
    }
    let depth_range = if zmin <= zmax { [zmin, zmax] } else { [0.0, 0.0] };
    let span = depth_range[1] - depth_range[0];
    let normalized = (0..n)
        .map(|i| match foreground[i] {
            true if span > 0.0 => ((z[i] - depth_range[0]) / span).clamp(0.0, 1.0),
            true => 0.0,
            false => f32::INFINITY,
        })
        .collect();

    // Integer rasters: exact from uint channels, rounded from float ones (negative or non-finite: 0).
    let integers = |c: &Channel, offset: u32| -> Vec<u32> {
        match c.samples {
            exr::image::FlatSamples::U32(v) => v.iter().map(|&x| x.saturating_add(offset)).collect(),
            other => other
                .values_as_f32()
                .map(|x| if x.is_finite() && x >= 0.0 { (x.round() as u32).saturating_add(offset) } else { 0 })
                .collect(),
        }
    };
    let object = match (sibling(&["id"])?, sibling(&["IndexOB", "IndexOB.X"])?) {
        (Some(ids), _) => integers(ids, 0),
        (None, Some(index)) => integers(index, 1),
        (None, None) => vec![1; n],
    };
    let object: Vec<u32> = (0..n).map(|i| if foreground[i] { object[i].max(1) } else { 0 }).collect();
    let material = match sibling(&["material", "IndexMA", "IndexMA.X"])? {
        Some(c) => {
            let m = integers(c, 0);
            (0..n).map(|i| if foreground[i] { m[i] } else { 0 }).collect()
        }
        None => Vec::new(),
    };
    let albedo = match triple(&[["albedo.R", "albedo.G", "albedo.B"], ["DiffCol.R", "DiffCol.G", "DiffCol.B"]])? {
        Some([r, g, b]) => {
            let (r, g, b) = (floats(r), floats(g), floats(b));
            (0..n).map(|i| if foreground[i] { [r[i], g[i], b[i]] } else { [0.0; 3] }).collect()
        }
        None => Vec::new(),
    };

    let mut warnings = Vec::new();
    let scale = match p.scale {
        Some(s) => s,
        None => file_scale(&layer.attributes, &image.attributes)?.unwrap_or(1.0),
    };
    let (width, height) = (u32::try_from(w).map_err(|e| e.to_string())?, u32::try_from(h).map_err(|e| e.to_string())?);
    let image_size = |side: u32| ((f64::from(side) / f64::from(scale)).round() as u32).max(1);
    let camera = match (layer.attributes.world_to_camera, layer.attributes.world_to_normalized_device) {
        (Some(w2c), Some(w2n)) => {
            match camera_from_matrices(from_floats(&w2c), from_floats(&w2n), image_size(width), image_size(height)) {
                Ok(camera) => Some(camera),
                Err(why) => {
                    warnings.push(format!("{why}: the buffers carry no camera"));
                    None
                }
            }
        }
        (Some(_), None) | (None, Some(_)) => {
            warnings.push("only one of worldToCamera and worldToNDC is set: the buffers carry no camera".into());
            None
        }
        (None, None) => None,
    };
    let normal = match triple(&[["N.X", "N.Y", "N.Z"], ["Normal.X", "Normal.Y", "Normal.Z"]])? {
        Some([x, y, zc]) => {
            let (x, y, zc) = (floats(x), floats(y), floats(zc));
            (0..n).map(|i| if foreground[i] { [x[i], y[i], zc[i]] } else { [0.0; 3] }).collect()
        }
        None => match &camera {
            Some(camera) => derived_normals(camera, &z, &foreground, width, height, scale),
            None => vec![[0.0; 3]; n],
        },
    };
    let buffers = Buffers {
        width,
        height,
        scale,
        depth: normalized,
        depth_range,
        normal,
        object,
        albedo,
        material,
        triangle: Vec::new(),
        camera,
    };
    Ok(LoadedExr { buffers, warnings })
}

/// Refuses, from the header alone, what must not be decoded: deep data, or a part too large.
fn check_header(bytes: &[u8]) -> Result<(), String> {
    let meta = exr::meta::MetaData::read_from_buffered(Cursor::new(bytes), false)
        .map_err(|e| format!("not a readable EXR: {e}"))?;
    for header in &meta.headers {
        if header.deep {
            return Err("holds deep data; a depth pass is a flat image".into());
        }
        let (w, h) = (header.layer_size.width(), header.layer_size.height());
        if w == 0 || h == 0 || w > MAX_SIDE as usize || h > MAX_SIDE as usize || w * h > MAX_PIXELS {
            return Err(format!(
                "has a part of {w} x {h} pixels; at most {MAX_SIDE} a side and {MAX_PIXELS} pixels are loaded"
            ));
        }
    }
    Ok(())
}

/// The depth channel `wanted` names (see the module doc), or an error listing the channels.
fn find_depth<'a>(channels: &'a [Channel<'a>], wanted: &str) -> Result<&'a Channel<'a>, String> {
    if let Some(c) = channels.iter().find(|c| c.name == wanted) {
        return Ok(c);
    }
    let ending = |suffix: &str| -> Vec<&'a Channel<'a>> {
        channels.iter().filter(|c| c.name.ends_with(&format!(".{suffix}")) || c.name == suffix).collect()
    };
    let mut found = if wanted == "Z" { ending("Depth.Z") } else { Vec::new() };
    if found.is_empty() {
        found = ending(wanted);
    }
    let names = || {
        let mut names: Vec<&str> = channels.iter().map(|c| c.name.as_str()).collect();
        let more = names.len().saturating_sub(40);
        names.truncate(40);
        let list = names.join(", ");
        if more > 0 { format!("{list}, and {more} more") } else { list }
    };
    match found.as_slice() {
        [one] => Ok(one),
        [] => Err(format!("has no channel `{wanted}` (nor one ending in `.{wanted}`); its channels: {}", names())),
        many => {
            let list: Vec<&str> = many.iter().map(|c| c.name.as_str()).collect();
            Err(format!("has several channels ending in `.{wanted}` ({}): name one in full", list.join(", ")))
        }
    }
}

/// The prefix the depth channel's siblings share: `ViewLayer.` for `ViewLayer.Depth.Z`, the
/// part up to the last dot otherwise (nothing for `Z`).
fn sibling_prefix(depth: &str) -> &str {
    if let Some(prefix) = depth.strip_suffix("Depth.Z") {
        return prefix;
    }
    depth.rfind('.').map_or("", |dot| &depth[..=dot])
}

/// The file's `regionink_scale`, looked up in the depth's layer and in the image's attributes.
fn file_scale(
    layer: &exr::meta::header::LayerAttributes,
    image: &exr::meta::header::ImageAttributes,
) -> Result<Option<f32>, String> {
    use exr::meta::attribute::AttributeValue;
    let name = exr::prelude::Text::from(SCALE_ATTRIBUTE);
    let value = layer.other.get(&name).or(image.other.get(&name));
    match value {
        None => Ok(None),
        Some(AttributeValue::F32(s)) if s.is_finite() && *s >= 0.01 && *s <= 64.0 => Ok(Some(*s)),
        Some(other) => Err(format!("attribute `{SCALE_ATTRIBUTE}` is {other:?}, not a float in [0.01, 64]")),
    }
}

/// The world point seen at image position `pos` (pixels) at camera distance `zc` (SPEC 1
/// inverted).
pub(crate) fn unproject(camera: &Camera, pos: DVec2, zc: f64) -> Option<DVec3> {
    let (r, u, f) = camera.view_basis()?;
    let k = camera.focal_px();
    let xc = (pos.x - f64::from(camera.width) / 2.0) * zc / k;
    let yc = (f64::from(camera.height) / 2.0 - pos.y) * zc / k;
    Some(camera.eye + r * xc + u * yc + f * zc)
}

/// Normals from depth: per object pixel, the cross product of the world-space steps to a
/// horizontal and a vertical object neighbour (of the two on each axis, the nearer in depth),
/// facing the eye; facing the eye straight where a pixel has no neighbour on an axis.
fn derived_normals(
    camera: &Camera,
    z: &[f32],
    foreground: &[bool],
    width: u32,
    height: u32,
    scale: f32,
) -> Vec<[f32; 3]> {
    let (w, h) = (width as usize, height as usize);
    let s = f64::from(scale);
    let point = |x: usize, y: usize| {
        let pos = DVec2::new((x as f64 + 0.5) / s, (y as f64 + 0.5) / s);
        unproject(camera, pos, f64::from(z[y * w + x]))
    };
    let Some((_, _, forward)) = camera.view_basis() else { return vec![[0.0; 3]; w * h] };
    let mut out = vec![[0.0f32; 3]; w * h];
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if !foreground[i] {
                continue;
            }
            let Some(p) = point(x, y) else { continue };
            // The step to the neighbour nearer in depth, signed so it points along +x / +y.
            let step = |a: Option<(usize, usize)>, b: Option<(usize, usize)>| -> Option<DVec3> {
                let near = |n: Option<(usize, usize)>| {
                    let (nx, ny) = n?;
                    foreground[ny * w + nx].then(|| (f32::abs(z[ny * w + nx] - z[i]), point(nx, ny)))
                };
                match (near(a), near(b)) {
                    (Some((da, Some(pa))), Some((db, Some(pb)))) => Some(if da <= db { p - pa } else { pb - p }),
                    (Some((_, Some(pa))), _) => Some(p - pa),
                    (_, Some((_, Some(pb)))) => Some(pb - p),
                    _ => None,
                }
            };
            let left = (x > 0).then(|| (x - 1, y));
            let right = (x + 1 < w).then_some((x + 1, y));
            let up = (y > 0).then(|| (x, y - 1));
            let down = (y + 1 < h).then_some((x, y + 1));
            let n = match (step(left, right), step(up, down)) {
                (Some(dx), Some(dy)) => dx.cross(dy).try_normalize(),
                _ => None,
            };
            let mut n = n.unwrap_or(-forward);
            if n.dot(camera.eye - p) < 0.0 {
                n = -n;
            }
            out[i] = [n.x as f32, n.y as f32, n.z as f32];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use exr::image::FlatSamples::{F32, U32};
    use exr::meta::header::LayerAttributes;

    use super::*;
    use crate::ExrCompression;
    use crate::codec::encode_exr_layer;
    use crate::write_exr::render_exr;

    fn params() -> LoadExrParams {
        LoadExrParams { path: "x.exr".into(), ..Default::default() }
    }

    /// 4 x 3 buffers of a camera at 2 buffer pixels per image pixel: a tilted plane in front of
    /// the eye on the left three columns, background on the right one.
    fn rendered() -> Buffers {
        let camera = Camera::look_at(DVec3::new(0.0, 0.0, 5.0), DVec3::ZERO, DVec3::Y, 40.0, 2, 2).unwrap().clone();
        let (w, h) = (4usize, 3usize);
        let mut b = Buffers {
            width: 4,
            height: 3,
            scale: 2.0,
            depth: vec![f32::INFINITY; w * h],
            depth_range: [4.0, 4.5],
            normal: vec![[0.0; 3]; w * h],
            object: vec![0; w * h],
            camera: Some(camera),
            ..Default::default()
        };
        for y in 0..h {
            for x in 0..3 {
                let i = y * w + x;
                b.depth[i] = x as f32 / 2.0;
                b.normal[i] = [0.6, 0.0, 0.8];
                b.object[i] = 2 + (y == 2) as u32;
            }
        }
        b
    }

    fn written(b: &Buffers) -> Vec<u8> {
        render_exr(&Value::Buffers(Arc::new(b.clone())), ExrCompression::Zip).unwrap()
    }

    #[test]
    fn write_exr_files_load_back_as_the_same_buffers() {
        let b = rendered();
        let loaded = load_exr_buffers(&written(&b), &params()).unwrap();
        assert!(loaded.warnings.is_empty(), "{:?}", loaded.warnings);
        let back = loaded.buffers;
        assert_eq!((back.width, back.height, back.scale), (4, 3, 2.0), "scale from regionink_scale");
        assert_eq!(back.object, b.object);
        assert_eq!(back.normal, b.normal);
        assert_eq!(back.depth_range, b.depth_range);
        for (a, e) in back.depth.iter().zip(&b.depth) {
            assert!(a == e || (a - e).abs() < 1e-6, "{a} vs {e}");
        }
        let (cam, orig) = (back.camera.unwrap(), b.camera.clone().unwrap());
        assert_eq!((cam.width, cam.height), (2, 2), "the image is the buffers over the scale");
        assert!((cam.eye - orig.eye).length() < 1e-5 && (cam.forward - orig.forward).length() < 1e-6);
        assert!((cam.vfov_deg - 40.0).abs() < 1e-4);
        assert!(back.albedo.is_empty() && back.material.is_empty());
        // An explicit scale wins over the file's.
        let p = LoadExrParams { scale: Some(1.0), ..params() };
        assert_eq!(load_exr_buffers(&written(&b), &p).unwrap().buffers.scale, 1.0);
    }

    #[test]
    fn without_normals_they_are_derived_from_depth_and_camera_else_zero() {
        // A plane facing the camera straight, at zc = 4: its normal is -forward = +Z.
        let mut b = rendered();
        b.depth.iter_mut().filter(|d| d.is_finite()).for_each(|d| *d = 0.0);
        let bytes = written(&b);
        let strip_normals = |with_camera: bool| {
            let loaded = load_exr_buffers(&bytes, &params()).unwrap().buffers;
            let z: Vec<f32> = (0..12)
                .map(|i| if loaded.object[i] == 0 { 1e10 } else { loaded.view_depth(loaded.depth[i]) })
                .collect();
            let mut attributes = LayerAttributes::default();
            if with_camera {
                let (w2c, w2n) = crate::exr_layout::buffers_matrices(&b).unwrap();
                attributes.world_to_camera = Some(crate::exr_layout::to_floats(w2c));
                attributes.world_to_normalized_device = Some(crate::exr_layout::to_floats(w2n));
            }
            let custom = [(SCALE_ATTRIBUTE, exr::meta::attribute::AttributeValue::F32(2.0))];
            let file = encode_exr_layer(4, 3, vec![("Z", F32(z))], ExrCompression::None, attributes, &custom).unwrap();
            load_exr_buffers(&file, &params()).unwrap().buffers
        };
        let derived = strip_normals(true);
        for i in 0..12 {
            let expected = if i % 4 == 3 { [0.0; 3] } else { [0.0, 0.0, 1.0] };
            let n = derived.normal[i];
            assert!((0..3).all(|k| (n[k] - expected[k]).abs() < 1e-4), "pixel {i}: {n:?}");
        }
        assert_eq!(derived.object, [1, 1, 1, 0, 1, 1, 1, 0, 1, 1, 1, 0], "no id channel: one object");
        let bare = strip_normals(false);
        assert!(bare.camera.is_none() && bare.normal.iter().all(|n| *n == [0.0; 3]));
    }

    /// A Blender multilayer file's channels (float everywhere, pass index 0 by default).
    fn blender_file() -> Vec<u8> {
        let z = vec![3.0, 3.5, 1e10, 4.0, 1e10, 1e10];
        let channels = vec![
            ("ViewLayer.Combined.R", F32(vec![0.5; 6])),
            ("ViewLayer.Combined.A", F32(vec![1.0, 1.0, 0.0, 1.0, 0.2, 1.0])),
            ("ViewLayer.Depth.Z", F32(z)),
            ("ViewLayer.Normal.X", F32(vec![1.0; 6])),
            ("ViewLayer.Normal.Y", F32(vec![0.0; 6])),
            ("ViewLayer.Normal.Z", F32(vec![0.0; 6])),
            ("ViewLayer.Vector.Z", F32(vec![0.0; 6])),
            ("ViewLayer.IndexOB.X", F32(vec![0.0, 4.0, 0.0, 4.0, 0.0, 0.0])),
        ];
        encode_exr_layer(3, 2, channels, ExrCompression::Zip, LayerAttributes::default(), &[]).unwrap()
    }

    #[test]
    fn blender_multilayer_depth_passes_are_found_with_their_siblings() {
        let loaded = load_exr_buffers(&blender_file(), &params()).unwrap().buffers;
        assert_eq!(loaded.object, [1, 5, 0, 5, 0, 0], "IndexOB + 1; background by coverage (2, 4) and by Z (5)");
        assert_eq!(loaded.depth_range, [3.0, 4.0]);
        assert_eq!(loaded.depth[..2], [0.0, 0.5]);
        assert_eq!(loaded.depth[3], 1.0);
        assert!(loaded.depth[2].is_infinite() && loaded.depth[4].is_infinite());
        assert_eq!(loaded.normal[0], [1.0, 0.0, 0.0]);
        assert_eq!(loaded.normal[2], [0.0; 3]);
        assert!(loaded.camera.is_none());
        assert_eq!(loaded.scale, 1.0);
        // A named channel in full, or by its end when that is unique.
        let p = LoadExrParams { channel: "ViewLayer.Depth.Z".into(), ..params() };
        assert_eq!(load_exr_buffers(&blender_file(), &p).unwrap().buffers.object, loaded.object);
        let p = LoadExrParams { channel: "Depth.Z".into(), ..params() };
        assert_eq!(load_exr_buffers(&blender_file(), &p).unwrap().buffers.depth_range, [3.0, 4.0]);
        // Past a higher threshold pixel 5 is an object (of pass index 0); 2 stays uncovered.
        let p = LoadExrParams { background_depth: 1e11, ..params() };
        assert_eq!(load_exr_buffers(&blender_file(), &p).unwrap().buffers.object, [1, 5, 0, 5, 0, 1]);
    }

    #[test]
    fn missing_or_ambiguous_channels_are_errors_listing_the_channels() {
        let p = LoadExrParams { channel: "depth".into(), ..params() };
        let err = load_exr_buffers(&blender_file(), &p).err().unwrap();
        assert!(err.starts_with("has no channel `depth`"), "{err}");
        assert!(err.contains("ViewLayer.Depth.Z, ViewLayer.IndexOB.X"), "{err}");
        let p = LoadExrParams { channel: "X".into(), ..params() };
        let err = load_exr_buffers(&blender_file(), &p).err().unwrap();
        assert!(err.contains("several channels ending in `.X` (ViewLayer.IndexOB.X, ViewLayer.Normal.X)"), "{err}");
        let rgb =
            encode_exr_layer(1, 1, vec![("R", F32(vec![1.0]))], ExrCompression::None, LayerAttributes::default(), &[])
                .unwrap();
        assert_eq!(
            load_exr_buffers(&rgb, &params()).err().unwrap(),
            "has no channel `Z` (nor one ending in `.Z`); its channels: R"
        );
    }

    #[test]
    fn integer_ids_are_exact_and_a_foreground_id_of_zero_becomes_one() {
        let channels = vec![("Z", F32(vec![2.0, 2.0, 1e10])), ("id", U32(vec![0, 16_777_217, 7]))];
        let file = encode_exr_layer(3, 1, channels, ExrCompression::None, LayerAttributes::default(), &[]).unwrap();
        assert_eq!(load_exr_buffers(&file, &params()).unwrap().buffers.object, [1, 16_777_217, 0]);
    }

    #[test]
    fn bad_files_are_errors_never_panics() {
        let good = written(&rendered());
        assert!(load_exr_buffers(b"", &params()).err().unwrap().starts_with("not a readable EXR"));
        assert!(load_exr_buffers(b"not an exr at all", &params()).err().unwrap().starts_with("not a readable EXR"));
        for cut in [4, 40, good.len() / 2, good.len() - 3] {
            let err = load_exr_buffers(&good[..cut], &params()).err();
            assert!(err.is_some_and(|e| e.starts_with("not a readable EXR")), "cut at {cut}");
        }
        // Every byte of the header flipped in turn: an error or buffers, never a panic.
        for i in 0..good.len().min(700) {
            let mut bad = good.clone();
            bad[i] ^= 0x5a;
            let _ = load_exr_buffers(&bad, &params());
        }
        // A data window claiming 100000 x 100000 pixels is refused from the header.
        let tag = b"dataWindow\0box2i\0";
        let at = good.windows(tag.len()).position(|w| w == tag).unwrap() + tag.len() + 4;
        let mut huge = good.clone();
        huge[at + 8..at + 12].copy_from_slice(&99_999i32.to_le_bytes());
        huge[at + 12..at + 16].copy_from_slice(&99_999i32.to_le_bytes());
        let err = load_exr_buffers(&huge, &params()).err().unwrap();
        assert!(err.contains("has a part of 100000 x 100000 pixels; at most 65536 a side"), "{err}");
    }

    #[test]
    fn the_stage_reads_through_the_context_and_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("d.exr"), written(&rendered())).unwrap();
        let ctx = Context::detached("exr", dir.path());
        let p = LoadExrParams { path: "d.exr".into(), ..Default::default() };
        let out = LoadExr.run(&ctx, &Inputs::new(), &p).unwrap();
        assert_eq!(out["buffers"].as_buffers().unwrap().object, rendered().object);
        assert_eq!(ctx.records().reads[0].path, dir.path().join("d.exr"), "a recorded read");
        let p = LoadExrParams { path: "missing.exr".into(), ..Default::default() };
        assert!(LoadExr.run(&ctx, &Inputs::new(), &p).unwrap_err().message.contains("missing.exr"));
        std::fs::write(dir.path().join("rgb.exr"), b"garbage").unwrap();
        let p = LoadExrParams { path: "rgb.exr".into(), ..Default::default() };
        let err = LoadExr.run(&ctx, &Inputs::new(), &p).unwrap_err().message;
        assert!(err.contains("rgb.exr: not a readable EXR"), "{err}");
        let issues = regionink_core::stage::param_issues(&LoadExr, &LoadExrParams::default());
        assert_eq!(issues.iter().map(|i| i.param.as_str()).collect::<Vec<_>>(), ["path"]);
        let blank = LoadExrParams { channel: " ".into(), ..p };
        assert_eq!(regionink_core::stage::param_issues(&LoadExr, &blank)[0].param, "channel");
    }
}
