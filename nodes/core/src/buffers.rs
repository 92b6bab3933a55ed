//! `Buffers`: the depth, normal, object-id, albedo and material-id rasters of a scene seen by a camera.
//!
//! Rendered at `scale` times the image size (SPEC 1: `depth_scale`, default 2). Pixel `(x, y)`
//! of a buffer covers image-space `[x / scale, (x + 1) / scale) x [y / scale, (y + 1) / scale)`.

use serde::{Deserialize, Serialize};

/// Rasters at buffer resolution, row-major from the top-left.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Buffers {
    /// Buffer width in pixels (`round(image width x scale)`).
    pub width: u32,
    /// Buffer height in pixels.
    pub height: u32,
    /// Buffer pixels per image pixel.
    pub scale: f32,
    /// Normalized depth per pixel: object pixels run 0 (nearest) ..= 1 (farthest) over the
    /// visible object depths; background pixels are `f32::INFINITY` (see [`Buffers::is_background`]).
    #[serde(with = "crate::pod")]
    pub depth: Vec<f32>,
    /// The camera-space distance `zc` that normalized depth 0 and 1 stand for.
    pub depth_range: [f32; 2],
    /// Unit world-space normal of the visible triangle per pixel, facing the camera; zero on background.
    #[serde(with = "crate::pod")]
    pub normal: Vec<[f32; 3]>,
    /// Object index + 1 of the visible triangle per pixel; 0 on background.
    #[serde(with = "crate::pod")]
    pub object: Vec<u32>,
    /// Linear RGB base colour (material factor times texture) of the visible surface per pixel;
    /// zero on background. Empty when the scene has no materials: every surface is then the
    /// default material's white ([`Buffers::albedo_at`]).
    #[serde(default, with = "crate::pod")]
    pub albedo: Vec<[f32; 3]>,
    /// Material index + 1 of the visible triangle per pixel; 0 on background and where the
    /// triangle has the default material. Empty when the scene has no materials.
    #[serde(default, with = "crate::pod")]
    pub material: Vec<u32>,
    /// Scene triangle id of the visible triangle per pixel (objects in order, each object's
    /// triangles in order, counted over the whole scene; [`NO_TRIANGLE`] on background). Empty
    /// when unknown (a loaded depth pass).
    #[serde(default, with = "crate::pod")]
    pub triangle: Vec<u32>,
    /// The camera the buffers were rendered through (image size and projection), when known
    /// (`render_buffers` always sets it; a loaded depth pass may not carry one).
    #[serde(default)]
    pub camera: Option<crate::Camera>,
}

/// [`Buffers::triangle`] on background.
pub const NO_TRIANGLE: u32 = u32::MAX;

impl Buffers {
    /// Whether buffer pixel `i` shows no object.
    pub fn is_background(&self, i: usize) -> bool {
        self.object[i] == 0
    }

    /// Buffer pixel `i`'s linear RGB base colour: the albedo buffer's, or white on an object
    /// (black on background) when the scene had no materials.
    pub fn albedo_at(&self, i: usize) -> [f32; 3] {
        match self.albedo.get(i) {
            Some(a) => *a,
            None if self.is_background(i) => [0.0; 3],
            None => [1.0; 3],
        }
    }

    /// Buffer pixel `i`'s material index + 1 (0: background or the default material).
    pub fn material_at(&self, i: usize) -> u32 {
        self.material.get(i).copied().unwrap_or(0)
    }

    /// Camera-space distance of normalized depth `d`.
    pub fn view_depth(&self, d: f32) -> f32 {
        self.depth_range[0] + d * (self.depth_range[1] - self.depth_range[0])
    }

    /// Normalized depth of camera-space distance `zc` (may fall outside 0..1).
    pub fn normalized_depth(&self, zc: f32) -> f32 {
        let span = self.depth_range[1] - self.depth_range[0];
        if span > 0.0 { (zc - self.depth_range[0]) / span } else { 0.0 }
    }
}
