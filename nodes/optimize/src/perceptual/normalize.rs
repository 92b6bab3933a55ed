//! One pyramid level's divisive normalization: `band / (sigma + conv2(|band|, F2, 'same'))` with the constants
//! of `NLP_dist.m`, the difference to the reference's normalized band and its pointwise gradient, fused in one
//! pass over a row away from the borders.

use std::ops::Range;

use rayon::prelude::*;

use super::nlpd::LEVELS;
use super::planes::TASK_PIXELS;
use super::taps::{MAX_TAPS, RowTaps, weighted_sum_map};

/// The normalization constants `sigma_b` of `NLP_dist.m`.
pub(super) const SIGMAS: [f32; LEVELS] = [0.0248, 0.0185, 0.0179, 0.0191, 0.0220, 0.2782];

/// The non-zero entries (row, column, weight), 0-based, of each level's 5x5 normalization filter `F2`.
pub(super) const DN_FILTERS: [&[(usize, usize, f32)]; LEVELS] = [
    &[(1, 2, 0.1011), (2, 1, 0.1493), (2, 3, 0.1460), (2, 4, 0.0072), (3, 2, 0.1015)],
    &[(1, 2, 0.0757), (2, 1, 0.1986), (2, 3, 0.1846), (3, 2, 0.0837)],
    &[(1, 2, 0.0477), (2, 1, 0.2138), (2, 3, 0.2243), (3, 2, 0.0467)],
    &[(2, 1, 0.2503), (2, 3, 0.2616)],
    &[(2, 1, 0.2598), (2, 3, 0.2552)],
    &[(2, 1, 0.2215), (2, 3, 0.0717)],
];

const _: () = {
    let mut l = 0;
    while l < LEVELS {
        assert!(DN_FILTERS[l].len() <= MAX_TAPS);
        l += 1;
    }
};

/// One pyramid level: its size, its normalization and the reference's normalized band.
pub(super) struct Level {
    pub(super) width: usize,
    pub(super) height: usize,
    pub(super) sigma: f32,
    /// `A(y, x) = sum weight * |band(y + dy, x + dx)|`: `conv2(|band|, F2, 'same')` as (dy, dx, weight).
    kernel: Vec<(isize, isize, f32)>,
    /// The adjoint of `kernel`: the same weights at the opposite offsets.
    pub(super) kernel_t: Vec<(isize, isize, f32)>,
    /// How many rows up or down `kernel` reaches.
    pub(super) reach: usize,
    /// How many columns left or right `kernel` reaches.
    pub(super) reach_x: usize,
    /// The count the level's squared differences are averaged over.
    pub(super) count: f64,
    /// The reference's normalized band.
    pub(super) reference: Vec<f32>,
}

impl Level {
    /// Level `l` (0-based) of `width x height` pixels, the mean of its squared differences taken over
    /// `frame_pixels / 4^l`; its reference band is set later.
    pub(super) fn new(l: usize, width: usize, height: usize, frame_pixels: f64) -> Self {
        let kernel: Vec<(isize, isize, f32)> =
            DN_FILTERS[l].iter().map(|&(r, c, v)| (2 - r as isize, 2 - c as isize, v)).collect();
        let kernel_t = kernel.iter().map(|&(dy, dx, v)| (-dy, -dx, v)).collect();
        let reach = kernel.iter().map(|&(dy, _, _)| dy.unsigned_abs()).max().unwrap_or(0);
        let reach_x = kernel.iter().map(|&(_, dx, _)| dx.unsigned_abs()).max().unwrap_or(0);
        let count = frame_pixels / 4f64.powi(l as i32);
        Self { width, height, sigma: SIGMAS[l], kernel, kernel_t, reach, reach_x, count, reference: Vec::new() }
    }

    /// The whole `band` (this level's size) normalized.
    pub(super) fn normalized_band(&self, band: &[f32]) -> Vec<f32> {
        let (w, rows) = (self.width, (TASK_PIXELS / self.width).max(1));
        let mut target = vec![0.0f32; self.pixels()];
        target.par_chunks_mut(rows * w).enumerate().for_each(|(c, chunk)| {
            let mut den = vec![0.0f32; w];
            for (r, o) in chunk.chunks_exact_mut(w).enumerate() {
                let y = c * rows + r;
                self.denominator(band, self.height, y, 0..w, &mut den);
                for ((o, &b), &n) in o.iter_mut().zip(&band[y * w..][..w]).zip(den.iter()) {
                    *o = normalized(b, n).0;
                }
            }
        });
        target
    }

    pub(super) fn pixels(&self) -> usize {
        self.width * self.height
    }

    /// `sigma + conv2(|band|, F2, 'same')` along row `y` of `band` (`rows` rows, outside which it is 0), on the
    /// columns `cols`.
    fn denominator(&self, band: &[f32], rows: usize, y: usize, cols: Range<usize>, out: &mut [f32]) {
        let sigma = self.sigma;
        shifted_sum::<true>(&self.kernel, band, self.width, rows, y, &[cols], None, out, |a, _, _| a + sigma);
    }

    /// Row `y` of `band` (`rows` rows, 0 outside) normalized on the columns `cols`, its denominator as
    /// `denominator` computes it (in the same pass away from the borders): `d = v - r` (`(v, inv) =
    /// normalized(band, den)`), and with `GRAD` `q = 2 d inv` and `g = -q v`, into the whole rows `d`, `q`, `g`
    /// (`q` and `g` unused without `GRAD`); `den` is a whole row of scratch.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn normalize<const GRAD: bool>(
        &self,
        band: &[f32],
        rows: usize,
        y: usize,
        spans: &[Range<usize>],
        rrow: &[f32],
        d: &mut [f32],
        q: &mut [f32],
        g: &mut [f32],
        den: &mut [f32],
    ) {
        let w = self.width;
        let brow = &band[y * w..][..w];
        let mut taps: [(&[f32], isize, f32); MAX_TAPS] = [(&[], 0, 0.0); MAX_TAPS];
        let mut len = 0;
        for &(dy, dx, weight) in self.kernel.iter().take(MAX_TAPS) {
            if (0..rows as isize).contains(&(y as isize + dy)) {
                taps[len] = (&band[(y as isize + dy) as usize * w..][..w], dx, weight);
                len += 1;
            }
        }
        let taps = &taps[..len];
        let reach_left = taps.iter().map(|t| -t.1).max().unwrap_or(0).max(0) as usize;
        let reach_right = taps.iter().map(|t| t.1).max().unwrap_or(0).max(0) as usize;
        let (x0, x1) = (reach_left.min(w), w.saturating_sub(reach_right).max(reach_left.min(w)));
        let (q, g) = if GRAD { (q, g) } else { (&mut [][..], &mut [][..]) };
        fn pick<const GRAD: bool>(v: &mut [f32], r: Range<usize>) -> &mut [f32] {
            if GRAD { &mut v[r] } else { &mut v[..0] }
        }
        // Along the borders, and wherever the taps are too many for the fused pass: the denominator first.
        let apart = |r: Range<usize>, den: &mut [f32], d: &mut [f32], q: &mut [f32], g: &mut [f32]| {
            if r.is_empty() {
                return;
            }
            self.denominator(band, rows, y, r.clone(), den);
            let den = &den[r.clone()];
            let (b, rr) = (&brow[r.clone()], &rrow[r.clone()]);
            pointwise::<GRAD>(|x| den[x], b, rr, &mut d[r.clone()], pick::<GRAD>(q, r.clone()), pick::<GRAD>(g, r));
        };
        let sigma = self.sigma;
        for span in spans {
            let (a, b) = (span.start, span.end.min(w));
            let (ia, ib) = (a.max(x0), b.min(x1));
            if ia >= ib || len == 0 || len > 5 {
                apart(a..b, den, d, q, g);
                continue;
            }
            apart(a..ia, den, d, q, g);
            apart(ib..b, den, d, q, g);
            let mut inner = RowTaps::new();
            for &(row, dx, weight) in taps {
                inner.push(&row[(ia as isize + dx) as usize..(ib as isize + dx) as usize], weight);
            }
            let inner = inner.as_slice();
            let (bs, rs) = (&brow[ia..ib], &rrow[ia..ib]);
            let (ds, qs, gs) = (&mut d[ia..ib], pick::<GRAD>(q, ia..ib), pick::<GRAD>(g, ia..ib));
            match len {
                1 => fused_normalize::<1, GRAD>(inner, sigma, bs, rs, ds, qs, gs),
                2 => fused_normalize::<2, GRAD>(inner, sigma, bs, rs, ds, qs, gs),
                3 => fused_normalize::<3, GRAD>(inner, sigma, bs, rs, ds, qs, gs),
                4 => fused_normalize::<4, GRAD>(inner, sigma, bs, rs, ds, qs, gs),
                _ => fused_normalize::<5, GRAD>(inner, sigma, bs, rs, ds, qs, gs),
            }
        }
    }
}

/// `out[x] = op(sum_k weight * f(src[y + dy, x + dx]), extra[x], out[x])` for `x` in `cols` over `taps` (dy, dx,
/// weight), zero outside the image; `f` the absolute value if `ABS`. `out` and `extra` are whole rows (the rest of
/// `out` is left alone).
#[allow(clippy::too_many_arguments)]
pub(super) fn shifted_sum<const ABS: bool>(
    taps: &[(isize, isize, f32)],
    src: &[f32],
    width: usize,
    height: usize,
    y: usize,
    spans: &[Range<usize>],
    extra: Option<&[f32]>,
    out: &mut [f32],
    op: impl Fn(f32, f32, f32) -> f32 + Copy,
) {
    let w = width as isize;
    let mut rows: [(&[f32], isize, f32); MAX_TAPS] = [(&[], 0, 0.0); MAX_TAPS];
    let mut len = 0;
    for &(dy, dx, weight) in taps.iter().take(MAX_TAPS) {
        if (0..height as isize).contains(&(y as isize + dy)) {
            rows[len] = (&src[(y as isize + dy) as usize * width..][..width], dx, weight);
            len += 1;
        }
    }
    let rows = &rows[..len];
    let reach_left = rows.iter().map(|r| -r.1).max().unwrap_or(0).max(0);
    let reach_right = rows.iter().map(|r| r.1).max().unwrap_or(0).max(0);
    let (x0, x1) = (reach_left.min(w), (w - reach_right).max(reach_left.min(w)));
    let edge = |x: isize| {
        rows.iter().fold(0.0f32, |acc, &(row, dx, weight)| match row.get((x + dx) as usize) {
            Some(&v) if x + dx >= 0 => acc + weight * if ABS { v.abs() } else { v },
            _ => acc,
        })
    };
    for cols in spans {
        let (a, b) = (cols.start as isize, (cols.end as isize).min(w));
        for x in (a..b.min(x0)).chain(a.max(x1)..b) {
            let x = x as usize;
            out[x] = op(edge(x as isize), extra.map_or(0.0, |e| e[x]), out[x]);
        }
        let (ia, ib) = (a.max(x0), b.min(x1));
        if ia < ib {
            let mut inner = RowTaps::new();
            for &(row, dx, weight) in rows {
                inner.push(&row[(ia + dx) as usize..(ib + dx) as usize], weight);
            }
            let (ia, ib) = (ia as usize, ib as usize);
            weighted_sum_map::<ABS>(inner.as_slice(), extra.map(|e| &e[ia..ib]), &mut out[ia..ib], op);
        }
    }
}

/// The normalized coefficient `band / den` and `1 / den` (one division: the pass is bound by it).
#[inline]
pub(super) fn normalized(band: f32, den: f32) -> (f32, f32) {
    let inv = 1.0 / den;
    (band * inv, inv)
}

/// The sign of `b` as the gradient of `|b|` takes it (`sign(0) = 0`).
#[inline]
pub(super) fn sign(b: f32) -> f32 {
    if b > 0.0 {
        1.0
    } else if b < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// `d = v - r` with `(v, inv) = normalized(b[x], den(x))`, and with `GRAD` `q = 2 d inv`, `g = -q v`.
#[inline(always)]
fn pointwise<const GRAD: bool>(
    den: impl Fn(usize) -> f32,
    b: &[f32],
    r: &[f32],
    d: &mut [f32],
    q: &mut [f32],
    g: &mut [f32],
) {
    let n = d.len();
    let (b, r) = (&b[..n], &r[..n]);
    if GRAD {
        let (q, g) = (&mut q[..n], &mut g[..n]);
        for x in 0..n {
            let (v, inv) = normalized(b[x], den(x));
            d[x] = v - r[x];
            q[x] = 2.0 * d[x] * inv;
            g[x] = -q[x] * v;
        }
    } else {
        for x in 0..n {
            d[x] = normalized(b[x], den(x)).0 - r[x];
        }
    }
}

/// `pointwise` with `den = sigma + sum_k w_k |taps_k|` (in tap order, as `denominator` computes it) in the same
/// pass.
fn fused_normalize<const N: usize, const GRAD: bool>(
    taps: &[(&[f32], f32)],
    sigma: f32,
    b: &[f32],
    r: &[f32],
    d: &mut [f32],
    q: &mut [f32],
    g: &mut [f32],
) {
    let n = d.len();
    let rows: [&[f32]; N] = std::array::from_fn(|k| &taps[k].0[..n]);
    let w: [f32; N] = std::array::from_fn(|k| taps[k].1);
    let den = |x: usize| {
        let mut acc = w[0] * rows[0][x].abs();
        for k in 1..N {
            acc += w[k] * rows[k][x].abs();
        }
        acc + sigma
    };
    pointwise::<GRAD>(den, b, r, d, q, g);
}
