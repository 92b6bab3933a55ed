//! The parameters of `extract_lines`, their defaults, documentation and checks.
//!
//! Tolerances, and why they are what they are:
//! - `weld_tolerance` (default 1e-6 of the scene's bounding-box diagonal): glTF and OBJ seams
//!   duplicate vertices bit for bit or within float rounding of a transform (~1e-7 relative in
//!   f32); 1e-6 catches those and is far below any real feature (a 1 m model welds within 1 um).
//! - `depth_tolerance` (default 1e-3 of the visible depth range, plus a fixed precision floor of
//!   1e-5 of the farthest visible distance, see [`crate::visibility`]): the depth test compares
//!   the buffer with the exact depth of the line's own surface at each probed pixel, so the
//!   tolerance only has to absorb f32 rasterization error (~1e-6). A relative tolerance scales
//!   with the scene; 1e-3 of the depth range lets a line show through only a part thinner than a
//!   thousandth of the scene's depth (1 mm in a 1 m deep scene, a 2 mm glass pane in a 20 cm
//!   deep window shows nothing through it).
//! - `sample_spacing` (default 0.5 px, at most 0.5): SPEC 2; the depth buffer is 2x the image,
//!   so 0.5 image px is one buffer pixel: no buffer pixel along a line is skipped.
//! - `min_length` (default 0.5 px): visible polylines shorter than this are specks from
//!   visibility noise at junctions; they are dropped after chaining.
//! - `crease_angle` (default 45.57 degrees between the face normals, Freestyle's 134.43 between
//!   the faces).

use regionink_core::stage::require_in_range;
use regionink_core::{ParamDoc, ParamIssue};
use serde::{Deserialize, Serialize};

/// Parameters of `extract_lines`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct ExtractLinesParams {
    /// Extract occluding contours.
    pub contours: bool,
    /// Extract boundaries (edges with one triangle).
    pub boundaries: bool,
    /// Extract creases (and non-manifold edges).
    pub creases: bool,
    /// Crease threshold: the angle between the two face normals, in degrees.
    pub crease_angle: f64,
    /// Weld distance, relative to the scene's bounding-box diagonal.
    pub weld_tolerance: f64,
    /// Depth-test tolerance, relative to the visible depth range of the buffers.
    pub depth_tolerance: f64,
    /// Largest distance between depth samples along a line, in image pixels.
    pub sample_spacing: f64,
    /// Visible polylines shorter than this (pixels) are dropped.
    pub min_length: f64,
}

impl Default for ExtractLinesParams {
    fn default() -> Self {
        Self {
            contours: true,
            boundaries: true,
            creases: true,
            crease_angle: 45.57,
            weld_tolerance: 1e-6,
            depth_tolerance: 1e-3,
            sample_spacing: 0.5,
            min_length: 0.5,
        }
    }
}

/// Smallest accepted `sample_spacing` (keeps the sample count bounded).
pub const MIN_SPACING: f64 = 0.01;
/// Largest accepted `sample_spacing` (SPEC 2).
pub const MAX_SPACING: f64 = 0.5;

/// Documentation of every parameter, in the struct's order.
pub fn docs() -> Vec<ParamDoc> {
    vec![
        ParamDoc::opt(
            "contours",
            "extract occluding contours: edges between a front- and a back-facing triangle, facing judged from the eye position (default true)",
        ),
        ParamDoc::opt("boundaries", "extract boundaries: edges with exactly one triangle (default true)"),
        ParamDoc::opt(
            "creases",
            "extract creases: edges whose two triangles face the eye the same way with normals more than crease_angle apart; non-manifold edges count as creases (default true)",
        ),
        ParamDoc::opt(
            "crease_angle",
            "crease threshold in degrees between the face normals, 0..=180 (default 45.57 = Freestyle's 134.43 between the faces)",
        ),
        ParamDoc::opt(
            "weld_tolerance",
            "vertices closer than this fraction of the scene's bounding-box diagonal are one vertex for adjacency, 0..=0.01; 0 welds identical positions only (default 1e-6)",
        ),
        ParamDoc::opt(
            "depth_tolerance",
            "depth-test tolerance as a fraction of the visible depth range, 0..=1 (default 1e-3); a fixed floor of 1e-5 of the farthest visible distance absorbs float error",
        ),
        ParamDoc::opt(
            "sample_spacing",
            "largest distance between depth-test samples along a line, image pixels, 0.01..=0.5 (default 0.5)",
        ),
        ParamDoc::opt("min_length", "visible polylines shorter than this many pixels are dropped, >= 0 (default 0.5)"),
    ]
}

/// Semantic checks.
pub fn validate(p: &ExtractLinesParams) -> Vec<ParamIssue> {
    let mut issues = Vec::new();
    let mut range = |name: &str, v: f64, lo: f64, hi: f64| require_in_range(&mut issues, name, v, lo, hi);
    range("crease_angle", p.crease_angle, 0.0, 180.0);
    range("weld_tolerance", p.weld_tolerance, 0.0, 0.01);
    range("depth_tolerance", p.depth_tolerance, 0.0, 1.0);
    range("sample_spacing", p.sample_spacing, MIN_SPACING, MAX_SPACING);
    range("min_length", p.min_length, 0.0, f64::MAX);
    issues
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_pass_and_bad_values_are_named() {
        assert!(validate(&ExtractLinesParams::default()).is_empty());
        let bad = ExtractLinesParams {
            crease_angle: f64::NAN,
            weld_tolerance: -1.0,
            depth_tolerance: 2.0,
            sample_spacing: 0.75,
            min_length: f64::INFINITY,
            ..Default::default()
        };
        let names: Vec<String> = validate(&bad).into_iter().map(|i| i.param).collect();
        assert_eq!(names, ["crease_angle", "weld_tolerance", "depth_tolerance", "sample_spacing", "min_length"]);
        assert_eq!(docs().len(), 8);
    }
}
