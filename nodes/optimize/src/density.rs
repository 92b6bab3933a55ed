//! The density cost D (SPEC 5, paper 3.3, after Grabli et al. 2004).
//!
//! Four buffers, one per orientation theta in {-pi/4, 0, pi/4, pi/2}: each stroke pixel is drawn
//! with opacity `z * max(0, 1 - 2 phi / pi)` (phi: its segment's angle to theta), composited as
//! ink `1 - prod(1 - a c)`; each buffer is blurred with a normalized Gaussian of
//! `sigma = 0.15 alpha + 0.35` px and `T = ReLU(B sigma sqrt(2 pi) / v - 1)`; D is the sum over
//! theta of the mean of T over the frame. A lone line of width v costs nothing.
//!
//! The buffers are kept at `1 / s` of the image resolution, `s = clamp(floor(sigma / 1.4), 1, 8)`
//! (4 at alpha 35): the ink is summed over `s x s` blocks (divided by `s^2`) and blurred with
//! `sigma / s` (at least 1.4 buffer pixels, which a sampled Gaussian represents to 1e-6). All of
//! a line's ink stays in the blocks it crosses, so the integral across a line, and the peak of a
//! lone line, are unchanged; what is quantized is the distance between two lines, to the block
//! size. The blur costs `s^3` times less. The gradient is exact for this discretization. The ReLU's
//! threshold carries a slack of 1e-3 so the rounding of a lone line's peak costs nothing.

use rayon::prelude::*;

use crate::coverage::{Coverage, composite_backward, composite_oriented};

/// The ReLU's threshold: 1, plus a slack that absorbs the discretization ripple of a lone line
/// (whose blurred peak is 1 up to rounding), so that a lone line of width v costs nothing.
const THRESHOLD: f64 = 1.0 + 1e-3;

/// The density cost's fixed geometry: kernel, downsampling, threshold.
#[derive(Clone, Debug)]
pub struct Density {
    /// Downsampling factor.
    pub s: usize,
    width: usize,
    height: usize,
    kernel: Vec<f32>,
    /// `sigma sqrt(2 pi) / v`.
    gain: f64,
    /// `s^2 / (W H)`: a buffer pixel's share of the frame.
    share: f64,
    /// Per covered pixel: its buffer pixel.
    block: Vec<u32>,
}

/// The density blur's standard deviation at scale `alpha`, in image pixels (SPEC 5:
/// `sigma = 0.15 alpha + 0.35`); the objective's working window is sized from it too.
pub fn density_sigma(alpha: f64) -> f64 {
    0.15 * alpha + 0.35
}

/// The Gaussian blur radius in buffer pixels for a standard deviation in buffer pixels.
fn radius(sigma: f64) -> usize {
    (3.0 * sigma).ceil().max(1.0) as usize
}

impl Density {
    /// Sets up D for `cov` at scale `alpha` and stroke-width threshold `v`.
    pub fn new(cov: &Coverage, alpha: f64, v: f64) -> Self {
        let sigma = density_sigma(alpha);
        let s = ((sigma / 1.4).floor() as usize).clamp(1, 8);
        let sigma_s = sigma / s as f64;
        let r = radius(sigma_s);
        let mut kernel: Vec<f32> =
            (0..=2 * r).map(|i| (-(i as f64 - r as f64).powi(2) / (2.0 * sigma_s * sigma_s)).exp() as f32).collect();
        let total: f32 = kernel.iter().sum();
        kernel.iter_mut().for_each(|k| *k /= total);
        let (ww, wh) = (cov.window.width as usize, cov.window.height as usize);
        let (width, height) = (ww.div_ceil(s), wh.div_ceil(s));
        let block = cov
            .pixels
            .iter()
            .map(|&p| {
                let (x, y) = (p as usize % ww, p as usize / ww);
                ((y / s) * width + x / s) as u32
            })
            .collect();
        let frame = f64::from(cov.frame.0) * f64::from(cov.frame.1);
        Self {
            s,
            width,
            height,
            kernel,
            gain: sigma * (2.0 * std::f64::consts::PI).sqrt() / v,
            share: (s * s) as f64 / frame.max(1.0),
            block,
        }
    }

    /// D for stroke priorities `z`, and (when `grad` is given) its derivative per stroke added
    /// into `grad`.
    pub fn evaluate(&self, cov: &Coverage, z: &[f32], mut grad: Option<&mut [f64]>) -> f64 {
        let mut total = 0.0;
        let inv_s2 = 1.0 / (self.s * self.s) as f32;
        let composites = composite_oriented(cov, z);
        for (theta, comp) in composites.iter().enumerate() {
            let opacity = |e: usize| z[cov.stroke[e] as usize] * cov.orient[e][theta];
            let mut ink = vec![0.0f32; self.width * self.height];
            for (k, &b) in self.block.iter().enumerate() {
                ink[b as usize] += (1.0 - comp.value[k]) * inv_s2;
            }
            let blurred = self.blur(&ink);
            let over: Vec<f64> = blurred
                .par_chunks(self.width.max(1))
                .map(|row| row.iter().map(|&b| (f64::from(b) * self.gain - THRESHOLD).max(0.0)).sum::<f64>())
                .collect();
            let sum: f64 = over.iter().sum();
            total += sum * self.share;
            let Some(grad) = grad.as_deref_mut() else { continue };
            if sum == 0.0 {
                continue;
            }
            let dt: Vec<f32> = blurred
                .iter()
                .map(|&b| if f64::from(b) * self.gain > THRESHOLD { (self.gain * self.share) as f32 } else { 0.0 })
                .collect();
            // The blur is symmetric with zero padding: its own adjoint.
            let d_ink = self.blur(&dt);
            let upstream: Vec<f32> = self.block.iter().map(|&b| -d_ink[b as usize] * inv_s2).collect();
            let slope = |e: usize| cov.orient[e][theta];
            composite_backward(cov, comp, opacity, slope, &upstream, grad);
        }
        total
    }

    /// Separable Gaussian blur with zero padding.
    fn blur(&self, input: &[f32]) -> Vec<f32> {
        let (w, h, k) = (self.width, self.height, &self.kernel);
        let r = k.len() / 2;
        let mut horizontal = vec![0.0f32; w * h];
        horizontal.par_chunks_mut(w).zip(input.par_chunks(w)).for_each(|(out, row)| {
            let mut padded = vec![0.0f32; w + 2 * r];
            padded[r..r + w].copy_from_slice(row);
            for (t, &kt) in k.iter().enumerate() {
                for (o, &p) in out.iter_mut().zip(&padded[t..t + w]) {
                    *o += kt * p;
                }
            }
        });
        let mut out = vec![0.0f32; w * h];
        out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            for (t, &kt) in k.iter().enumerate() {
                let sy = y as isize + t as isize - r as isize;
                if sy < 0 || sy >= h as isize {
                    continue;
                }
                let src = &horizontal[sy as usize * w..(sy as usize + 1) * w];
                for (o, &p) in row.iter_mut().zip(src) {
                    *o += kt * p;
                }
            }
        });
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::coverage::StrokePath;
    use crate::testutil::line;

    #[test]
    fn a_lone_line_costs_nothing_and_crowded_lines_do() {
        let lone = Coverage::rasterize_strokes(&[line((20.0, 50.5), (180.0, 50.5))], (200, 100), 1.0, 40, 8);
        let d = Density::new(&lone, 35.0, 1.0);
        assert_eq!(d.evaluate(&lone, &[1.0], None), 0.0);
        let parallel: Vec<StrokePath> =
            (0..6).map(|i| line((20.0, 40.5 + 3.0 * i as f64), (180.0, 40.5 + 3.0 * i as f64))).collect();
        let crowd = Coverage::rasterize_strokes(&parallel, (200, 100), 1.0, 40, 8);
        let d = Density::new(&crowd, 35.0, 1.0);
        assert!(d.evaluate(&crowd, &[1.0; 6], None) > 0.0);
        // Fainter lines are less dense; at the paper's start (z in [0.1, 0.2]) nothing is dense.
        assert!(d.evaluate(&crowd, &[0.5; 6], None) < d.evaluate(&crowd, &[1.0; 6], None));
        assert_eq!(d.evaluate(&crowd, &[0.15; 6], None), 0.0);
    }

    #[test]
    fn gradient_matches_central_differences() {
        let paths: Vec<StrokePath> = vec![
            line((10.0, 30.5), (110.0, 31.5)),
            line((10.0, 33.0), (110.0, 34.0)),
            line((12.0, 36.5), (100.0, 35.0)),
            line((60.5, 5.0), (62.5, 60.0)),
            line((20.0, 20.0), (90.0, 55.0)),
        ];
        for alpha in [5.0, 35.0] {
            let cov = Coverage::rasterize_strokes(&paths, (128, 72), 1.0, 24, 4);
            let d = Density::new(&cov, alpha, 1.0);
            let z = [0.9f32, 0.7, 0.8, 0.6, 0.95];
            let mut grad = vec![0.0; 5];
            let base = d.evaluate(&cov, &z, Some(&mut grad));
            assert!(base > 0.0, "alpha {alpha}: the test needs a dense drawing");
            for s in 0..5 {
                // Small: D has ReLU kinks and R best-path switches within a larger step.
                let h = 1e-4f32;
                let (mut zp, mut zm) = (z, z);
                zp[s] += h;
                zm[s] -= h;
                let fd = (d.evaluate(&cov, &zp, None) - d.evaluate(&cov, &zm, None)) / f64::from(2.0 * h);
                let tol = 2e-2 * fd.abs().max(grad[s].abs()) + 1e-7;
                assert!((fd - grad[s]).abs() < tol, "alpha {alpha} stroke {s}: fd {fd} vs analytic {}", grad[s]);
            }
        }
    }
}
