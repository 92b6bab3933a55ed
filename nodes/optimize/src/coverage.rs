//! Stroke coverage, rasterized once (SPEC 5, "rendering model"), and the compositing of strokes.
//!
//! Every stroke (one curve of the planar map) is an anti-aliased line of `stroke_width` pixels:
//! pixel `p` gets coverage `c(p) = clamp(w / 2 + 1/2 - d, 0, 1)`, `d` the distance from the
//! pixel centre to the curve (round caps and joins), whose integral across the line is `w`. A
//! stroke covers each pixel once however many of its segments pass nearby. Entries are kept
//! pixel-major (all strokes over one pixel together) with the orientation weights of the four
//! density buffers, so every step of the optimization only multiplies through these lists.
//!
//! Compositing is black ink on white: `I(p) = prod_s (1 - a_s c_s(p))` for stroke opacities
//! `a_s`. Its derivative with respect to `a_s` needs the product of the *other* factors, which
//! is kept exactly even when a factor is 0 (an opaque stroke over a fully covered pixel).
//!
//! All work happens inside a [`Window`] of the frame: the strokes' bounding box grown by a
//! margin and aligned to the pyramid of the perceptual metric, outside which every picture is
//! white paper.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

use glam::DVec2;
use rayon::prelude::*;

/// A rectangle of the frame, in image pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Window {
    /// Left column.
    pub x0: u32,
    /// Top row.
    pub y0: u32,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

impl Window {
    /// Pixels in the window.
    pub fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }
}

/// The orientations of the density buffers (SPEC 5, D): -pi/4, 0, pi/4, pi/2.
pub const ORIENTATIONS: [f64; 4] = [-FRAC_PI_4, 0.0, FRAC_PI_4, FRAC_PI_2];

/// The weight `max(0, 1 - 2 phi / pi)` of a segment of direction `angle` in each density
/// buffer, `phi` in [0, pi/2] its undirected angle to the buffer's orientation.
pub fn orientation_weights(angle: f64) -> [f32; 4] {
    ORIENTATIONS.map(|theta| {
        let d = (angle - theta).rem_euclid(PI);
        let phi = d.min(PI - d);
        (1.0 - 2.0 * phi / PI).max(0.0) as f32
    })
}

/// Coverage of every stroke, pixel-major.
#[derive(Clone, Debug)]
pub struct Coverage {
    /// Where the entries live.
    pub window: Window,
    /// Width and height of the whole frame.
    pub frame: (u32, u32),
    /// Number of strokes.
    pub strokes: usize,
    /// Covered pixels (window-relative, row-major index), ascending, distinct.
    pub pixels: Vec<u32>,
    /// Entries of `pixels[k]` are `offsets[k] .. offsets[k + 1]`.
    pub offsets: Vec<u32>,
    /// Per entry: its stroke.
    pub stroke: Vec<u32>,
    /// Per entry: its coverage in (0, 1].
    pub cover: Vec<f32>,
    /// Per entry: its weights in the four density buffers.
    pub orient: Vec<[f32; 4]>,
}

/// One stroke's polyline in image pixels (closed: the last point joins the first).
#[derive(Clone, Debug)]
pub struct StrokePath {
    /// Its points.
    pub points: Vec<DVec2>,
    /// Whether it closes.
    pub closed: bool,
}

/// Per stroke: (pixel of the frame, distance, segment angle) for every pixel it reaches.
fn stroke_pixels(path: &StrokePath, reach: f64, frame: (u32, u32)) -> Vec<(u32, u32, f64, f64)> {
    let n = path.points.len();
    let count = if path.closed && n > 2 { n } else { n.saturating_sub(1) };
    let mut out = Vec::new();
    for k in 0..count {
        let (a, b) = (path.points[k], path.points[(k + 1) % n]);
        if !(a.is_finite() && b.is_finite()) {
            continue;
        }
        let d = b - a;
        let angle = d.y.atan2(d.x);
        let len2 = d.length_squared();
        let lo = a.min(b) - DVec2::splat(reach);
        let hi = a.max(b) + DVec2::splat(reach);
        let x0 = lo.x.floor().max(0.0) as u32;
        let y0 = lo.y.floor().max(0.0) as u32;
        let x1 = (hi.x.ceil().min(f64::from(frame.0))).max(0.0) as u32;
        let y1 = (hi.y.ceil().min(f64::from(frame.1))).max(0.0) as u32;
        for y in y0..y1 {
            for x in x0..x1 {
                let q = DVec2::new(f64::from(x) + 0.5, f64::from(y) + 0.5);
                let t = if len2 > 0.0 { ((q - a).dot(d) / len2).clamp(0.0, 1.0) } else { 0.0 };
                let dist = (a + d * t - q).length();
                if dist < reach {
                    out.push((x, y, dist, angle));
                }
            }
        }
    }
    // Nearest segment per pixel.
    out.sort_by(|p, q| (p.1, p.0).cmp(&(q.1, q.0)).then(p.2.total_cmp(&q.2)));
    out.dedup_by(|later, first| later.0 == first.0 && later.1 == first.1);
    out
}

impl Coverage {
    /// Rasterizes `paths` as strokes `stroke_width` px wide in a `frame`, inside the window of
    /// their bounding box grown by `margin` px with its corner on a multiple of `align` px.
    pub fn rasterize_strokes(
        paths: &[StrokePath],
        frame: (u32, u32),
        stroke_width: f64,
        margin: u32,
        align: u32,
    ) -> Self {
        let half = stroke_width / 2.0 + 0.5;
        let per_stroke: Vec<Vec<(u32, u32, f64, f64)>> =
            paths.par_iter().map(|p| stroke_pixels(p, half, frame)).collect();
        let (mut lo, mut hi) = ((u32::MAX, u32::MAX), (0u32, 0u32));
        for &(x, y, _, _) in per_stroke.iter().flatten() {
            lo = (lo.0.min(x), lo.1.min(y));
            hi = (hi.0.max(x + 1), hi.1.max(y + 1));
        }
        let window = if lo.0 == u32::MAX {
            Window { x0: 0, y0: 0, width: frame.0.clamp(1, 64), height: frame.1.clamp(1, 64) }
        } else {
            let align = align.max(1);
            let x0 = lo.0.saturating_sub(margin) / align * align;
            let y0 = lo.1.saturating_sub(margin) / align * align;
            let x1 = (hi.0 + margin).div_ceil(align).saturating_mul(align).min(frame.0);
            let y1 = (hi.1 + margin).div_ceil(align).saturating_mul(align).min(frame.1);
            Window { x0, y0, width: x1 - x0, height: y1 - y0 }
        };
        let mut entries: Vec<(u32, u32, f32, [f32; 4])> = Vec::new();
        for (s, list) in per_stroke.iter().enumerate() {
            for &(x, y, dist, angle) in list {
                let c = (half - dist).clamp(0.0, 1.0) as f32;
                if c > 1e-4 {
                    let pixel = (y - window.y0) * window.width + (x - window.x0);
                    entries.push((pixel, s as u32, c, orientation_weights(angle)));
                }
            }
        }
        entries.par_sort_unstable_by_key(|e| (e.0, e.1));
        let mut cov = Coverage {
            window,
            frame,
            strokes: paths.len(),
            pixels: Vec::new(),
            offsets: vec![0],
            stroke: Vec::with_capacity(entries.len()),
            cover: Vec::with_capacity(entries.len()),
            orient: Vec::with_capacity(entries.len()),
        };
        for (k, &(pixel, s, c, o)) in entries.iter().enumerate() {
            if cov.pixels.last() != Some(&pixel) {
                if k > 0 {
                    cov.offsets.push(k as u32);
                }
                cov.pixels.push(pixel);
            }
            cov.stroke.push(s);
            cov.cover.push(c);
            cov.orient.push(o);
        }
        if !entries.is_empty() {
            cov.offsets.push(entries.len() as u32);
        }
        cov
    }

    /// Number of entries.
    pub fn entries(&self) -> usize {
        self.stroke.len()
    }

    /// The entries over covered pixel `k`.
    pub fn entries_of(&self, k: usize) -> std::ops::Range<usize> {
        self.offsets[k] as usize..self.offsets[k + 1] as usize
    }
}

/// The composite `I(p)` over the covered pixels, with what its derivative needs.
#[derive(Clone, Debug, Default)]
pub struct Composite {
    /// `I` per covered pixel.
    pub value: Vec<f32>,
    /// Product of the non-zero factors per covered pixel.
    nonzero: Vec<f32>,
    /// Number of zero factors per covered pixel.
    zeros: Vec<u32>,
}

/// Pixels per parallel chunk (fixed, so sums never depend on scheduling).
const CHUNK: usize = 4096;

/// Composites with opacity `opacity(entry)`.
pub fn composite(cov: &Coverage, opacity: impl Fn(usize) -> f32 + Sync) -> Composite {
    let n = cov.pixels.len();
    let mut out = Composite { value: vec![0.0; n], nonzero: vec![0.0; n], zeros: vec![0; n] };
    out.value
        .par_chunks_mut(CHUNK)
        .zip(out.nonzero.par_chunks_mut(CHUNK))
        .zip(out.zeros.par_chunks_mut(CHUNK))
        .enumerate()
        .for_each(|(chunk, ((value, nonzero), zeros))| {
            for i in 0..value.len() {
                let k = chunk * CHUNK + i;
                let (mut prod, mut zero) = (1.0f32, 0u32);
                for e in cov.entries_of(k) {
                    let f = 1.0 - opacity(e) * cov.cover[e];
                    if f <= 0.0 {
                        zero += 1;
                    } else {
                        prod *= f;
                    }
                }
                nonzero[i] = prod;
                zeros[i] = zero;
                value[i] = if zero > 0 { 0.0 } else { prod };
            }
        });
    out
}

/// The four density buffers' composites (opacity `z[stroke] * orient[theta]`) in one pass over
/// the entries; the same values as four calls of [`composite`].
pub fn composite_oriented(cov: &Coverage, z: &[f32]) -> [Composite; 4] {
    let n = cov.pixels.len();
    let mut out: [Composite; 4] =
        std::array::from_fn(|_| Composite { value: vec![0.0; n], nonzero: vec![0.0; n], zeros: vec![0; n] });
    let chunks: Vec<Vec<[(f32, u32); 4]>> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|chunk| {
            (chunk * CHUNK..((chunk + 1) * CHUNK).min(n))
                .map(|k| {
                    let mut acc = [(1.0f32, 0u32); 4];
                    for e in cov.entries_of(k) {
                        let (a, c, o) = (z[cov.stroke[e] as usize], cov.cover[e], &cov.orient[e]);
                        for t in 0..4 {
                            let f = 1.0 - a * o[t] * c;
                            if f <= 0.0 {
                                acc[t].1 += 1;
                            } else {
                                acc[t].0 *= f;
                            }
                        }
                    }
                    acc
                })
                .collect()
        })
        .collect();
    for (k, acc) in chunks.into_iter().flatten().enumerate() {
        for t in 0..4 {
            let (prod, zeros) = acc[t];
            out[t].nonzero[k] = prod;
            out[t].zeros[k] = zeros;
            out[t].value[k] = if zeros > 0 { 0.0 } else { prod };
        }
    }
    out
}

/// Accumulates into `grad[stroke]` the derivative of a loss whose derivative with respect to
/// `I` at covered pixel `k` is `upstream[k]`, through opacities `a_e = opacity(e)` whose
/// derivative with respect to the stroke's priority is `slope(e)`.
pub fn composite_backward(
    cov: &Coverage,
    comp: &Composite,
    opacity: impl Fn(usize) -> f32 + Sync,
    slope: impl Fn(usize) -> f32 + Sync,
    upstream: &[f32],
    grad: &mut [f64],
) {
    let n = cov.pixels.len();
    let partials: Vec<Vec<(u32, f64)>> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|chunk| {
            let mut local = Vec::new();
            for k in chunk * CHUNK..((chunk + 1) * CHUNK).min(n) {
                let g = upstream[k];
                if g == 0.0 {
                    continue;
                }
                for e in cov.entries_of(k) {
                    let c = cov.cover[e];
                    let f = 1.0 - opacity(e) * c;
                    let others = match comp.zeros[k] {
                        0 => comp.nonzero[k] / f,
                        1 if f <= 0.0 => comp.nonzero[k],
                        _ => 0.0,
                    };
                    let d = -f64::from(c) * f64::from(others) * f64::from(slope(e)) * f64::from(g);
                    if d != 0.0 {
                        local.push((cov.stroke[e], d));
                    }
                }
            }
            local
        })
        .collect();
    for (s, d) in partials.into_iter().flatten() {
        grad[s as usize] += d;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::line;

    #[test]
    fn a_line_covers_its_width_across() {
        for width in [1.0f32, 2.0] {
            let cov =
                Coverage::rasterize_strokes(&[line((10.0, 20.3), (90.0, 20.3))], (128, 64), f64::from(width), 8, 8);
            // Column x = 50: coverage summed over y is the stroke width.
            let x = 50 - cov.window.x0;
            let sum: f32 = (0..cov.pixels.len())
                .filter(|&k| cov.pixels[k] % cov.window.width == x)
                .flat_map(|k| cov.entries_of(k))
                .map(|e| cov.cover[e])
                .sum();
            assert!((sum - width).abs() < 1e-5, "{sum}");
        }
    }

    #[test]
    fn orientation_weights_follow_the_tent() {
        assert_eq!(orientation_weights(0.0), [0.5, 1.0, 0.5, 0.0]);
        let w = orientation_weights(FRAC_PI_2);
        assert!((w[3] - 1.0).abs() < 1e-6 && w[1].abs() < 1e-6);
        // Direction does not matter.
        let (a, b) = (orientation_weights(0.3), orientation_weights(0.3 + PI));
        for k in 0..4 {
            assert!((a[k] - b[k]).abs() < 1e-6);
        }
        for angle in [0.1, 0.7, 1.3, 2.9] {
            let s: f32 = orientation_weights(angle).iter().sum();
            assert!((s - 2.0).abs() < 1e-5, "{angle}: {s}");
        }
    }

    #[test]
    fn a_stroke_covers_a_pixel_once_and_the_window_is_aligned() {
        // A polyline bending back over itself still covers each pixel once.
        let p = StrokePath {
            points: vec![DVec2::new(40.0, 40.5), DVec2::new(60.0, 40.5), DVec2::new(40.0, 40.6)],
            closed: false,
        };
        let cov = Coverage::rasterize_strokes(&[p], (200, 100), 1.0, 16, 32);
        for k in 0..cov.pixels.len() {
            assert_eq!(cov.entries_of(k).len(), 1);
        }
        assert_eq!(cov.window.x0 % 32, 0);
        assert_eq!(cov.window.y0 % 32, 0);
        assert!(cov.window.x0 + cov.window.width <= 200 && cov.window.y0 + cov.window.height <= 100);
    }

    #[test]
    fn the_oriented_composites_are_four_composites() {
        let paths = [line((5.0, 5.5), (30.0, 5.5)), line((10.5, 0.0), (10.5, 20.0)), line((5.0, 5.0), (30.0, 16.0))];
        let cov = Coverage::rasterize_strokes(&paths, (40, 24), 1.0, 2, 1);
        let z = [0.3f32, 1.0, 0.7];
        let four = composite_oriented(&cov, &z);
        for t in 0..4 {
            let one = composite(&cov, |e| z[cov.stroke[e] as usize] * cov.orient[e][t]);
            assert_eq!(one.value, four[t].value);
            assert_eq!(one.nonzero, four[t].nonzero);
            assert_eq!(one.zeros, four[t].zeros);
        }
    }

    #[test]
    fn composite_gradient_matches_finite_differences_with_opaque_strokes() {
        let paths = [line((5.0, 5.5), (30.0, 5.5)), line((10.5, 0.0), (10.5, 20.0)), line((5.0, 5.5), (30.0, 6.0))];
        let cov = Coverage::rasterize_strokes(&paths, (40, 24), 1.0, 2, 1);
        let upstream: Vec<f32> = (0..cov.pixels.len()).map(|k| ((k * 37 % 11) as f32 - 5.0) / 7.0).collect();
        for z in [[0.3f32, 0.6, 0.2], [1.0, 1.0, 0.5], [1.0, 0.0, 1.0]] {
            let loss = |z: &[f32]| -> f64 {
                let c = composite(&cov, |e| z[cov.stroke[e] as usize]);
                c.value.iter().zip(&upstream).map(|(v, u)| f64::from(*v) * f64::from(*u)).sum()
            };
            let comp = composite(&cov, |e| z[cov.stroke[e] as usize]);
            let mut grad = vec![0.0; 3];
            composite_backward(&cov, &comp, |e| z[cov.stroke[e] as usize], |_| 1.0, &upstream, &mut grad);
            for s in 0..3 {
                // One-sided at the ends of [0, 1]; the loss is multilinear in z, so exact.
                let h = 0.25f32;
                let (lo, hi) = ((z[s] - h).max(0.0), (z[s] + h).min(1.0));
                let (mut zl, mut zh) = (z, z);
                zl[s] = lo;
                zh[s] = hi;
                let fd = (loss(&zh) - loss(&zl)) / f64::from(hi - lo);
                assert!((fd - grad[s]).abs() < 1e-4 * (1.0 + fd.abs()), "z {z:?} stroke {s}: fd {fd} vs {}", grad[s]);
            }
        }
    }
}
