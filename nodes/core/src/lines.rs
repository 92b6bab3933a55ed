//! `Lines`: visible feature lines of a scene as image-space polylines that remember their 3D
//! origin (SPEC 2).
//!
//! Each polyline has one kind and one object (chaining never joins different kinds or
//! objects). Each vertex keeps its pixel position, its world-space point, its normalized depth
//! (as in [`Buffers`](crate::Buffers): 0 nearest, 1 farthest visible object depth) and the mesh
//! edge it lies on, as the two welded vertex indices of that edge within its object.

use glam::{DVec2, Vec3};
use serde::{Deserialize, Serialize};

/// The kind of a feature line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum LineKind {
    /// Occluding contour: an edge between a front-facing and a back-facing triangle.
    Contour,
    /// Boundary: an edge with exactly one triangle.
    Boundary,
    /// Crease: both triangles front-facing, normals apart by more than the crease angle.
    Crease,
    /// Material boundary: an edge between faces of different materials (Freestyle's).
    MaterialBoundary,
    /// Colour boundary: an edge across which the faces' sampled base colours differ by more
    /// than a threshold (one material, a palette texture).
    ColourBoundary,
}

impl LineKind {
    /// Every kind.
    pub const ALL: [LineKind; 5] =
        [Self::Contour, Self::Boundary, Self::Crease, Self::MaterialBoundary, Self::ColourBoundary];

    /// Lower-case name, as used in summaries and SVG classes.
    pub fn name(self) -> &'static str {
        match self {
            Self::Contour => "contour",
            Self::Boundary => "boundary",
            Self::Crease => "crease",
            Self::MaterialBoundary => "material",
            Self::ColourBoundary => "colour",
        }
    }
}

/// A mesh edge: the welded vertex indices of its ends within its object, `a < b`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct MeshEdge {
    /// Smaller welded vertex index.
    pub a: u32,
    /// Larger welded vertex index.
    pub b: u32,
}

/// One polyline vertex.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LineVertex {
    /// Position in image pixels (origin top-left, y down).
    pub pos: DVec2,
    /// The world-space point it projects from.
    pub point: Vec3,
    /// Normalized depth (0 nearest .. 1 farthest visible object depth; may leave 0..1 slightly).
    pub depth: f32,
    /// The mesh edge the vertex lies on (for a vertex where two edges meet, the edge of the
    /// segment that ends at it, or for the first vertex the segment that starts at it).
    pub edge: MeshEdge,
    /// Index of the object (in the scene) the edge belongs to.
    pub object: u32,
    /// The same surface point in the scene's rest pose ([`crate::MeshObject::rest`]; `point`
    /// when nothing is animated), from the least corner of the rest pose's bounding box: where
    /// it is on the surface, whatever the animation does.
    pub rest: Vec3,
}

/// A chain of visible segments of one kind on one object.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Polyline {
    /// What kind of line this is.
    pub kind: LineKind,
    /// Index of the object (in the scene).
    pub object: u32,
    /// Whether the last vertex connects back to the first.
    pub closed: bool,
    /// At least two vertices.
    pub vertices: Vec<LineVertex>,
}

impl Polyline {
    /// Length in pixels (including the closing segment of a closed polyline).
    pub fn length_px(&self) -> f64 {
        let mut len: f64 = self.vertices.windows(2).map(|w| w[0].pos.distance(w[1].pos)).sum();
        if self.closed && self.vertices.len() > 2 {
            len += self.vertices[self.vertices.len() - 1].pos.distance(self.vertices[0].pos);
        }
        len
    }
}

/// The visible lines of a scene from a camera.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Lines {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// The polylines, in a deterministic order.
    pub polylines: Vec<Polyline>,
    /// Scene units per pixel for what is attached to the surface (a wavelength in px becomes
    /// this many units on the rest pose): at the depth of the scene's centre, rounded to a
    /// quarter octave, so the same at every frame of an orbit or of an object moving in place;
    /// 0 when unknown.
    #[serde(default)]
    pub rest_units_per_px: f64,
    /// Per scene triangle id (as [`crate::Buffers::triangle`] counts them), the surface patch it
    /// belongs to, named by the smallest triangle id in it. A patch is a connected piece of one
    /// object's surface bounded by its boundaries, creases and material (or colour) boundaries,
    /// found on the rest pose: it depends neither on the view nor on the animation's pose.
    /// Empty when unknown.
    #[serde(default, with = "crate::pod")]
    pub patches: Vec<u32>,
}

impl Lines {
    /// Total vertex count.
    pub fn vertex_count(&self) -> usize {
        self.polylines.iter().map(|p| p.vertices.len()).sum()
    }

    /// Total length in pixels.
    pub fn length_px(&self) -> f64 {
        self.polylines.iter().map(Polyline::length_px).sum()
    }

    /// Number of polylines of a kind.
    pub fn count(&self, kind: LineKind) -> usize {
        self.polylines.iter().filter(|p| p.kind == kind).count()
    }
}
