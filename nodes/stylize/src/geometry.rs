//! Curve geometry under stylization: every curve of the map resampled once, then displaced by the
//! geometric modifiers (smoothing, wobble). Strokes and region fills both read these displaced
//! curves, which is what keeps fills and lines consistent (SPEC 7, paper figure 7e).
//!
//! Displacement never separates what the map joins: a curve's ends (junctions, frame points) are
//! pinned by smoothing, and wobble is a function of position only (on the screen, or through the
//! surface point under the undisplaced position: [`NoiseAt`]), so every curve meeting at a
//! junction moves it to the same place. Points on the frame do not move.

use glam::{DVec2, DVec3};
use regionink_core::PlanarMap;

use crate::surface::Surface;

/// A curve's polyline (the last point not repeated when closed).
#[derive(Clone, Debug, PartialEq)]
pub struct CurveLine {
    /// Points in pixels.
    pub points: Vec<DVec2>,
    /// The last point joins the first.
    pub closed: bool,
}

/// Points of `points` resampled at (about) `spacing` along its length, ends kept (`spacing` 0:
/// unchanged).
pub fn resample(points: &[DVec2], closed: bool, spacing: f64) -> Vec<DVec2> {
    if spacing <= 0.0 {
        return points.to_vec();
    }
    let mut ring: Vec<DVec2> = points.to_vec();
    if closed && let Some(&first) = points.first() {
        ring.push(first);
    }
    let lengths: Vec<f64> = ring.windows(2).map(|w| w[0].distance(w[1])).collect();
    let total: f64 = lengths.iter().sum();
    if ring.len() < 2 || total <= 0.0 {
        return points.to_vec();
    }
    let pieces = ((total / spacing).round() as usize).max(if closed { 3 } else { 1 });
    let step = total / pieces as f64;
    let mut out = Vec::with_capacity(pieces + 1);
    out.push(ring[0]);
    let (mut seg, mut walked) = (0usize, 0.0f64);
    for k in 1..pieces {
        let at = k as f64 * step;
        while seg + 1 < lengths.len() && walked + lengths[seg] < at {
            walked += lengths[seg];
            seg += 1;
        }
        let t = if lengths[seg] > 0.0 { ((at - walked) / lengths[seg]).clamp(0.0, 1.0) } else { 0.0 };
        out.push(ring[seg].lerp(ring[seg + 1], t));
    }
    if !closed {
        out.push(*ring.last().expect("two points"));
    }
    out
}

/// Gaussian smoothing along the curve with standard deviation `radius` (px), for samples
/// `spacing` apart. Open curves keep their ends: the curve is continued by its point reflection
/// through each end, which also leaves straight lines straight. Closed curves wrap.
pub fn smooth(points: &[DVec2], closed: bool, radius: f64, spacing: f64) -> Vec<DVec2> {
    let n = points.len();
    let sigma = radius / spacing.max(1e-9);
    if n < 3 || sigma < 0.25 {
        return points.to_vec();
    }
    let last = n as isize - 1;
    // An open curve is reflected once through each end: the kernel never reaches past that.
    let reach = if closed { (3.0 * sigma).ceil() as isize } else { ((3.0 * sigma).ceil() as isize).min(last) };
    let weights: Vec<f64> = (-reach..=reach).map(|k| (-(k * k) as f64 / (2.0 * sigma * sigma)).exp()).collect();
    let total: f64 = weights.iter().sum();
    let at = |i: isize| -> DVec2 {
        if closed {
            points[i.rem_euclid(n as isize) as usize]
        } else if i < 0 {
            points[0] * 2.0 - points[(-i) as usize]
        } else if i > last {
            points[last as usize] * 2.0 - points[(2 * last - i) as usize]
        } else {
            points[i as usize]
        }
    };
    let mut out: Vec<DVec2> = (0..n as isize)
        .map(|i| {
            let mut s = DVec2::ZERO;
            for (k, &w) in (-reach..=reach).zip(&weights) {
                s += at(i + k) * w;
            }
            s / total
        })
        .collect();
    if !closed {
        out[0] = points[0];
        out[n - 1] = points[n - 1];
    }
    out
}

/// A smooth, seeded 2-D displacement field: value noise on a lattice `wavelength` px apart,
/// quintic interpolation, each component in [-1, 1].
#[derive(Clone, Copy, Debug)]
pub struct NoiseField {
    seed: u64,
    wavelength: f64,
}

fn hash(seed: u64, x: i64, y: i64, c: u64) -> f64 {
    let mut z = seed
        ^ (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ c.wrapping_mul(0x1656_67B1_9E37_79F9);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

impl NoiseField {
    /// The field of `seed` with features `wavelength` px across.
    pub fn new(seed: u64, wavelength: f64) -> Self {
        Self { seed, wavelength: wavelength.max(1e-3) }
    }

    /// The displacement direction at `p` (each component in [-1, 1]).
    pub fn at(&self, p: DVec2) -> DVec2 {
        let q = p / self.wavelength;
        let (fx, fy) = (q.x.floor(), q.y.floor());
        let (tx, ty) = (q.x - fx, q.y - fy);
        let fade = |t: f64| t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
        let (u, v) = (fade(tx), fade(ty));
        let (ix, iy) = (fx as i64, fy as i64);
        let component = |c: u64| {
            let a = hash(self.seed, ix, iy, c);
            let b = hash(self.seed, ix + 1, iy, c);
            let d = hash(self.seed, ix, iy + 1, c);
            let e = hash(self.seed, ix + 1, iy + 1, c);
            let top = a + (b - a) * u;
            let bottom = d + (e - d) * u;
            top + (bottom - top) * v
        };
        DVec2::new(component(0), component(1))
    }

    /// The displacement direction at `q`, a point in 3D given in cells of the field (a surface
    /// point over the field's wavelength in surface units): the same smooth value noise one
    /// dimension up, each component in [-1, 1].
    pub fn at3(&self, q: DVec3) -> DVec2 {
        let f = q.floor();
        let t = q - f;
        let fade = |t: f64| t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
        let (u, v, w) = (fade(t.x), fade(t.y), fade(t.z));
        let (ix, iy, iz) = (f.x as i64, f.y as i64, f.z as i64);
        let component = |c: u64| {
            let h = |dx: i64, dy: i64, dz: i64| {
                hash(self.seed, ix + dx, iy + dy, c ^ ((iz + dz) as u64).wrapping_mul(0x2545_F491_4F6C_DD1D))
            };
            let plane = |dz: i64| {
                let top = h(0, 0, dz) + (h(1, 0, dz) - h(0, 0, dz)) * u;
                let bottom = h(0, 1, dz) + (h(1, 1, dz) - h(0, 1, dz)) * u;
                top + (bottom - top) * v
            };
            let (near, far) = (plane(0), plane(1));
            near + (far - near) * w
        };
        DVec2::new(component(0), component(1))
    }
}

/// Where a curve's points read a noise field: at their screen positions, or at their anchors on
/// the rest-pose surface ([`crate::surface`]), one per point.
#[derive(Clone, Copy)]
pub enum NoiseAt<'a> {
    /// At the screen position.
    Screen,
    /// At the anchors (one per point of the curve).
    Surface { anchors: &'a [DVec3], surface: &'a Surface },
}

impl NoiseAt<'_> {
    /// The field at point `i` (at `p` on the screen).
    pub fn field(&self, field: &NoiseField, i: usize, p: DVec2) -> DVec2 {
        match self {
            Self::Screen => field.at(p),
            Self::Surface { anchors, surface } => field.at3(surface.cells(anchors[i], field.wavelength)),
        }
    }
}

/// Unit normals (left of the walking direction) of a polyline, averaged at interior points.
pub fn normals(points: &[DVec2], closed: bool) -> Vec<DVec2> {
    let n = points.len();
    (0..n)
        .map(|i| {
            let prev = if i > 0 {
                Some(points[i - 1])
            } else if closed {
                Some(points[n - 1])
            } else {
                None
            };
            let next = if i + 1 < n {
                Some(points[i + 1])
            } else if closed {
                Some(points[0])
            } else {
                None
            };
            let d = match (prev, next) {
                (Some(a), Some(b)) => b - a,
                (None, Some(b)) => b - points[i],
                (Some(a), None) => points[i] - a,
                (None, None) => DVec2::X,
            };
            let d = d.normalize_or_zero();
            DVec2::new(-d.y, d.x)
        })
        .collect()
}

/// Wobble: each point moves by `amplitude` times the field, along the curve's normal; near an
/// open curve's ends the move turns into the field's full vector (so curves meeting at a junction
/// move it together), and it fades to nothing at the frame.
pub fn wobble(line: &CurveLine, field: &NoiseField, amplitude: f64, frame: (f64, f64)) -> Vec<DVec2> {
    wobble_at(line, field, NoiseAt::Screen, amplitude, frame)
}

/// [`wobble`] reading the field where `at` says. On the surface, the field's value near an open
/// curve's end blends into the end's own value too: a junction's anchor is the same for every
/// curve that meets there (its lines may lie at different depths), so they move it together.
pub fn wobble_at(line: &CurveLine, field: &NoiseField, at: NoiseAt, amplitude: f64, frame: (f64, f64)) -> Vec<DVec2> {
    let pts = &line.points;
    let n = pts.len();
    if n == 0 || amplitude == 0.0 {
        return pts.clone();
    }
    let normal = normals(pts, line.closed);
    // Arc length from the nearer end, for the blend into the full vector.
    let mut along = vec![0.0f64; n];
    for i in 1..n {
        along[i] = along[i - 1] + pts[i].distance(pts[i - 1]);
    }
    let total = along[n - 1];
    let blend_length = (field.wavelength * 0.5).max(1e-6);
    let margin = (field.wavelength * 0.5).max(1e-6);
    let values = match at {
        NoiseAt::Screen => pts.iter().enumerate().map(|(i, &p)| at.field(field, i, p)).collect(),
        NoiseAt::Surface { .. } => surface_noise(line, field, at, &along, blend_length),
    };
    (0..n)
        .map(|i| {
            let p = pts[i];
            let full = if line.closed {
                0.0
            } else {
                let s = along[i].min(total - along[i]).max(0.0);
                let t = (1.0 - s / blend_length).clamp(0.0, 1.0);
                t * t * (3.0 - 2.0 * t)
            };
            let f = values[i] * amplitude;
            let across = normal[i] * f.dot(normal[i]);
            let frame_distance = p.x.min(p.y).min(frame.0 - p.x).min(frame.1 - p.y).max(0.0);
            let keep = (frame_distance / margin).clamp(0.0, 1.0);
            p + (across + (f - across) * full) * keep
        })
        .collect()
}

/// The field along a curve read on the surface. An open curve's end may be anchored on another
/// line than the rest of it (a T-junction: the line it ends on lies at another depth), so the
/// value the curve carries up to its end is that of its next-to-end point, and the difference to
/// the end's own value is blended in over the last `blend_length` px (never reaching the other
/// end): continuous along the curve, the end's own value at the end.
fn surface_noise(line: &CurveLine, field: &NoiseField, at: NoiseAt, along: &[f64], blend_length: f64) -> Vec<DVec2> {
    let pts = &line.points;
    let n = pts.len();
    let mut values: Vec<DVec2> = (0..n).map(|i| at.field(field, i, pts[i])).collect();
    if line.closed || n < 3 {
        return values;
    }
    let (first, last) = (values[0], values[n - 1]);
    let (start_jump, end_jump) = (first - values[1], last - values[n - 2]);
    values[0] = values[1];
    values[n - 1] = values[n - 2];
    let total = along[n - 1];
    let reach = blend_length.min(total).max(1e-9);
    let weight = |s: f64| {
        let t = (1.0 - s / reach).clamp(0.0, 1.0);
        t * t * (3.0 - 2.0 * t)
    };
    for i in 0..n {
        values[i] += start_jump * weight(along[i]) + end_jump * weight(total - along[i]);
    }
    values[0] = first;
    values[n - 1] = last;
    values
}

/// Appends `points` (walked backwards when `reversed`) to a chain of polylines, without
/// repeating the point where they join.
pub fn append_joined<T: Copy>(out: &mut Vec<T>, points: &[T], reversed: bool) {
    let skip = usize::from(!out.is_empty());
    if reversed {
        out.extend(points.iter().rev().skip(skip));
    } else {
        out.extend(points.iter().skip(skip));
    }
}

/// Every curve of `map` as a resampled polyline.
pub fn curve_lines(map: &PlanarMap, spacing: f64) -> Vec<CurveLine> {
    map.curves
        .iter()
        .map(|c| CurveLine { points: resample(&map.curve_points(c), c.closed, spacing), closed: c.closed })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Lines for curves: each polyline's points on screen (shifted by `shift`), its rest-pose
    /// points where they were unshifted, at `depth` (z of the rest point).
    fn surface_lines(polylines: &[(&[DVec2], f32)], shift: DVec2) -> regionink_core::Lines {
        use regionink_core::{LineKind, LineVertex, MeshEdge, Polyline};
        let polylines = polylines
            .iter()
            .map(|(pts, depth)| Polyline {
                kind: LineKind::Contour,
                object: 0,
                closed: false,
                vertices: pts
                    .iter()
                    .map(|p| LineVertex {
                        pos: *p + shift,
                        point: glam::Vec3::ZERO,
                        depth: 0.5,
                        edge: MeshEdge { a: 0, b: 1 },
                        object: 0,
                        rest: glam::Vec3::new(p.x as f32 * 0.01, p.y as f32 * 0.01, *depth),
                    })
                    .collect::<Vec<_>>(),
            })
            .collect();
        regionink_core::Lines { width: 400, height: 300, polylines, rest_units_per_px: 0.01, ..Default::default() }
    }

    /// No shower door: a drawing that moves on screen (a camera pan) takes its surface-space
    /// wobble with it, point for point; screen-space wobble stays where it was and changes the
    /// shape of the moved line.
    #[test]
    fn surface_wobble_moves_with_the_surface_and_screen_wobble_does_not() {
        let field = NoiseField::new(5, 30.0);
        let raw = [DVec2::new(80.0, 150.0), DVec2::new(200.0, 120.0), DVec2::new(320.0, 160.0)];
        let frame = (400.0, 300.0);
        let mut moved_screen = 0.0f64;
        for shift in [DVec2::new(17.25, -9.5), DVec2::new(-31.0, 22.75)] {
            let wobbled = |shift: DVec2, surface_space: bool| {
                let line = CurveLine { points: resample(&raw.map(|p| p + shift), false, 1.5), closed: false };
                let surface = crate::surface::Surface::new(&surface_lines(&[(&raw, 1.0)], shift)).unwrap();
                let anchors = surface.anchors(&line.points).unwrap();
                let at = if surface_space {
                    NoiseAt::Surface { anchors: &anchors, surface: &surface }
                } else {
                    NoiseAt::Screen
                };
                wobble_at(&line, &field, at, 4.0, frame)
            };
            let (still, moved) = (wobbled(DVec2::ZERO, true), wobbled(shift, true));
            assert_eq!(still.len(), moved.len());
            for (a, b) in still.iter().zip(&moved) {
                assert!((*a + shift).distance(*b) < 1e-6, "{a} + {shift} vs {b}");
            }
            let (still, moved) = (wobbled(DVec2::ZERO, false), wobbled(shift, false));
            for (a, b) in still.iter().zip(&moved) {
                moved_screen = moved_screen.max((*a + shift).distance(*b));
            }
        }
        assert!(moved_screen > 1.0, "screen-space wobble changes with the pan: {moved_screen}");
    }

    /// A T-junction: a line at one depth ends on a line at another (their rest points differ
    /// there); both curves that meet at the junction move it to the same place.
    #[test]
    fn surface_wobble_moves_a_junction_between_lines_at_different_depths_together() {
        let field = NoiseField::new(9, 25.0);
        let junction = DVec2::new(200.0, 150.0);
        let across = [DVec2::new(100.0, 150.0), junction, DVec2::new(300.0, 150.0)];
        let ending = [DVec2::new(200.0, 60.0), junction];
        let surface =
            crate::surface::Surface::new(&surface_lines(&[(&across, 0.0), (&ending, 3.0)], DVec2::ZERO)).unwrap();
        let wobbled = |pts: &[DVec2]| {
            let line = CurveLine { points: resample(pts, false, 1.5), closed: false };
            let anchors = surface.anchors(&line.points).unwrap();
            wobble_at(&line, &field, NoiseAt::Surface { anchors: &anchors, surface: &surface }, 4.0, (400.0, 300.0))
        };
        let (left, right, down) = (wobbled(&across[..2]), wobbled(&across[1..]), wobbled(&ending));
        let j = *left.last().unwrap();
        assert!(j.distance(junction) > 0.0, "the junction moves");
        assert_eq!(Some(&j), right.first());
        assert_eq!(Some(&j), down.last());
        // Along the ending line, no jump where the junction's anchor takes over.
        for w in down.windows(2) {
            assert!(w[0].distance(w[1]) < 1.5 + 2.0, "{} -> {}", w[0], w[1]);
        }
    }

    #[test]
    fn resampling_keeps_the_ends_and_evens_the_spacing() {
        let pts = [DVec2::new(0.0, 0.0), DVec2::new(10.0, 0.0), DVec2::new(10.0, 3.0)];
        let out = resample(&pts, false, 1.0);
        assert_eq!(out.first(), pts.first());
        assert_eq!(out.last(), pts.last());
        assert_eq!(out.len(), 14);
        for w in out.windows(2) {
            assert!(w[0].distance(w[1]) <= 1.0 + 1e-9);
        }
        let ring =
            resample(&[DVec2::ZERO, DVec2::new(4.0, 0.0), DVec2::new(4.0, 4.0), DVec2::new(0.0, 4.0)], true, 1.0);
        assert_eq!(ring.len(), 16);
    }

    #[test]
    fn smoothing_pins_the_ends_keeps_lines_straight_and_rounds_corners() {
        let line: Vec<DVec2> = (0..20).map(|i| DVec2::new(i as f64, 0.5 * i as f64)).collect();
        let out = smooth(&line, false, 3.0, 1.0);
        for (a, b) in line.iter().zip(&out) {
            assert!(a.distance(*b) < 1e-9, "{a} vs {b}");
        }
        let corner: Vec<DVec2> = (0..=20)
            .map(|i| if i <= 10 { DVec2::new(i as f64, 0.0) } else { DVec2::new(10.0, (i - 10) as f64) })
            .collect();
        let out = smooth(&corner, false, 2.0, 1.0);
        assert_eq!(out[0], corner[0]);
        assert_eq!(out[20], corner[20]);
        assert!(out[10].distance(corner[10]) > 0.5, "the corner is cut");
    }

    #[test]
    fn wobble_moves_a_shared_end_identically_and_leaves_the_frame_alone() {
        let field = NoiseField::new(7, 20.0);
        let junction = DVec2::new(50.0, 40.0);
        let a = CurveLine { points: resample(&[DVec2::new(10.0, 40.0), junction], false, 1.0), closed: false };
        let b = CurveLine { points: resample(&[junction, DVec2::new(50.0, 80.0)], false, 1.0), closed: false };
        let (wa, wb) = (wobble(&a, &field, 3.0, (100.0, 100.0)), wobble(&b, &field, 3.0, (100.0, 100.0)));
        assert_eq!(wa.last(), wb.first());
        assert!(wa.last().unwrap().distance(junction) > 0.0);
        let edge =
            CurveLine { points: resample(&[DVec2::new(0.0, 30.0), DVec2::new(30.0, 30.0)], false, 1.0), closed: false };
        assert_eq!(wobble(&edge, &field, 3.0, (100.0, 100.0))[0], DVec2::new(0.0, 30.0));
        let moved = wa.iter().zip(&a.points).map(|(p, q)| p.distance(*q)).fold(0.0, f64::max);
        assert!(moved > 0.3 && moved <= 3.0 * 2f64.sqrt() + 1e-9, "{moved}");
    }
}
