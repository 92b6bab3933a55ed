//! The `render_buffers` stage: a deterministic CPU rasterizer of a [`Scene`] seen by a
//! [`Camera`], producing the depth, normal, object-id, albedo and material-id [`Buffers`].
//!
//! Pipeline:
//! 1. Every vertex goes to camera space (f64) and gets an outcode against five planes: the near
//!    plane `zc = near` (`near` = 1e-5 of the scene's farthest depth, so a camera close to or inside
//!    a surface works) and four guard-band planes one buffer size beyond each image side.
//! 2. Triangles entirely outside one plane are culled; triangles crossing a plane are clipped
//!    (Sutherland–Hodgman, each intersection computed from the inside endpoint, so two triangles
//!    sharing an edge get bit-identical new vertices) and fan-triangulated.
//! 3. Vertices snap to 1/256 pixel fixed point; edge functions are exact 64-bit integers with a
//!    top-left fill rule, so shared edges have neither cracks nor double coverage. Pixel centres
//!    are sampled at `(x + 0.5) / s` in image space. Both facings are drawn (open surfaces).
//! 4. Depth is perspective-correct: `1/zc` is interpolated linearly in screen space.
//! 5. Triangles are binned into bands of rows; bands are rasterized in parallel (rayon). Each
//!    pixel keeps the nearest sample under a total order (largest `1/zc`, then lowest object
//!    index, then lowest triangle index), so the result does not depend on scheduling:
//!    the bytes are deterministic.
//! 6. Resolve (per band, while it is in cache, then one normalizing pass): depth normalized to 0..1 over the visible `zc` range (background
//!    `f32::INFINITY`), object index + 1 (0 on background), the scene triangle id, unit world-space face normal flipped
//!    to face the eye (zero on background). When the scene has materials, the albedo (linear
//!    base colour: factor times texture, the texture read where the pixel centre's ray meets the
//!    triangle, so perspective-correct; its `min` filter where the triangle has more texels than
//!    pixels) and the material index + 1.

use std::sync::Arc;

use glam::DVec3;
use rayon::prelude::*;
use regionink_core::stage::{outputs, typed_input};
use regionink_core::{
    Buffers, Camera, Context, Inputs, NO_TRIANGLE, Outputs, ParamIssue, Params, PortSpec, Scene, Stage, StageError,
    Value, ValueKind,
};
use serde::{Deserialize, Serialize};

/// Parameters of `render_buffers`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Params)]
#[serde(default, deny_unknown_fields)]
pub struct RenderBuffersParams {
    /// buffer pixels per image pixel, 0 < s <= 16
    pub depth_scale: f32,
}

impl Default for RenderBuffersParams {
    fn default() -> Self {
        Self { depth_scale: 2.0 }
    }
}

/// Largest accepted `depth_scale`.
pub const MAX_DEPTH_SCALE: f32 = 16.0;
/// Largest accepted buffer side, in pixels.
pub const MAX_BUFFER_SIDE: u64 = 32768;
/// Largest accepted buffer area, in pixels (about 1.9 GB of rasters).
pub const MAX_BUFFER_PIXELS: u64 = 1 << 26;

/// The `render_buffers` stage.
pub struct RenderBuffers;

impl Stage for RenderBuffers {
    type Params = RenderBuffersParams;

    fn name(&self) -> &'static str {
        "render_buffers"
    }

    fn version(&self) -> u32 {
        3
    }

    fn doc(&self) -> &'static str {
        "Rasterizes the scene on the CPU at depth_scale times the camera's image size: normalized \
         depth (background = infinity), world-space normals facing the eye, object ids (index + 1), \
         scene triangle ids, \
         and when the scene has materials the albedo (linear base colour) and material ids (index + 1)."
    }

    fn validate(&self, p: &Self::Params) -> Vec<ParamIssue> {
        let s = p.depth_scale;
        if !(s.is_finite() && s > 0.0 && s <= MAX_DEPTH_SCALE) {
            vec![ParamIssue::new("depth_scale", format!("must be a finite number in (0, {MAX_DEPTH_SCALE}], got {s}"))]
        } else {
            Vec::new()
        }
    }

    fn inputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![
            PortSpec::new("scene", ValueKind::Scene, "the meshes to rasterize"),
            PortSpec::new("camera", ValueKind::Camera, "the camera and image size"),
        ]
    }

    fn outputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("buffers", ValueKind::Buffers, "depth, normal, object-id, albedo and material-id rasters")]
    }

    fn run(&self, ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let scene = typed_input::<regionink_core::Scene>(inputs, "scene")?;
        let camera = typed_input::<regionink_core::Camera>(inputs, "camera")?;
        let buffers = rasterize_scene(ctx, scene, camera, p.depth_scale)?;
        if buffers.object.iter().all(|&o| o == 0) {
            ctx.warn("nothing is visible: every buffer pixel is background");
        }
        Ok(outputs([("buffers", Value::Buffers(Arc::new(buffers)))]))
    }
}

const SUB_BITS: u32 = 8;
const SUB: i64 = 1 << SUB_BITS;
const HALF: i64 = SUB / 2;
/// Rows per band (the unit of parallel work).
const BAND: usize = 16;
/// Not a triangle id (the resolve pass's cache key before the first pixel).
const NONE: u32 = u32::MAX;

/// Fixed view quantities of one render.
struct View {
    eye: DVec3,
    right: DVec3,
    up: DVec3,
    forward: DVec3,
    /// Focal length in buffer pixels.
    k: f64,
    /// Principal point in buffer pixels.
    cx: f64,
    cy: f64,
    width: usize,
    height: usize,
    guard: f64,
    near: f64,
}

impl View {
    fn to_camera(&self, p: DVec3) -> DVec3 {
        let d = p - self.eye;
        DVec3::new(d.dot(self.right), d.dot(self.up), d.dot(self.forward))
    }

    /// Signed distances to the five clip planes (>= 0 inside).
    fn planes(&self, c: DVec3) -> [f64; 5] {
        let (w, h, g, k) = (self.width as f64, self.height as f64, self.guard, self.k);
        [
            c.z - self.near,
            (self.cx + g) * c.z + k * c.x,
            (w + g - self.cx) * c.z - k * c.x,
            (self.cy + g) * c.z - k * c.y,
            (h + g - self.cy) * c.z + k * c.y,
        ]
    }

    fn outcode(&self, c: DVec3) -> u8 {
        if !c.is_finite() {
            return 0x80;
        }
        self.planes(c).iter().enumerate().fold(0u8, |code, (i, &f)| if f < 0.0 { code | (1 << i) } else { code })
    }

    /// Fixed-point buffer position and `1/zc` of a camera-space point inside the guard band.
    fn project(&self, c: DVec3) -> (i32, i32, f64) {
        let inv = 1.0 / c.z;
        let px = self.cx + self.k * c.x * inv;
        let py = self.cy - self.k * c.y * inv;
        ((px * SUB as f64).round() as i32, (py * SUB as f64).round() as i32, inv)
    }
}

#[derive(Clone, Copy)]
struct Vert {
    cam: DVec3,
    fx: i32,
    fy: i32,
    w: f64,
    code: u8,
}

/// A triangle ready to rasterize.
#[derive(Clone, Copy)]
struct Setup {
    x: [i32; 3],
    y: [i32; 3],
    /// `1/zc` at vertex 0 and its screen gradients (per buffer pixel).
    w0: f32,
    wdx: f32,
    wdy: f32,
    wmin: f32,
    wmax: f32,
    /// Pixel bounds, inclusive.
    x_lo: u32,
    x_hi: u32,
    y_lo: u32,
    y_hi: u32,
    /// Global triangle id (objects in order, triangles in order).
    id: u32,
}

fn setup(v: [(i32, i32, f64); 3], id: u32, view: &View) -> Option<Setup> {
    let (a, mut b, mut c) = (v[0], v[1], v[2]);
    let area = |a: (i32, i32, f64), b: (i32, i32, f64), c: (i32, i32, f64)| {
        (i64::from(b.0) - i64::from(a.0)) * (i64::from(c.1) - i64::from(a.1))
            - (i64::from(b.1) - i64::from(a.1)) * (i64::from(c.0) - i64::from(a.0))
    };
    let mut area2 = area(a, b, c);
    if area2 == 0 {
        return None;
    }
    if area2 < 0 {
        std::mem::swap(&mut b, &mut c);
        area2 = -area2;
    }
    let xs = [a.0, b.0, c.0];
    let ys = [a.1, b.1, c.1];
    let lo = |m: i32| (i64::from(m) - HALF + SUB - 1).div_euclid(SUB);
    let hi = |m: i32| (i64::from(m) - HALF).div_euclid(SUB);
    let x_lo = lo(*xs.iter().min()?).max(0);
    let x_hi = hi(*xs.iter().max()?).min(view.width as i64 - 1);
    let y_lo = lo(*ys.iter().min()?).max(0);
    let y_hi = hi(*ys.iter().max()?).min(view.height as i64 - 1);
    if x_lo > x_hi || y_lo > y_hi {
        return None;
    }
    // 1/zc plane in buffer pixels.
    let s = SUB as f64;
    let (dx1, dy1) = ((b.0 - a.0) as f64 / s, (b.1 - a.1) as f64 / s);
    let (dx2, dy2) = ((c.0 - a.0) as f64 / s, (c.1 - a.1) as f64 / s);
    let det = area2 as f64 / (s * s);
    let (dw1, dw2) = (b.2 - a.2, c.2 - a.2);
    let wdx = (dw1 * dy2 - dw2 * dy1) / det;
    let wdy = (dw2 * dx1 - dw1 * dx2) / det;
    let wmin = a.2.min(b.2).min(c.2);
    let wmax = a.2.max(b.2).max(c.2);
    Some(Setup {
        x: xs,
        y: ys,
        w0: a.2 as f32,
        wdx: wdx as f32,
        wdy: wdy as f32,
        wmin: wmin as f32,
        wmax: wmax as f32,
        x_lo: x_lo as u32,
        x_hi: x_hi as u32,
        y_lo: y_lo as u32,
        y_hi: y_hi as u32,
        id,
    })
}

/// Clips a camera-space triangle against the five planes; returns the polygon.
fn clip(tri: [DVec3; 3], view: &View) -> ([DVec3; 9], usize) {
    let mut poly = [DVec3::ZERO; 9];
    poly[..3].copy_from_slice(&tri);
    let mut n = 3;
    for plane in 0..5 {
        let mut out = [DVec3::ZERO; 9];
        let mut m = 0;
        for i in 0..n {
            let p = poly[i];
            let q = poly[(i + 1) % n];
            let fp = view.planes(p)[plane];
            let fq = view.planes(q)[plane];
            if fp >= 0.0 && m < 9 {
                out[m] = p;
                m += 1;
            }
            if (fp >= 0.0) != (fq >= 0.0) && m < 9 {
                // From the inside endpoint, so a shared edge clips identically in both triangles.
                let (pin, fin, pout, fout) = if fp >= 0.0 { (p, fp, q, fq) } else { (q, fq, p, fp) };
                let t = fin / (fin - fout);
                out[m] = pin + (pout - pin) * t;
                m += 1;
            }
        }
        poly = out;
        n = m;
        if n < 3 {
            return (poly, 0);
        }
    }
    (poly, n)
}

fn triangle_setups(object_verts: &[Vert], tri: [u32; 3], id: u32, view: &View, out: &mut Vec<Setup>) {
    let get = |i: u32| object_verts.get(i as usize);
    let (Some(a), Some(b), Some(c)) = (get(tri[0]), get(tri[1]), get(tri[2])) else {
        return;
    };
    if (a.code | b.code | c.code) & 0x80 != 0 || (a.code & b.code & c.code) != 0 {
        return; // non-finite, or entirely outside one plane
    }
    if (a.code | b.code | c.code) == 0 {
        if let Some(s) = setup([(a.fx, a.fy, a.w), (b.fx, b.fy, b.w), (c.fx, c.fy, c.w)], id, view) {
            out.push(s);
        }
        return;
    }
    let (poly, n) = clip([a.cam, b.cam, c.cam], view);
    if n < 3 {
        return;
    }
    // Original vertices keep their precomputed projection (identical to the neighbours' one).
    let proj = |p: DVec3| {
        for v in [a, b, c] {
            if v.cam == p && v.code == 0 {
                return (v.fx, v.fy, v.w);
            }
        }
        view.project(p)
    };
    let p0 = proj(poly[0]);
    for i in 1..n - 1 {
        if let Some(s) = setup([p0, proj(poly[i]), proj(poly[i + 1])], id, view) {
            out.push(s);
        }
    }
}

/// Rasterizes `t` into a band whose first row is `row0`.
fn raster(t: &Setup, row0: usize, rows: usize, width: usize, wbuf: &mut [f32], ibuf: &mut [u32]) {
    let y_lo = (t.y_lo as usize).max(row0);
    let y_hi = (t.y_hi as usize).min(row0 + rows - 1);
    if y_lo > y_hi {
        return;
    }
    let (x_lo, x_hi) = (t.x_lo as usize, t.x_hi as usize);
    let sx0 = x_lo as i64 * SUB + HALF;
    let sy0 = y_lo as i64 * SUB + HALF;
    // Edge e goes from vertex e to vertex e+1; E >= 0 inside, top-left edges own their pixels.
    let mut e_row = [0i64; 3];
    let mut step_x = [0i64; 3];
    let mut step_y = [0i64; 3];
    for e in 0..3 {
        let (ax, ay) = (i64::from(t.x[e]), i64::from(t.y[e]));
        let (bx, by) = (i64::from(t.x[(e + 1) % 3]), i64::from(t.y[(e + 1) % 3]));
        let (dx, dy) = (bx - ax, by - ay);
        let top_left = dy < 0 || (dy == 0 && dx > 0);
        e_row[e] = dx * (sy0 - ay) - dy * (sx0 - ax) - if top_left { 0 } else { 1 };
        step_x[e] = -dy * SUB;
        step_y[e] = dx * SUB;
    }
    let inv_sub = 1.0 / SUB as f32;
    let (fx0, fy0) = (t.x[0], t.y[0]);
    for y in y_lo..=y_hi {
        let mut e = e_row;
        let row = (y - row0) * width;
        let dyw = ((y as i64 * SUB + HALF - i64::from(fy0)) as f32 * inv_sub) * t.wdy + t.w0;
        for x in x_lo..=x_hi {
            if (e[0] | e[1] | e[2]) >= 0 {
                let dx = (x as i64 * SUB + HALF - i64::from(fx0)) as f32 * inv_sub;
                let w = (dyw + dx * t.wdx).clamp(t.wmin, t.wmax);
                let i = row + x;
                if let (Some(cw), Some(ci)) = (wbuf.get(i), ibuf.get(i))
                    && (w > *cw || (w == *cw && t.id < *ci))
                {
                    wbuf[i] = w;
                    ibuf[i] = t.id;
                }
            }
            e[0] += step_x[0];
            e[1] += step_x[1];
            e[2] += step_x[2];
        }
        e_row[0] += step_y[0];
        e_row[1] += step_y[1];
        e_row[2] += step_y[2];
    }
}

/// The buffers' size for `camera` at `scale`, refused when empty or too large.
fn buffer_size(camera: &Camera, scale: f32) -> Result<(usize, usize), StageError> {
    let s = f64::from(scale);
    let bw = (f64::from(camera.width) * s).round();
    let bh = (f64::from(camera.height) * s).round();
    if !(bw >= 1.0
        && bh >= 1.0
        && bw <= MAX_BUFFER_SIDE as f64
        && bh <= MAX_BUFFER_SIDE as f64
        && bw * bh <= MAX_BUFFER_PIXELS as f64)
    {
        return Err(StageError::param(
            "depth_scale",
            format!(
                "buffers of {bw} x {bh} pixels ({} x {} image at scale {scale}) are empty or too large (at most {MAX_BUFFER_SIDE} per side, {MAX_BUFFER_PIXELS} pixels)",
                camera.width, camera.height
            ),
        ));
    }
    Ok((bw as usize, bh as usize))
}

impl View {
    /// The view of `camera` at `s` buffer pixels per image pixel, its near plane set from the
    /// scene's extent; an invalid camera is an error.
    fn new(scene: &Scene, camera: &Camera, s: f64, width: usize, height: usize) -> Result<Self, StageError> {
        let Some((right, up, forward)) = camera.view_basis() else {
            return Err(StageError::new(format!("invalid camera: {camera:?}")));
        };
        let mut view = View {
            eye: camera.eye,
            right,
            up,
            forward,
            k: camera.focal_px() * s,
            cx: f64::from(camera.width) * s / 2.0,
            cy: f64::from(camera.height) * s / 2.0,
            width,
            height,
            guard: width.max(height).max(64) as f64,
            near: 0.0,
        };
        // near = 1e-5 of the farthest scene depth (and of the scene size), so precision stays good.
        let mut far = 0.0f64;
        if let Some((corners, diagonal)) = scene.bounding_corners() {
            far = corners.iter().fold(far, |far, &c| far.max(view.to_camera(c).z)).max(diagonal);
        }
        view.near = if far.is_finite() && far > 0.0 { far * 1e-5 } else { 1e-6 };
        Ok(view)
    }
}

/// Every triangle projected, clipped and set up for the rasterizer, in scene order (vertices
/// and triangles in parallel chunks); and each object's first triangle id.
fn triangle_setups_of(ctx: &Context, scene: &Scene, view: &View) -> Result<(Vec<Setup>, Vec<u32>), StageError> {
    let total_tris = scene.triangle_count();
    // 1. Vertices.
    let verts: Vec<Vec<Vert>> = scene
        .objects
        .iter()
        .map(|o| {
            o.positions
                .par_iter()
                .map(|p| {
                    let cam = view.to_camera(p.as_dvec3());
                    let code = view.outcode(cam);
                    let (fx, fy, w) = if code == 0 { view.project(cam) } else { (0, 0, 0.0) };
                    Vert { cam, fx, fy, w, code }
                })
                .collect()
        })
        .collect();
    ctx.check_cancelled()?;

    // 2–3. Clip and set up, in parallel chunks (order kept).
    const CHUNK: usize = 8192;
    let mut setups: Vec<Setup> = Vec::with_capacity(total_tris + total_tris / 8);
    let mut offsets = Vec::with_capacity(scene.objects.len() + 1);
    let mut base = 0u32;
    for (object, ov) in scene.objects.iter().zip(&verts) {
        offsets.push(base);
        let chunks: Vec<Vec<Setup>> = object
            .triangles
            .par_chunks(CHUNK)
            .enumerate()
            .map(|(ci, tris)| {
                let mut out = Vec::with_capacity(tris.len());
                for (j, t) in tris.iter().enumerate() {
                    let id = base + (ci * CHUNK + j) as u32;
                    triangle_setups(ov, *t, id, view, &mut out);
                }
                out
            })
            .collect();
        for c in chunks {
            setups.extend_from_slice(&c);
        }
        base += object.triangles.len() as u32;
        ctx.check_cancelled()?;
    }
    offsets.push(base);

    Ok((setups, offsets))
}

/// Renders `scene` through `camera` at `scale` buffer pixels per image pixel.
pub fn rasterize_scene(ctx: &Context, scene: &Scene, camera: &Camera, scale: f32) -> Result<Buffers, StageError> {
    if !(scale.is_finite() && scale > 0.0 && scale <= MAX_DEPTH_SCALE) {
        return Err(StageError::param("depth_scale", format!("must be in (0, {MAX_DEPTH_SCALE}], got {scale}")));
    }
    let s = f64::from(scale);
    let (width, height) = buffer_size(camera, scale)?;
    let total_tris = scene.triangle_count();
    if total_tris >= NONE as usize {
        return Err(StageError::new(format!("too many triangles to render ({total_tris})")));
    }
    let view = View::new(scene, camera, s, width, height)?;
    let forward = view.forward;
    let (setups, offsets) = triangle_setups_of(ctx, scene, &view)?;

    // 4–5. Bin into bands and rasterize bands in parallel.
    let bands = height.div_ceil(BAND);
    let mut bins: Vec<Vec<u32>> = vec![Vec::new(); bands];
    for (i, t) in setups.iter().enumerate() {
        for band in (t.y_lo as usize / BAND)..=(t.y_hi as usize / BAND) {
            if let Some(b) = bins.get_mut(band) {
                b.push(i as u32);
            }
        }
    }
    ctx.progress_length(bands as u64);
    // Unit normals of the visible triangles only, facing the eye.
    let object_of = |id: u32| offsets.partition_point(|&o| o <= id).saturating_sub(1);
    let normal_of = |id: u32| -> [f32; 3] {
        let oi = object_of(id);
        let (Some(o), Some(&first)) = (scene.objects.get(oi), offsets.get(oi)) else {
            return [0.0; 3];
        };
        let Some(t) = o.triangles.get((id - first) as usize) else {
            return [0.0; 3];
        };
        let p = |i: u32| o.positions.get(i as usize).map_or(DVec3::ZERO, |v| v.as_dvec3());
        let (a, b, c) = (p(t[0]), p(t[1]), p(t[2]));
        let n = (b - a).cross(c - a).try_normalize().unwrap_or(-forward);
        let n = if n.dot(camera.eye - a) < 0.0 { -n } else { n };
        [n.x as f32, n.y as f32, n.z as f32]
    };
    // Per pixel: 1/zc (0 = nothing yet: every real sample is > 0) and the winning triangle id.
    // All three rasters start as zero bytes, which the allocator hands out without a fill.
    let mut depth = vec![0.0f32; width * height];
    let mut object = vec![0u32; width * height];
    let mut triangle = vec![NO_TRIANGLE; width * height];
    let mut normal = vec![[0.0f32; 3]; width * height];
    // Albedo and material ids only when the scene has materials (else every surface is white).
    let surfaces = scene.has_materials().then(|| Surfaces { scene, view: &view, offsets: &offsets });
    let n_surface = if surfaces.is_some() { width * height } else { 0 };
    let mut albedo = vec![[0.0f32; 3]; n_surface];
    let mut material = vec![0u32; n_surface];
    let surface_chunks: Vec<Option<(&mut [[f32; 3]], &mut [u32])>> = if surfaces.is_some() {
        albedo.chunks_mut(BAND * width).zip(material.chunks_mut(BAND * width)).map(Some).collect()
    } else {
        (0..bands).map(|_| None).collect()
    };
    // Each band is rasterized, then resolved while it is in cache: 1/zc becomes zc, the
    // triangle id moves to the triangle buffer and becomes object index + 1, and the normal (and
    // albedo, material) is filled in.
    let (zmin, zmax) = depth
        .par_chunks_mut(BAND * width)
        .zip(object.par_chunks_mut(BAND * width))
        .zip(triangle.par_chunks_mut(BAND * width))
        .zip(normal.par_chunks_mut(BAND * width))
        .zip(bins.par_iter())
        .zip(surface_chunks.into_par_iter())
        .enumerate()
        .map(|(band, (((((wb, ib), tb), nb), bin), mut surface_band))| {
            ctx.check_cancelled()?;
            let rows = wb.len() / width;
            for &t in bin {
                if let Some(t) = setups.get(t as usize) {
                    raster(t, band * BAND, rows, width, wb, ib);
                }
            }
            let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
            let mut cache: (u32, [f32; 3], u32) = (NONE, [0.0; 3], 0);
            let mut surface_cache: Option<Surface> = None;
            for (i, (((w, id), tri), n)) in
                wb.iter_mut().zip(ib.iter_mut()).zip(tb.iter_mut()).zip(nb.iter_mut()).enumerate()
            {
                if *w <= 0.0 {
                    *w = f32::INFINITY;
                    continue;
                }
                if let (Some(surfaces), Some((ab, mb))) = (&surfaces, &mut surface_band) {
                    if surface_cache.as_ref().is_none_or(|c| c.id != *id) {
                        surface_cache = Some(surfaces.surface(*id));
                    }
                    if let Some(c) = &surface_cache {
                        let (x, y) = (i % width, band * BAND + i / width);
                        ab[i] = c.albedo_at(surfaces, x, y);
                        mb[i] = c.material;
                    }
                }
                if cache.0 != *id {
                    cache = (*id, normal_of(*id), object_of(*id) as u32 + 1);
                }
                let z = 1.0 / *w;
                lo = lo.min(z);
                hi = hi.max(z);
                *w = z;
                *n = cache.1;
                *tri = *id;
                *id = cache.2;
            }
            ctx.progress_inc(1);
            Ok::<(f32, f32), StageError>((lo, hi))
        })
        .try_reduce(|| (f32::INFINITY, f32::NEG_INFINITY), |a, b| Ok((a.0.min(b.0), a.1.max(b.1))))?;
    drop(setups);
    drop(bins);

    // Normalize the visible depths to 0..1 over their zc range (background stays infinite).
    let depth_range = if zmin <= zmax { [zmin, zmax] } else { [0.0, 0.0] };
    let span = depth_range[1] - depth_range[0];
    depth.par_chunks_mut(BAND * width).for_each(|d| {
        for v in d.iter_mut().filter(|v| v.is_finite()) {
            *v = if span > 0.0 { ((*v - depth_range[0]) / span).clamp(0.0, 1.0) } else { 0.0 };
        }
    });
    Ok(Buffers {
        width: width as u32,
        height: height as u32,
        scale,
        depth,
        depth_range,
        normal,
        object,
        albedo,
        material,
        triangle,
        camera: Some(camera.clone()),
    })
}

/// What the albedo and material buffers read: the scene's materials, seen through the view.
struct Surfaces<'a> {
    scene: &'a Scene,
    view: &'a View,
    offsets: &'a [u32],
}

/// The visible surface of one triangle: its material, and either its one colour or what its
/// texture is sampled with.
struct Surface {
    id: u32,
    /// Material index + 1 (0: the default material).
    material: u32,
    /// The colour when it does not vary over the triangle (no texture).
    flat: Option<[f32; 3]>,
    /// World positions and texture coordinates of the corners, and whether the texture is
    /// minified there (more than one texel per buffer pixel).
    corners: [DVec3; 3],
    uvs: [glam::Vec2; 3],
    minifying: bool,
    object: usize,
    triangle: usize,
}

impl Surfaces<'_> {
    fn surface(&self, id: u32) -> Surface {
        let oi = self.offsets.partition_point(|&o| o <= id).saturating_sub(1);
        let first = self.offsets.get(oi).copied().unwrap_or(0);
        let triangle = (id - first) as usize;
        let white = Surface {
            id,
            material: 0,
            flat: Some([1.0; 3]),
            corners: [DVec3::ZERO; 3],
            uvs: [glam::Vec2::ZERO; 3],
            minifying: false,
            object: oi,
            triangle,
        };
        let Some(o) = self.scene.objects.get(oi) else { return white };
        let Some(t) = o.triangles.get(triangle) else { return white };
        let index = o.material_of(triangle);
        let Some(m) = index.and_then(|m| self.scene.materials.get(m as usize)) else { return white };
        let rgb = |c: [f32; 4]| [c[0], c[1], c[2]];
        let material = index.map_or(0, |m| m + 1);
        let texture = m.texture.as_ref().and_then(|t| self.scene.textures.get(t.texture as usize));
        let Some(texture) = texture else {
            return Surface { material, flat: Some(rgb(m.base_colour)), ..white };
        };
        let corners = t.map(|i| o.positions.get(i as usize).map_or(DVec3::ZERO, |p| p.as_dvec3()));
        let uvs = t.map(|i| o.uv(i));
        // Texels per buffer pixel, from the triangle's areas in texture and on screen.
        let cam = corners.map(|p| self.view.to_camera(p));
        let minifying = if cam.iter().all(|c| c.z > self.view.near) {
            let screen = cam.map(|c| {
                let (x, y, _) = self.view.project(c);
                glam::DVec2::new(f64::from(x), f64::from(y)) / SUB as f64
            });
            let screen_area = (screen[1] - screen[0]).perp_dot(screen[2] - screen[0]).abs();
            let tex = uvs.map(|u| glam::DVec2::new(f64::from(u.x), f64::from(u.y)));
            let texel_area = (tex[1] - tex[0]).perp_dot(tex[2] - tex[0]).abs()
                * f64::from(texture.width)
                * f64::from(texture.height);
            texel_area > screen_area
        } else {
            false
        };
        Surface { material, flat: None, corners, uvs, minifying, ..white }
    }
}

impl Surface {
    /// The linear base colour at buffer pixel `(x, y)`'s centre: the texture is read at the
    /// point where the pixel's ray meets the triangle (perspective-correct).
    fn albedo_at(&self, surfaces: &Surfaces, x: usize, y: usize) -> [f32; 3] {
        if let Some(c) = self.flat {
            return c;
        }
        let view = surfaces.view;
        let dx = (x as f64 + 0.5 - view.cx) / view.k;
        let dy = -(y as f64 + 0.5 - view.cy) / view.k;
        let dir = view.right * dx + view.up * dy + view.forward;
        let [a, b, c] = self.corners;
        let (e1, e2) = (b - a, c - a);
        let p = dir.cross(e2);
        let det = e1.dot(p);
        let (u, v) = if det.abs() > 1e-300 {
            let s = view.eye - a;
            let u = s.dot(p) / det;
            let q = s.cross(e1);
            (u, dir.dot(q) / det)
        } else {
            (1.0 / 3.0, 1.0 / 3.0)
        };
        // A pixel centre just outside the triangle (fill rule, snapping) reads its edge.
        let (u, v) = (u.clamp(0.0, 1.0), v.clamp(0.0, 1.0));
        let (u, v) = if u + v > 1.0 { (u / (u + v), v / (u + v)) } else { (u, v) };
        let w = 1.0 - u - v;
        let uv = self.uvs[0] * w as f32 + self.uvs[1] * u as f32 + self.uvs[2] * v as f32;
        let scene = surfaces.scene;
        let Some(object) = scene.objects.get(self.object) else { return [1.0; 3] };
        let c = scene.base_colour(object, self.triangle, uv, self.minifying);
        [c[0], c[1], c[2]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;
    use regionink_core::MeshObject;

    fn ctx() -> Context {
        Context::detached("t", std::path::Path::new("."))
    }

    fn quad_scene(z: f32) -> Scene {
        // A 2 x 2 quad in the plane z, split along its diagonal.
        Scene {
            objects: vec![MeshObject {
                name: "q".into(),
                positions: vec![
                    Vec3::new(-1.0, -1.0, z),
                    Vec3::new(1.0, -1.0, z),
                    Vec3::new(1.0, 1.0, z),
                    Vec3::new(-1.0, 1.0, z),
                ],
                triangles: vec![[0, 1, 2], [0, 2, 3]],
                rest: Vec::new(),
                ..Default::default()
            }],
            cameras: vec![],
            ..Default::default()
        }
    }

    fn cam(eye: DVec3, w: u32, h: u32) -> Camera {
        Camera::look_at(eye, DVec3::new(eye.x, eye.y, 0.0), DVec3::Y, 90.0, w, h).unwrap()
    }

    #[test]
    fn shared_diagonal_has_no_cracks_or_double_coverage() {
        // Every pixel of a screen-filling quad is covered exactly once: count coverage per triangle.
        let scene = quad_scene(0.0);
        let camera = cam(DVec3::new(0.013, -0.007, 0.5), 61, 47);
        let b = rasterize_scene(&ctx(), &scene, &camera, 1.0).unwrap();
        assert!(b.object.iter().all(|&o| o == 1), "no background pixel inside the quad");
        // Re-render the two halves alone and check they partition the pixels.
        let mut one = scene.clone();
        one.objects[0].triangles = vec![[0, 1, 2]];
        let mut two = scene.clone();
        two.objects[0].triangles = vec![[0, 2, 3]];
        let b1 = rasterize_scene(&ctx(), &one, &camera, 1.0).unwrap();
        let b2 = rasterize_scene(&ctx(), &two, &camera, 1.0).unwrap();
        for i in 0..b.object.len() {
            assert_eq!((b1.object[i] != 0) as u8 + (b2.object[i] != 0) as u8, 1, "pixel {i}");
        }
    }

    #[test]
    fn depth_is_perspective_correct_and_normals_face_the_eye() {
        // A plane tilted away: zc at a pixel must equal the ray's true hit distance.
        let scene = Scene {
            objects: vec![MeshObject {
                name: "tilt".into(),
                positions: vec![
                    Vec3::new(-4.0, -4.0, 2.0),
                    Vec3::new(4.0, -4.0, 2.0),
                    Vec3::new(4.0, 4.0, -6.0),
                    Vec3::new(-4.0, 4.0, -6.0),
                ],
                // Wound clockwise from the eye: the normal must still come out facing it.
                triangles: vec![[0, 2, 1], [0, 3, 2]],
                rest: Vec::new(),
                ..Default::default()
            }],
            cameras: vec![],
            ..Default::default()
        };
        let camera = Camera::look_at(DVec3::new(0.0, 0.0, 5.0), DVec3::ZERO, DVec3::Y, 60.0, 64, 64).unwrap();
        let b = rasterize_scene(&ctx(), &scene, &camera, 1.0).unwrap();
        let k = camera.focal_px();
        for (x, y) in [(32usize, 32usize), (20, 20), (45, 40)] {
            let i = y * 64 + x;
            assert_eq!(b.object[i], 1);
            // Ray through the pixel centre; the plane is y + z = -2.
            let dir = DVec3::new((x as f64 + 0.5 - 32.0) / k, -(y as f64 + 0.5 - 32.0) / k, -1.0);
            let t = -7.0 / (dir.y + dir.z); // eye (0,0,5): t dy + 5 + t dz = -2
            let zc = t; // distance along the view axis (forward = -Z, |dir.z| = 1)
            let got = b.view_depth(b.depth[i]) as f64;
            assert!((got - zc).abs() < 1e-3 * zc, "pixel ({x},{y}): {got} vs {zc}");
            let n = DVec3::from(b.normal[i].map(f64::from));
            assert!((n.length() - 1.0).abs() < 1e-5 && n.z > 0.0, "{n:?}");
        }
        for (i, d) in b.depth.iter().enumerate() {
            assert!(if b.is_background(i) { *d == f32::INFINITY } else { (0.0..=1.0).contains(d) });
        }
        assert!(b.depth.contains(&0.0) && b.depth.contains(&1.0));
    }

    #[test]
    fn camera_inside_geometry_is_clipped_not_broken() {
        // The eye sits between the quad's corners, right on its plane: every triangle crosses the
        // near plane. Nothing may panic and the visible part must be rendered.
        let scene = Scene {
            objects: vec![MeshObject {
                name: "floor".into(),
                positions: vec![
                    Vec3::new(-10.0, -1.0, -10.0),
                    Vec3::new(10.0, -1.0, -10.0),
                    Vec3::new(10.0, -1.0, 10.0),
                    Vec3::new(-10.0, -1.0, 10.0),
                ],
                triangles: vec![[0, 2, 1], [0, 3, 2]],
                rest: Vec::new(),
                ..Default::default()
            }],
            cameras: vec![],
            ..Default::default()
        };
        let camera = Camera::look_at(DVec3::ZERO, DVec3::new(0.0, 0.0, -1.0), DVec3::Y, 90.0, 80, 60).unwrap();
        let b = rasterize_scene(&ctx(), &scene, &camera, 1.0).unwrap();
        // The floor fills the lower half of the image, the upper half is background.
        let covered_low = (0..80).filter(|&x| b.object[59 * 80 + x] == 1).count();
        let covered_top = (0..80).filter(|&x| b.object[x] == 1).count();
        assert_eq!((covered_low, covered_top), (80, 0));
        assert!(b.depth_range[0] > 0.0 && b.depth_range[1] > b.depth_range[0]);
    }

    #[test]
    fn nearer_object_wins_and_ties_go_to_the_lower_index() {
        let mut scene = quad_scene(0.0);
        let mut front = quad_scene(0.5).objects.remove(0);
        front.name = "front".into();
        scene.objects.push(front.clone());
        let camera = cam(DVec3::new(0.0, 0.0, 3.0), 32, 32);
        let b = rasterize_scene(&ctx(), &scene, &camera, 1.0).unwrap();
        assert_eq!(b.object[16 * 32 + 16], 2);
        // Identical coplanar copies: the first object wins everywhere.
        let twin = Scene { objects: vec![front.clone(), front], cameras: vec![], ..Default::default() };
        let b = rasterize_scene(&ctx(), &twin, &camera, 1.0).unwrap();
        assert!(b.object.iter().all(|&o| o != 2));
    }

    #[test]
    fn garbage_input_does_not_panic() {
        let scene = Scene {
            objects: vec![MeshObject {
                name: "bad".into(),
                positions: vec![
                    Vec3::new(f32::NAN, 0.0, 0.0),
                    Vec3::splat(f32::INFINITY),
                    Vec3::ZERO,
                    Vec3::splat(1e30),
                ],
                triangles: vec![[0, 1, 2], [2, 3, 7], [2, 2, 2], [1, 2, 3]],
                rest: Vec::new(),
                ..Default::default()
            }],
            cameras: vec![],
            ..Default::default()
        };
        let camera = cam(DVec3::new(0.0, 0.0, 3.0), 16, 16);
        let b = rasterize_scene(&ctx(), &scene, &camera, 1.0).unwrap();
        assert_eq!(b.depth.len(), 256);
        assert!(rasterize_scene(&ctx(), &scene, &camera, f32::NAN).is_err());
        let huge = Camera { width: 32768, height: 32768, ..camera };
        assert!(rasterize_scene(&ctx(), &scene, &huge, 16.0).unwrap_err().message.contains("too large"));
        assert_eq!(RenderBuffers.validate(&RenderBuffersParams { depth_scale: -1.0 })[0].param, "depth_scale");
    }
}
