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
use regionink_core::{ParamIssue, Params};
use serde::{Deserialize, Serialize};

/// Parameters of `extract_lines`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Params)]
#[serde(default, deny_unknown_fields)]
pub struct ExtractLinesParams {
    /// extract occluding contours: edges between a front- and a back-facing triangle, facing
    /// judged from the eye position
    pub contours: bool,
    /// extract boundaries: edges with exactly one triangle
    pub boundaries: bool,
    /// extract creases: edges whose two triangles face the eye the same way with normals more
    /// than crease_angle apart; non-manifold edges count as creases
    pub creases: bool,
    /// crease threshold in degrees between the face normals (45.57 = Freestyle's 134.43 between
    /// the faces)
    #[param(min = 0.0, max = 180.0)]
    pub crease_angle: f64,
    /// vertices closer than this fraction of the scene's bounding-box diagonal are one vertex for
    /// adjacency; 0 welds identical positions only
    #[param(min = 0.0, max = 0.01)]
    pub weld_tolerance: f64,
    /// depth-test tolerance as a fraction of the visible depth range; a fixed floor of 1e-5 of
    /// the farthest visible distance absorbs float error
    #[param(min = 0.0, max = 1.0)]
    pub depth_tolerance: f64,
    /// largest distance between depth-test samples along a line, image pixels
    #[param(min = 0.01, max = 0.5)]
    pub sample_spacing: f64,
    /// visible polylines shorter than this many pixels are dropped, >= 0
    pub min_length: f64,
    /// extract material boundaries: edges between faces of different materials (Freestyle's
    /// material boundary), where no contour or crease is
    pub material_boundaries: bool,
    /// extract colour boundaries: edges across which the faces' base colours (factor times
    /// texture, sampled over each face) differ by more than colour_threshold, where no contour,
    /// crease or material boundary is
    pub colour_boundaries: bool,
    /// colour boundary threshold: the largest difference of one sRGB channel (0..1) between the
    /// two faces' base colours
    #[param(min = 0.0, max = 1.0)]
    pub colour_threshold: f64,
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
            material_boundaries: false,
            colour_boundaries: false,
            colour_threshold: 0.2,
        }
    }
}

/// The checks the table cannot declare: `min_length` has no upper bound.
pub fn validate(p: &ExtractLinesParams) -> Vec<ParamIssue> {
    let mut issues = Vec::new();
    require_in_range(&mut issues, "min_length", p.min_length, 0.0, f64::MAX);
    issues
}

#[cfg(test)]
mod tests {
    use super::*;
    use regionink_core::ParamTable;

    #[test]
    fn defaults_pass_and_bad_values_are_named() {
        let issues = |p: &ExtractLinesParams| [p.table_issues(), validate(p)].concat();
        assert!(issues(&ExtractLinesParams::default()).is_empty());
        let bad = ExtractLinesParams {
            crease_angle: f64::NAN,
            weld_tolerance: -1.0,
            depth_tolerance: 2.0,
            sample_spacing: 0.75,
            min_length: f64::INFINITY,
            ..Default::default()
        };
        let names: Vec<String> = issues(&bad).into_iter().map(|i| i.param).collect();
        assert_eq!(names, ["crease_angle", "weld_tolerance", "depth_tolerance", "sample_spacing", "min_length"]);
        assert_eq!(ExtractLinesParams::param_docs().len(), 11);
    }
}
