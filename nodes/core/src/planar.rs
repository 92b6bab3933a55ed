//! `PlanarMap`: the topology of a line drawing (SPEC 3, paper 3 and figure 2).
//!
//! The constrained Delaunay triangulation of every visible segment and the image frame is kept
//! ([`PlanarMap::vertices`], [`PlanarMap::triangles`]); regions are its connected components
//! across non-constraint edges; curves are maximal chains of constraint edges between junctions
//! (vertices whose constraint degree, frame edges included, is not 2), frame edges excluded;
//! variables are the optimization's unknowns: one per unordered pair of adjacent regions (shared
//! by every curve between them) and one per interior curve (same region on both sides).
//!
//! Coordinates are image pixels, origin top-left, y down. **Left and right** of a curve are
//! defined by the sign of the cross product: walking from `vertices[k]` to `vertices[k + 1]`
//! with direction `d`, a point `p` is on the *left* when `d.x * (p - a).y - d.y * (p - a).x > 0`
//! (in a y-down picture that is the viewer's right-hand side).

use glam::DVec2;
use serde::{Deserialize, Serialize};

/// One triangle of the triangulation, counter-clockwise in (x, y) coordinates.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Triangle {
    /// Indices into [`PlanarMap::vertices`].
    pub v: [u32; 3],
    /// The region it belongs to.
    pub region: u32,
}

/// A region: a connected component of triangles across non-constraint edges.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Region {
    /// Area in pixels^2 at image resolution (sum of its triangles; all regions sum to W x H).
    pub area: f64,
    /// Pixels of the label image (depth-buffer resolution) whose centre lies in the region.
    pub pixels: u32,
    /// The distinct regions it shares a curve with, ascending.
    pub neighbours: Vec<u32>,
    /// Exactly one neighbour (SPEC 3). See also `touches_frame`.
    pub island: bool,
    /// Mostly background pixels in the depth buffer (strictly more than half of its pixels;
    /// for a region with no pixel, the pixel under its largest triangle's centroid).
    pub background: bool,
    /// Some of its boundary is the image frame.
    pub touches_frame: bool,
    /// Fraction of its pixels that are background.
    pub background_fraction: f32,
    /// 25th percentile (nearest rank) of the normalized depth of its object pixels;
    /// `f32::INFINITY` when it has none (the objective substitutes the background depth `b`).
    pub depth_p25: f32,
    /// 75th percentile, as `depth_p25`.
    pub depth_p75: f32,
}

/// A curve: a maximal chain of constraint edges between junctions (or a closed loop).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Curve {
    /// Indices into [`PlanarMap::vertices`], at least two; a closed curve does not repeat its first.
    pub vertices: Vec<u32>,
    /// The last vertex connects back to the first (a loop with no junction).
    pub closed: bool,
    /// Region on the left (see the module documentation for the orientation).
    pub left: u32,
    /// Region on the right.
    pub right: u32,
    /// Its variable (index into [`PlanarMap::variables`]).
    pub variable: u32,
    /// Length in pixels.
    pub length: f64,
}

impl Curve {
    /// Same region on both sides (figure 2, C5): the curve lies inside one region.
    pub fn is_interior(&self) -> bool {
        self.left == self.right
    }

    /// Its segments as vertex index pairs (including the closing one of a closed curve).
    pub fn segments(&self) -> impl Iterator<Item = [u32; 2]> + '_ {
        let n = self.vertices.len();
        let count = if self.closed && n > 2 { n } else { n.saturating_sub(1) };
        (0..count).map(move |k| [self.vertices[k], self.vertices[(k + 1) % n]])
    }
}

/// An optimization variable (one priority z).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Variable {
    /// The two regions it separates, ascending; equal for an interior curve's variable.
    pub regions: [u32; 2],
    /// The curves that share it, ascending.
    pub curves: Vec<u32>,
}

impl Variable {
    /// The variable of one interior curve.
    pub fn is_interior(&self) -> bool {
        self.regions[0] == self.regions[1]
    }
}

/// Region index per pixel at depth-buffer resolution.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LabelImage {
    /// Width in pixels (the depth buffer's).
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Label pixels per image pixel (the buffers' `scale`).
    pub scale: f32,
    /// Region per pixel, row-major from the top-left; pixel `(x, y)` is the region containing
    /// image point `((x + 0.5) / scale, (y + 0.5) / scale)`.
    #[serde(with = "crate::pod")]
    pub labels: Vec<u32>,
}

/// What building the map did to its input (the extensions of the paper are counted here).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BuildStats {
    /// Segments read from the lines (frame excluded).
    pub input_segments: usize,
    /// Segments with a non-finite coordinate, dropped.
    pub non_finite_segments: usize,
    /// Points merged into an earlier point within `merge_distance` (or onto the frame).
    pub merged_points: usize,
    /// Zero-length or duplicate segments dropped (after merging).
    pub dropped_segments: usize,
    /// Dangling ends snapped onto a line or the frame within `snap_tolerance`.
    pub snapped_ends: usize,
    /// Dangling ends left (constraint degree 1) in the triangulation.
    pub dangling_ends: usize,
    /// Vertices spade created where constraints cross.
    pub split_vertices: usize,
    /// Label-image pixels no triangle claimed (filled from a neighbour; 0 in practice).
    pub unclaimed_pixels: usize,
}

/// What `prefilter` removed (SPEC 4), per rule.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PrefilterStats {
    /// Scale alpha (pixels).
    pub alpha: f64,
    /// Seed of the initial z.
    pub seed: u64,
    /// Passes until nothing changed.
    pub passes: usize,
    /// Curves and regions of the input map.
    pub curves_before: usize,
    /// Regions of the input map.
    pub regions_before: usize,
    /// Interior curves shorter than sqrt(alpha) removed.
    pub short_interior_curves: usize,
    /// Islands with area below alpha removed.
    pub islands: usize,
    /// Curves removed around (and inside) those islands.
    pub island_curves: usize,
    /// Sub-pixel slivers (area below `sliver_area`, or mean width below `sliver_width`) merged
    /// into their longest-shared neighbour.
    pub slivers: usize,
    /// Curves removed to merge those slivers.
    pub sliver_curves: usize,
}

/// The planar map of a line drawing.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PlanarMap {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Triangulation vertices in image pixels.
    pub vertices: Vec<DVec2>,
    /// Triangles (they tile the frame exactly).
    pub triangles: Vec<Triangle>,
    /// Regions; `triangles[t].region` and `labels` index them.
    pub regions: Vec<Region>,
    /// Curves, in a deterministic order.
    pub curves: Vec<Curve>,
    /// Variables, in order of their first curve.
    pub variables: Vec<Variable>,
    /// Region label per depth-buffer pixel.
    pub labels: LabelImage,
    /// One priority per variable, set by `prefilter` (uniform in [0.1, 0.2]); empty before.
    pub z: Vec<f32>,
    /// What building did.
    pub stats: BuildStats,
    /// What the prefilter removed, when this map is its output.
    pub prefilter: Option<PrefilterStats>,
}

impl PlanarMap {
    /// Number of island regions.
    pub fn island_count(&self) -> usize {
        self.regions.iter().filter(|r| r.island).count()
    }

    /// Number of background regions.
    pub fn background_count(&self) -> usize {
        self.regions.iter().filter(|r| r.background).count()
    }

    /// Number of interior curves.
    pub fn interior_curve_count(&self) -> usize {
        self.curves.iter().filter(|c| c.is_interior()).count()
    }

    /// A curve's points in pixels.
    pub fn curve_points(&self, curve: &Curve) -> Vec<DVec2> {
        curve.vertices.iter().map(|&v| self.vertices[v as usize]).collect()
    }
}
