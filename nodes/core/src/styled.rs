//! `Styled`: a stylized drawing as a vector scene (SPEC 7): filled regions and strokes, ready to
//! be composited. Coordinates are image pixels at scale 1 (origin top-left, y down).

use glam::DVec2;
use serde::{Deserialize, Serialize};

/// One filled region.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Fill {
    /// The region of the stylized map it fills.
    pub region: u32,
    /// The original regions it is made of (for a fill of the original map: itself), ascending.
    pub parts: Vec<u32>,
    /// Straight (not premultiplied) sRGB colour and opacity.
    pub colour: [u8; 4],
    /// Its boundary as closed rings (last point not repeated), filled with the non-zero rule:
    /// the outer boundary and the holes, all with the region on the same side.
    pub rings: Vec<Vec<DVec2>>,
}

/// One stroke: a chain of curves drawn as one line with a width profile.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Stroke {
    /// The curves of the stylized map it follows, in order.
    pub curves: Vec<u32>,
    /// Sketchy overdraw pass (0: the line the fills follow).
    pub pass: u32,
    /// Centre line.
    pub points: Vec<DVec2>,
    /// Width (px) at each point.
    pub widths: Vec<f32>,
    /// The last point joins the first.
    pub closed: bool,
    /// Straight sRGB colour and opacity.
    pub colour: [u8; 4],
}

/// A stylized drawing: paper, fills (drawn first, in order), strokes (drawn over them, in order).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Styled {
    /// Canvas width in pixels at scale 1.
    pub width: u32,
    /// Canvas height in pixels at scale 1.
    pub height: u32,
    /// The paper's colour (straight sRGB and opacity).
    pub paper: [u8; 4],
    /// Region fills.
    pub fills: Vec<Fill>,
    /// Strokes.
    pub strokes: Vec<Stroke>,
}

impl Styled {
    /// Total number of points over all strokes and fill rings.
    pub fn points(&self) -> usize {
        self.strokes.iter().map(|s| s.points.len()).sum::<usize>()
            + self.fills.iter().flat_map(|f| &f.rings).map(Vec::len).sum::<usize>()
    }
}
