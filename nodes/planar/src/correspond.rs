//! Correspondence between frames (SPEC 9): what persists from one frame of a shot to another.
//!
//! A curve of a planar map lies on mesh edges of the scene ([`EdgeKey`]: the object and the
//! edge's welded ends), found by looking up where each short piece of the curve lies among the
//! extracted lines it was built from ([`Piece`], [`curve_pieces`]). Two frames' curves correspond
//! through the edges they share, weighted by the length along them: a keyframe's decision per
//! curve becomes a prior for the curves of another frame ([`keyframe_prior`]), at least
//! [`MIN_SHARED`] of a curve's length on edges the keyframe has (and at least [`MIN_PRIOR_PX`]
//! long); a frame between two keyframes interpolates their priors by frame distance
//! ([`interpolate`]) and reads them as decisions ([`decided`]). The stages that stay coherent
//! over a shot use it: `prefilter` here (what it deleted at the keyframes) and `optimize` (what
//! the keyframes drew).

use std::collections::HashMap;

use glam::{DVec2, Vec3};
use regionink_core::planar::Curve;
use regionink_core::{Lines, PlanarMap, PortSpec, StageError, ValueKind};

/// A mesh edge of one object: (object, smaller welded vertex, larger welded vertex).
pub type EdgeKey = (u32, u32, u32);

/// A curve piece lies on a line when the line passes within this many pixels of its middle.
pub const REACH_PX: f64 = 1.5;
/// Curves are looked up in pieces at most this long (px).
pub const PIECE_PX: f64 = 2.0;
/// The share of a variable's length that must lie on edges a keyframe drew for it to take that
/// keyframe's prior.
pub const MIN_SHARED: f64 = 0.5;
/// A curve is mixed when its keyframes kept at least this much of it (px) and deleted at least
/// this much: `threshold` then draws its kept part when it deletes it (`Priorities::part_prior`).
pub const MIXED_PX: f64 = 4.0 * PIECE_PX;
/// A priority whose pieces on lines are shorter than this (px) takes no prior: it is one lookup
/// at a junction, where the lines that meet all pass within reach, so the edge it finds may be
/// another line's (one a keyframe deleted), and holding it there opens the regions it closes.
pub const MIN_PRIOR_PX: f64 = PIECE_PX;

/// The extracted lines' segments in a uniform grid, to find the one nearest a point.
pub struct SegmentGrid {
    cell: f64,
    cells: HashMap<(i64, i64), Vec<u32>>,
    segments: Vec<([DVec2; 2], [Vec3; 2], EdgeKey)>,
}

/// A short piece of a curve: the mesh edge it lies on, the world point it shows and its length (px).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Piece {
    /// The mesh edge.
    pub edge: EdgeKey,
    /// The world-space point under its middle.
    pub point: Vec3,
    /// Its length in pixels.
    pub length: f64,
}

impl SegmentGrid {
    /// The segments of `lines`.
    pub fn new(lines: &Lines) -> Self {
        let mut segments = Vec::new();
        for p in &lines.polylines {
            let n = p.vertices.len();
            let count = if p.closed && n > 2 { n } else { n.saturating_sub(1) };
            for k in 0..count {
                let (a, b) = (&p.vertices[k], &p.vertices[(k + 1) % n]);
                // A segment lies on the edge of the vertex that ends it (see `LineVertex::edge`).
                let edge = if k + 1 < n { b.edge } else { a.edge };
                segments.push(([a.pos, b.pos], [a.point, b.point], (b.object, edge.a, edge.b)));
            }
        }
        let cell = 4.0;
        let mut cells: HashMap<(i64, i64), Vec<u32>> = HashMap::new();
        for (i, (s, _, _)) in segments.iter().enumerate() {
            let (lo, hi) = (s[0].min(s[1]) - DVec2::splat(REACH_PX), s[0].max(s[1]) + DVec2::splat(REACH_PX));
            if !lo.is_finite() || !hi.is_finite() {
                continue;
            }
            let (x0, y0) = ((lo.x / cell).floor() as i64, (lo.y / cell).floor() as i64);
            let (x1, y1) = ((hi.x / cell).floor() as i64, (hi.y / cell).floor() as i64);
            // A segment longer than the whole picture is clipped to what can matter.
            if (x1 - x0) * (y1 - y0) > 1 << 20 {
                continue;
            }
            for x in x0..=x1 {
                for y in y0..=y1 {
                    cells.entry((x, y)).or_default().push(i as u32);
                }
            }
        }
        Self { cell, cells, segments }
    }

    /// The edge of the segment nearest `p` within [`REACH_PX`] (ties to the lower index), and
    /// the world point there.
    fn edge_near(&self, p: DVec2) -> Option<(EdgeKey, Vec3)> {
        let key = ((p.x / self.cell).floor() as i64, (p.y / self.cell).floor() as i64);
        let mut best: Option<(f64, u32, f64)> = None;
        for &i in self.cells.get(&key)? {
            let ([a, b], _, _) = self.segments[i as usize];
            let (t, q) = crate::build::closest(a, b, p);
            let d = p.distance(q);
            if d <= REACH_PX && best.is_none_or(|(bd, bi, _)| d < bd || (d == bd && i < bi)) {
                best = Some((d, i, t));
            }
        }
        best.map(|(_, i, t)| {
            let (_, [pa, pb], edge) = self.segments[i as usize];
            (edge, pa.lerp(pb, t as f32))
        })
    }
}

/// Per curve of `map`: the pieces of it that lie on lines.
pub fn curve_pieces(map: &PlanarMap, lines: &Lines) -> Vec<Vec<Piece>> {
    pieces_of(&SegmentGrid::new(lines), &map.vertices, &map.curves)
}

/// Per curve (its vertices indexing `vertices`): the pieces of it that lie on the lines of `grid`.
pub fn pieces_of(grid: &SegmentGrid, vertices: &[DVec2], curves: &[Curve]) -> Vec<Vec<Piece>> {
    curves.iter().map(|c| segment_pieces(grid, vertices, c).into_iter().flatten().collect()).collect()
}

/// Per segment of `curve` (in [`Curve::segments`] order): the pieces of it that lie on the lines
/// of `grid`.
pub fn segment_pieces(grid: &SegmentGrid, vertices: &[DVec2], curve: &Curve) -> Vec<Vec<Piece>> {
    curve
        .segments()
        .map(|[a, b]| {
            let (a, b) = (vertices[a as usize], vertices[b as usize]);
            let length = a.distance(b);
            let pieces = (length / PIECE_PX).ceil().max(1.0);
            (0..pieces as usize)
                .filter_map(|j| {
                    let (edge, point) = grid.edge_near(a.lerp(b, (j as f64 + 0.5) / pieces))?;
                    Some(Piece { edge, point, length: length / pieces })
                })
                .collect()
        })
        .collect()
}

/// What one keyframe says of a frame's priorities: per priority of the frame, the
/// length-weighted mean over its pieces of the keyframe priority of the piece nearest in the world
/// on the same mesh edge (`None` where less than [`MIN_SHARED`] of its length lies on edges the
/// keyframe drew, or its pieces are shorter than [`MIN_PRIOR_PX`]).
pub fn keyframe_prior(
    frame_pieces: &[Vec<Piece>],
    keyframe_pieces: &[Vec<Piece>],
    keyframe_z: &[f32],
) -> Vec<Option<f32>> {
    let mut on_edge: HashMap<EdgeKey, Vec<(Vec3, f32)>> = HashMap::new();
    for (i, pieces) in keyframe_pieces.iter().enumerate() {
        let Some(&z) = keyframe_z.get(i) else { continue };
        for piece in pieces {
            on_edge.entry(piece.edge).or_default().push((piece.point, z));
        }
    }
    frame_pieces
        .iter()
        .map(|pieces| {
            let total: f64 = pieces.iter().map(|p| p.length).sum();
            let (mut num, mut shared) = (0.0, 0.0);
            for piece in pieces {
                let Some(there) = on_edge.get(&piece.edge) else { continue };
                let nearest = there
                    .iter()
                    .map(|&(point, z)| (point.distance_squared(piece.point), z))
                    .min_by(|a, b| a.0.total_cmp(&b.0))
                    .map(|(_, z)| z);
                if let Some(z) = nearest {
                    num += piece.length * f64::from(z);
                    shared += piece.length;
                }
            }
            (total >= MIN_PRIOR_PX && shared >= MIN_SHARED * total).then(|| (num / shared) as f32)
        })
        .collect()
}

/// The prior of a frame at `t` (0 at the first keyframe, 1 at the second) between two keyframes'
/// priors: interpolated where both give one, the one that does otherwise.
pub fn interpolate(first: &[Option<f32>], second: &[Option<f32>], t: f32) -> Vec<Option<f32>> {
    first
        .iter()
        .zip(second)
        .map(|(&a, &b)| match (a, b) {
            (Some(a), Some(b)) => Some(a + (b - a) * t),
            (a, b) => a.or(b),
        })
        .collect()
}

/// A prior as a decision: 1 from 0.5 up (kept by most of what it corresponds to, or by the nearer
/// keyframe), else 0. Priors left between 0 and 1 would leave those variables to be decided
/// afresh at every frame, which is the flicker coherence is for; decided ones flip once, where
/// their keyframes disagree, half way between them.
pub fn decided(prior: &[Option<f32>]) -> Vec<Option<f32>> {
    prior.iter().map(|p| p.map(|z| if z >= 0.5 { 1.0 } else { 0.0 })).collect()
}

/// The `lines` input of a stage that stays coherent through the mesh edges its curves lie on.
pub fn lines_port() -> PortSpec {
    PortSpec::new("lines", ValueKind::Lines, "the lines the map was built from (what `keyframe_stride` matches)")
        .optional()
}

/// The error of a coherent stage whose `lines` input is not connected.
pub fn need_lines() -> StageError {
    StageError::param(
        "keyframe_stride",
        "coherence across frames matches curves through the mesh edges they lie on: connect the `lines` input \
         (the lines the planar map was built from)",
    )
}

/// Checks that the engine handed over the keyframes a stage asked for at `frame`, and says where
/// `frame` lies between them (0 at the first; 0 with one keyframe).
pub fn between_keyframes(frame: i64, asked: &[i64], handed: &[i64]) -> Result<f32, StageError> {
    if handed != asked {
        return Err(StageError::new(format!(
            "frame {frame} reads keyframes {asked:?}, but {handed:?} were handed over (is this a sequence run?)"
        )));
    }
    Ok(match handed {
        [first, second] => (frame - first) as f32 / (second - first) as f32,
        _ => 0.0,
    })
}
