//! Curve geometry under stylization: every curve of the map resampled once, then displaced by the
//! geometric modifiers (smoothing, wobble). Strokes and region fills both read these displaced
//! curves, which is what keeps fills and lines consistent (SPEC 7, paper figure 7e).
//!
//! Displacement never separates what the map joins: a curve's ends (junctions, frame points) are
//! pinned by smoothing, and wobble is a function of position only, so every curve meeting at a
//! junction moves it to the same place. Points on the frame do not move.

use glam::DVec2;
use regionink_core::PlanarMap;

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
    (0..n)
        .map(|i| {
            let p = pts[i];
            let f = field.at(p) * amplitude;
            let across = normal[i] * f.dot(normal[i]);
            let full = if line.closed {
                0.0
            } else {
                let s = along[i].min(total - along[i]).max(0.0);
                let t = (1.0 - s / blend_length).clamp(0.0, 1.0);
                t * t * (3.0 - 2.0 * t)
            };
            let frame_distance = p.x.min(p.y).min(frame.0 - p.x).min(frame.1 - p.y).max(0.0);
            let keep = (frame_distance / margin).clamp(0.0, 1.0);
            p + (across + (f - across) * full) * keep
        })
        .collect()
}

/// Appends `points` (walked backwards when `reversed`) to a chain of polylines, without
/// repeating the point where they join.
pub fn append_joined(out: &mut Vec<DVec2>, points: &[DVec2], reversed: bool) {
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
