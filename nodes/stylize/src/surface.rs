//! Noise attached to the surface (issue 18, no "shower door"): what `Wobble` and `Sketchy` with
//! `space: Surface` read instead of the screen position. Each point of a curve is *anchored* to
//! the rest-pose surface point of the extracted line under it ([`regionink_core::LineVertex::rest`]),
//! so the noise moves with the object (a camera orbit, a walk cycle) instead of staying on the
//! screen while the lines slide under it.
//!
//! Anchors are looked up on the undisplaced curves (the planar map's own geometry, which lies on
//! the extracted segments): a point takes the rest point of the nearest line segment within
//! [`REACH`] px, interpolated along it; ties go to the first segment in line order, so the same
//! point always gets the same anchor (curves that meet at a junction move it together). A point
//! with no line near (a curve along the image frame) takes the anchor of the nearest anchored
//! point of its curve; a curve with none stays in screen space.

use glam::{DVec2, DVec3};
use regionink_core::Lines;
use rustc_hash::FxHashMap;

/// How far (px) a curve point looks for the line it lies on.
pub const REACH: f64 = 3.0;

/// The extracted lines as segments on a grid, for anchor lookups.
pub struct Surface {
    /// Per segment: its two ends on screen and on the rest-pose surface.
    segments: Vec<([DVec2; 2], [DVec3; 2])>,
    grid: FxHashMap<(i64, i64), Vec<u32>>,
    cell: f64,
    /// Rest-pose units per pixel ([`Lines::rest_units_per_px`]).
    pub units_per_px: f64,
}

impl Surface {
    /// The surface of `lines`; `None` when the lines do not say how large the rest pose is
    /// (lines not extracted from a scene).
    pub fn new(lines: &Lines) -> Option<Self> {
        let units_per_px = lines.rest_units_per_px;
        if !(units_per_px.is_finite() && units_per_px > 0.0) {
            return None;
        }
        let cell = 8.0;
        let mut segments = Vec::with_capacity(lines.vertex_count());
        let mut grid: FxHashMap<(i64, i64), Vec<u32>> = FxHashMap::default();
        for polyline in &lines.polylines {
            let v = &polyline.vertices;
            let n = v.len();
            let closing = usize::from(polyline.closed && n > 2);
            for k in 1..n + closing {
                let (a, b) = (&v[k - 1], &v[k % n]);
                let index = segments.len() as u32;
                segments.push(([a.pos, b.pos], [a.rest.as_dvec3(), b.rest.as_dvec3()]));
                let (lo, hi) = (a.pos.min(b.pos) - DVec2::splat(REACH), a.pos.max(b.pos) + DVec2::splat(REACH));
                for y in (lo.y / cell).floor() as i64..=(hi.y / cell).floor() as i64 {
                    for x in (lo.x / cell).floor() as i64..=(hi.x / cell).floor() as i64 {
                        grid.entry((x, y)).or_default().push(index);
                    }
                }
            }
        }
        Some(Self { segments, grid, cell, units_per_px })
    }

    /// The rest-pose surface point under screen point `p`, if a line passes within [`REACH`].
    pub fn anchor(&self, p: DVec2) -> Option<DVec3> {
        let key = ((p.x / self.cell).floor() as i64, (p.y / self.cell).floor() as i64);
        let mut best: Option<(f64, u32, f64)> = None;
        for &si in self.grid.get(&key)? {
            let ([a, b], _) = self.segments[si as usize];
            let d = b - a;
            let len2 = d.length_squared();
            let t = if len2 > 0.0 { ((p - a).dot(d) / len2).clamp(0.0, 1.0) } else { 0.0 };
            let dist = p.distance(a + d * t);
            if dist <= REACH && best.is_none_or(|(bd, bs, _)| dist < bd || (dist == bd && si < bs)) {
                best = Some((dist, si, t));
            }
        }
        let (_, si, t) = best?;
        let (_, [ra, rb]) = self.segments[si as usize];
        Some(ra.lerp(rb, t))
    }

    /// Anchors of a curve's points: each point's own, else the nearest anchored point's of the
    /// curve (by index); `None` when no point of the curve has a line near.
    pub fn anchors(&self, points: &[DVec2]) -> Option<Vec<DVec3>> {
        let own: Vec<Option<DVec3>> = points.iter().map(|&p| self.anchor(p)).collect();
        let mut nearest: Vec<Option<(usize, DVec3)>> = vec![None; own.len()];
        let mut last: Option<(usize, DVec3)> = None;
        for (i, a) in own.iter().enumerate() {
            if let Some(a) = a {
                last = Some((i, *a));
            }
            nearest[i] = last;
        }
        let mut next: Option<(usize, DVec3)> = None;
        for i in (0..own.len()).rev() {
            if let Some(a) = own[i] {
                next = Some((i, a));
            }
            nearest[i] = match (nearest[i], next) {
                (Some((pi, pa)), Some((ni, na))) => Some(if ni - i < i - pi { (ni, na) } else { (pi, pa) }),
                (a, b) => a.or(b),
            };
        }
        nearest.into_iter().map(|n| n.map(|(_, a)| a)).collect()
    }

    /// `anchor` in cells of a noise field `wavelength` px across (at the rest scale).
    pub fn cells(&self, anchor: DVec3, wavelength: f64) -> DVec3 {
        anchor / (wavelength.max(1e-3) * self.units_per_px)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;
    use regionink_core::{LineKind, LineVertex, MeshEdge, Polyline};

    fn lines(offset: DVec2) -> Lines {
        let v = |x: f64, y: f64| LineVertex {
            pos: DVec2::new(x, y) + offset,
            point: Vec3::ZERO,
            depth: 0.5,
            edge: MeshEdge { a: 0, b: 1 },
            object: 0,
            rest: Vec3::new(x as f32, y as f32, 1.0),
        };
        Lines {
            width: 200,
            height: 100,
            rest_units_per_px: 0.01,
            patches: Vec::new(),
            polylines: vec![Polyline {
                kind: LineKind::Contour,
                object: 0,
                closed: false,
                vertices: vec![v(10.0, 50.0), v(60.0, 50.0)],
            }],
        }
    }

    #[test]
    fn a_point_on_a_line_is_anchored_where_the_line_is_on_the_surface_wherever_it_is_drawn() {
        for offset in [DVec2::ZERO, DVec2::new(33.5, -7.25)] {
            let s = Surface::new(&lines(offset)).unwrap();
            let a = s.anchor(DVec2::new(35.0, 50.5) + offset).unwrap();
            assert!((a - DVec3::new(35.0, 50.0, 1.0)).length() < 1e-9, "{a}");
            assert_eq!(s.anchor(DVec2::new(35.0, 54.0) + offset), None, "beyond the reach");
        }
    }

    #[test]
    fn points_off_every_line_take_their_curves_nearest_anchor() {
        let s = Surface::new(&lines(DVec2::ZERO)).unwrap();
        let pts = [DVec2::new(60.0, 60.0), DVec2::new(60.0, 51.0), DVec2::new(40.0, 50.0), DVec2::new(0.0, 0.0)];
        let a = s.anchors(&pts).unwrap();
        assert_eq!(a[0], a[1]);
        assert_eq!(a[3], a[2]);
        assert!(s.anchors(&[DVec2::new(150.0, 10.0)]).is_none());
        let mut unknown = lines(DVec2::ZERO);
        unknown.rest_units_per_px = 0.0;
        assert!(Surface::new(&unknown).is_none());
    }
}
