//! The perceptual distance P of SPEC 5, behind the [`Perceptual`] trait, and its one metric, [`Nlpd`].
//!
//! The metric is the normalised Laplacian pyramid distance of Laparra, Ballé, Berardino and Simoncelli
//! ("Perceptual image quality assessment using a normalized Laplacian pyramid", 2016), computed as their
//! reference MATLAB code `NLP_dist.m` does: a 6-level Laplacian pyramid (Burt & Adelson 1983, 5-tap filter
//! `[0.05, 0.25, 0.4, 0.25, 0.05]`), each band divided by `sigma_b + F2_b * |band|`, and the distance the mean
//! over the levels of the root mean squared difference of the normalised bands. The constants (`sigmas`, the
//! 5x5 `F2` filters) are the ones of `NLP_dist.m` (`DN_filters`, learnt by its authors on the McGill data set).
//!
//! Boundaries as in the MATLAB code: the low-pass filter before decimation mirrors the edge sample
//! (`imfilter 'symmetric'`), the expansion replicates a 1-pixel border and zero-pads the rest, and the
//! divisive normalisation is a 2-D convolution with zero padding (`conv2 'same'`). The one departure: the mean at
//! level `k` (0-based) divides by `frame_pixels / 4^k` rather than by the level's own pixel count, so that a
//! window cut out of a white frame gives the value of the whole frame, provided the window's origin is a multiple
//! of 32 px on each axis (the decimation grids then agree) and at least 128 px of white lie between the drawing
//! and the window's border: the pyramid itself spreads a stroke over 62 px, and the coarsest level's
//! normalisation reads 32-px neighbours of a low-pass image that is 1 on white paper but 0 past the border.
//! The gradient is then the frame's too over the drawing and 64 px around it.
//!
//! The reference's normalised pyramid is computed once. Every operator is separable, stored per axis as lists of
//! taps (with their regular interior computed as a stencil) and applied to rows and to whole spans of rows at a
//! time; the gradient runs through their transposes, and through the normalisation (the `|.|` inside it included,
//! with `sign(0) = 0`) by hand. Each level's band is made, normalised and differentiated in one pass over row
//! blocks that recompute the few rows at their seams (and take `U^T` of their output on the way), so it is never
//! stored. Storage is `f32`, sums `f64`, taken row by row, then over fixed blocks of rows whatever the blocks the
//! rows are computed in, so the results are the same bits whatever the thread count.
//!
//! White paper costs nothing. Where the image and the reference are exactly 1 over an operator's whole support,
//! every low-pass value is exactly 1, every band value exactly 0, and so is every normalised difference and every
//! value of the gradient (`new` checks that the taps turn 1 into exactly 1). A call computes only the columns,
//! row by row, that may hold something else, and writes everything else as white paper gives it: the same bits
//! as computing every pixel. Those columns come from the reference alone, once and through every operator's taps
//! pixel by pixel, for an image that is 1 outside the chunks (8 columns of a row) where the reference is not (a
//! scan of the image checks it: in the pipeline strokes only fade), else from the 16x16 tiles where the image or
//! the reference is not 1. Runs of columns closer than 96 px are computed as one. This holds while every value
//! computed is finite: a reference with a normalised value past 1e15, a level's sum of squared differences past
//! 1e30, or an infinite scale of a level's gradient, and every pixel is computed. Level 0's output is written by
//! its band pass on its band's columns and where `U^T` reads, the rest by the last adjoint pass.
//!
//! Cost: linear in the pixels drawn on, the coarser levels adding some; the last adjoint pass and the scan of the
//! image are linear in the window. On the 2-core development machine (baseline x86-64 code, shared), a 1920x1080
//! window with 1000 strokes over its middle 60% (6% of its pixels not white): about 7.5 ms for value and gradient,
//! 3.4 ms for the value (medians; computing every pixel took 11.5 and 5.5 ms), and 90 ms to construct. Memory:
//! the reference's normalised pyramid, an image of scratch (kept for the next call), the columns of each row of
//! each level (tens of kilobytes), a few rows per thread.

use std::borrow::Cow;
use std::cell::RefCell;
use std::fmt;
use std::ops::{Deref, DerefMut, Range};
use std::sync::Mutex;

use rayon::prelude::*;

/// A perceptual distance between a drawing and a fixed reference, with its gradient.
pub trait Perceptual: Send + Sync {
    /// Width and height of the images this instance compares.
    fn size(&self) -> (usize, usize);
    /// Distance between `image` (size() pixels, row-major) and the reference.
    fn distance(&self, image: &[f32]) -> f64;
    /// Distance and its gradient d distance / d image[p], written into `grad` (same length as image; overwritten,
    /// not accumulated).
    fn distance_and_gradient(&self, image: &[f32], grad: &mut [f32]) -> f64;
}

/// Pyramid levels (`N_levels` of `NLP_dist.m`).
const LEVELS: usize = 6;
/// The 1-D pyramid filter of Burt & Adelson (1983).
const FILTER: [f32; 5] = [0.05, 0.25, 0.4, 0.25, 0.05];
/// The normalisation constants `sigma_b` of `NLP_dist.m`.
const SIGMAS: [f32; LEVELS] = [0.0248, 0.0185, 0.0179, 0.0191, 0.0220, 0.2782];
/// The non-zero entries (row, column, weight), 0-based, of each level's 5x5 normalisation filter `F2`.
const DN_FILTERS: [&[(usize, usize, f32)]; LEVELS] = [
    &[(1, 2, 0.1011), (2, 1, 0.1493), (2, 3, 0.1460), (2, 4, 0.0072), (3, 2, 0.1015)],
    &[(1, 2, 0.0757), (2, 1, 0.1986), (2, 3, 0.1846), (3, 2, 0.0837)],
    &[(1, 2, 0.0477), (2, 1, 0.2138), (2, 3, 0.2243), (3, 2, 0.0467)],
    &[(2, 1, 0.2503), (2, 3, 0.2616)],
    &[(2, 1, 0.2598), (2, 3, 0.2552)],
    &[(2, 1, 0.2215), (2, 3, 0.0717)],
];
/// Side, in pixels of its level, of the square tiles of the activity maps built for each call.
const TILE: usize = 16;
/// Columns of the chunks of a row in the maps built once (a divisor of `TILE`).
const CHUNK: usize = 8;
/// Runs of active tiles or chunks along a row closer than this many pixels are computed as one (fewer, longer
/// spans: each costs more than computing a few dozen pixels).
const MIN_GAP: usize = 96;
const _: () = assert!(TILE.is_multiple_of(CHUNK) && TILE >= 8);
/// The largest magnitude of a value of the reference's normalised bands for which the activity maps are used...
const BOUNDED: f32 = 1e15;
/// ... and of a level's sum of squared differences for which their results are kept: below both, every value of the
/// gradient with respect to a band is below 1e32 in magnitude, so that `0 * F2^T g` is 0 as the maps assume
/// (past them the call is computed again with every tile).
const SUM_BOUND: f64 = 1e30;
/// Output pixels of one parallel task.
const TASK_PIXELS: usize = 16 * 1024;
/// Output pixels of one parallel task that first filters the rows it needs into a buffer of its own (more pixels
/// a task, fewer rows filtered twice at the seams).
const TASK_PIXELS_ROWS_FIRST: usize = 64 * 1024;
/// Pixels of one task of the normalisation pass, which recomputes a few rows at its seams.
const TASK_PIXELS_BAND: usize = 96 * 1024;
/// Planes of fewer pixels are computed by one thread (sharing them would cost more than it saves).
const SMALL: usize = 64 * 1024;
/// The least number of items of a parallel loop over a plane of `pixels` pixels to give one thread.
fn min_len(pixels: usize) -> usize {
    if pixels < SMALL { usize::MAX } else { 1 }
}
/// Most taps of one output of any operator here (the pyramid's have at most 5, the normalisation's too).
const MAX_TAPS: usize = 8;
const _: () = {
    let mut l = 0;
    while l < LEVELS {
        assert!(DN_FILTERS[l].len() <= MAX_TAPS);
        l += 1;
    }
};

thread_local! {
    /// Buffers of finished tasks, for the next tasks on this thread.
    static SPARE: RefCell<Vec<Vec<f32>>> = const { RefCell::new(Vec::new()) };
}

/// The first `len` values of a vector taken from this thread's spares and given back when dropped (no
/// allocation, no zeroing once warm). Its contents are whatever an earlier task left: every user writes it
/// before reading it.
struct Buffer {
    values: Vec<f32>,
    len: usize,
}

impl Buffer {
    fn new(len: usize) -> Self {
        // The smallest spare long enough, else the longest (it grows).
        let pick = |s: &mut Vec<Vec<f32>>| {
            let fits = (0..s.len()).filter(|&i| s[i].len() >= len).min_by_key(|&i| s[i].len());
            let k = fits.or_else(|| (0..s.len()).max_by_key(|&i| s[i].len()))?;
            Some(s.swap_remove(k))
        };
        let spare = SPARE.try_with(|s| s.try_borrow_mut().ok().and_then(|mut s| pick(&mut s))).ok().flatten();
        let mut values = spare.unwrap_or_default();
        if values.len() < len {
            values.resize(len, 0.0);
        }
        Self { values, len }
    }
}

impl Drop for Buffer {
    fn drop(&mut self) {
        let v = std::mem::take(&mut self.values);
        let _ = SPARE.try_with(|s| {
            if let Ok(mut s) = s.try_borrow_mut()
                && s.len() < 16
            {
                s.push(v);
            }
        });
    }
}

impl Deref for Buffer {
    type Target = [f32];
    fn deref(&self) -> &[f32] {
        &self.values[..self.len]
    }
}

impl DerefMut for Buffer {
    fn deref_mut(&mut self) -> &mut [f32] {
        &mut self.values[..self.len]
    }
}

/// Up to `MAX_TAPS` (row, weight) pairs, kept on the stack.
struct RowTaps<'a> {
    taps: [(&'a [f32], f32); MAX_TAPS],
    len: usize,
}

impl<'a> RowTaps<'a> {
    fn new() -> Self {
        Self { taps: [(&[], 0.0); MAX_TAPS], len: 0 }
    }

    fn push(&mut self, row: &'a [f32], weight: f32) {
        if let Some(t) = self.taps.get_mut(self.len) {
            *t = (row, weight);
            self.len += 1;
        }
    }

    fn as_slice(&self) -> &[(&'a [f32], f32)] {
        &self.taps[..self.len]
    }
}

/// A 1-D linear operator: for each output index, `per_output` (source, weight) pairs, padded with weight 0.
struct Taps {
    per_output: usize,
    sources: Vec<u32>,
    weights: Vec<f32>,
    /// The outputs whose taps follow the pyramid's regular pattern, computed without the lists.
    regular: Regular,
    /// Per output `i`, the smallest source of outputs `i..` and one past the largest of outputs `..=i`.
    first_source: Vec<u32>,
    last_source: Vec<u32>,
}

/// The interior of a pyramid operator, away from the boundary rules.
#[derive(Clone, Copy)]
enum Regular {
    None,
    /// `out[i] = sum_k w[k] * in[2i - 2 + k]` for `i` in `start..end` (decimation, and expansion's adjoint).
    Decimate {
        start: usize,
        end: usize,
        w: [f32; 5],
    },
    /// `out[2q] = even . in[q - 1 ..= q + 1]`, `out[2q + 1] = odd . in[q ..= q + 1]` for `q` in `start..end`
    /// (expansion, and decimation's adjoint).
    Expand {
        start: usize,
        end: usize,
        even: [f32; 3],
        odd: [f32; 2],
    },
}

impl Taps {
    /// From one list of (source, weight) per output; repeated sources are merged.
    fn from_lists(lists: &[Vec<(usize, f32)>]) -> Self {
        let merged: Vec<Vec<(usize, f32)>> = lists
            .iter()
            .map(|list| {
                let mut out: Vec<(usize, f32)> = Vec::with_capacity(list.len());
                for &(s, w) in list {
                    match out.iter_mut().find(|(t, _)| *t == s) {
                        Some((_, v)) => *v += w,
                        None => out.push((s, w)),
                    }
                }
                out
            })
            .collect();
        let per_output = merged.iter().map(Vec::len).max().unwrap_or(0).max(1);
        let mut sources = Vec::with_capacity(merged.len() * per_output);
        let mut weights = Vec::with_capacity(merged.len() * per_output);
        for list in &merged {
            let pad = list.first().map_or(0, |&(s, _)| s);
            for k in 0..per_output {
                let (s, w) = list.get(k).copied().unwrap_or((pad, 0.0));
                sources.push(s as u32);
                weights.push(w);
            }
        }
        let (mut first_source, mut last_source): (Vec<u32>, Vec<u32>) = sources
            .chunks_exact(per_output)
            .map(|s| (s.iter().copied().min().unwrap_or(0), s.iter().copied().max().unwrap_or(0) + 1))
            .unzip();
        for i in (1..first_source.len()).rev() {
            first_source[i - 1] = first_source[i - 1].min(first_source[i]);
        }
        for i in 1..last_source.len() {
            last_source[i] = last_source[i].max(last_source[i - 1]);
        }
        let mut taps = Self { per_output, sources, weights, regular: Regular::None, first_source, last_source };
        taps.regular = taps.find_regular();
        taps
    }

    /// Whether output `i` has exactly the taps `(first + k, w[k])` (and weight 0 after them).
    fn is_run(&self, i: usize, first: isize, w: &[f32]) -> bool {
        let (s, ws) = self.of(i);
        w.len() <= s.len()
            && (0..s.len()).all(|k| match w.get(k) {
                Some(&wk) => s[k] as isize == first + k as isize && ws[k] == wk,
                None => ws[k] == 0.0,
            })
    }

    /// The longest run of regular outputs around the middle one.
    fn find_regular(&self) -> Regular {
        let n = self.outputs();
        let widest = |ok: &dyn Fn(usize) -> bool, middle: usize, len: usize| -> Option<(usize, usize)> {
            if middle >= len || !ok(middle) {
                return None;
            }
            let (mut start, mut end) = (middle, middle + 1);
            while start > 0 && ok(start - 1) {
                start -= 1;
            }
            while end < len && ok(end) {
                end += 1;
            }
            Some((start, end))
        };
        if self.per_output == 5 && n > 0 {
            let w: [f32; 5] = self.of(n / 2).1.try_into().unwrap_or([0.0; 5]);
            let ok = |i: usize| self.is_run(i, 2 * i as isize - 2, &w);
            if let Some((start, end)) = widest(&ok, n / 2, n) {
                return Regular::Decimate { start, end, w };
            }
        }
        if self.per_output == 3 && n >= 2 {
            let q = n / 4;
            let even: [f32; 3] = self.of(2 * q).1.try_into().unwrap_or([0.0; 3]);
            let odd: [f32; 2] = self.of(2 * q + 1).1[..2].try_into().unwrap_or([0.0; 2]);
            let ok = |q: usize| self.is_run(2 * q, q as isize - 1, &even) && self.is_run(2 * q + 1, q as isize, &odd);
            if let Some((start, end)) = widest(&ok, q, n / 2) {
                return Regular::Expand { start, end, even, odd };
            }
        }
        Regular::None
    }

    /// Low-pass filter with 'symmetric' padding, then keep the even samples: `n` -> `ceil(n / 2)`.
    fn downsample(n: usize) -> Self {
        let lists: Vec<Vec<(usize, f32)>> = (0..n.div_ceil(2))
            .map(|i| (0..5).map(|k| (mirror(2 * i as isize + k as isize - 2, n), FILTER[k])).collect())
            .collect();
        Self::from_lists(&lists)
    }

    /// The expansion of `NLP_dist.m`'s `upsample`, `m` -> `n` samples (`n` is `2m` or `2m - 1`): replicate one
    /// sample each side, interleave zeros, filter with gain 2, crop.
    fn upsample(m: usize, n: usize) -> Self {
        let lists: Vec<Vec<(usize, f32)>> = (0..n)
            .map(|i| {
                (0..5)
                    .filter(|k| (i + k) % 2 == 0)
                    .map(|k| (((i + k) / 2).saturating_sub(1).min(m.saturating_sub(1)), 2.0 * FILTER[k]))
                    .collect()
            })
            .collect();
        Self::from_lists(&lists)
    }

    fn outputs(&self) -> usize {
        self.weights.len() / self.per_output
    }

    /// The taps of output `i`.
    fn of(&self, i: usize) -> (&[u32], &[f32]) {
        let r = i * self.per_output..(i + 1) * self.per_output;
        (&self.sources[r.clone()], &self.weights[r])
    }

    /// The adjoint operator, as taps over this one's outputs; `inputs` is this operator's input length.
    fn transpose(&self, inputs: usize) -> Self {
        let mut lists: Vec<Vec<(usize, f32)>> = vec![Vec::new(); inputs];
        for i in 0..self.outputs() {
            let (s, w) = self.of(i);
            for (&s, &w) in s.iter().zip(w) {
                if w != 0.0 {
                    lists[s as usize].push((i, w));
                }
            }
        }
        Self::from_lists(&lists)
    }

    /// The first and one past the last source of outputs `range` (or of a few more outputs, where the sources do
    /// not grow with the outputs); `(0, 0)` for none.
    fn source_span(&self, range: Range<usize>) -> (usize, usize) {
        if range.is_empty() {
            return (0, 0);
        }
        (self.first_source[range.start] as usize, self.last_source[range.end - 1] as usize)
    }

    /// `out[i] = sum_k weight * input[source]` along one row.
    fn apply(&self, input: &[f32], out: &mut [f32]) {
        let n = out.len();
        self.apply_in(input, out, 0..n);
    }

    /// `apply` for the outputs `cols` only (`out` is the whole row; the rest of it is left alone), each computed
    /// as `apply` computes it.
    fn apply_in(&self, input: &[f32], out: &mut [f32], cols: Range<usize>) {
        let (a, b) = (cols.start, cols.end.min(out.len()));
        if a >= b {
            return;
        }
        match self.regular {
            Regular::None => self.gather(input, &mut out[a..b], a),
            Regular::Decimate { start, end, w } => {
                let (ra, rb) = (a.max(start), b.min(end));
                if ra >= rb {
                    return self.gather(input, &mut out[a..b], a);
                }
                self.gather(input, &mut out[a..ra], a);
                decimate(&input[2 * ra - 2..2 * rb + 1], w, &mut out[ra..rb]);
                self.gather(input, &mut out[rb..b], rb);
            }
            Regular::Expand { start, end, even, odd } => {
                let (mut ra, mut rb) = (a.max(2 * start), b.min(2 * end));
                if ra >= rb {
                    return self.gather(input, &mut out[a..b], a);
                }
                self.gather(input, &mut out[a..ra], a);
                self.gather(input, &mut out[rb..b], rb);
                // Outputs `2q` and `2q + 1` come in pairs; a lone odd one at the start, a lone even one at the end.
                if ra % 2 == 1 {
                    let q = ra / 2;
                    out[ra] = odd[0] * input[q] + odd[1] * input[q + 1];
                    ra += 1;
                }
                if rb % 2 == 1 && ra < rb {
                    rb -= 1;
                    let q = rb / 2;
                    out[rb] = even[0] * input[q - 1] + even[1] * input[q] + even[2] * input[q + 1];
                }
                if ra < rb {
                    let (qa, qb) = (ra / 2, rb / 2);
                    expand(&input[qa - 1..qb + 1], even, odd, &mut out[ra..rb]);
                }
            }
        }
    }

    /// `apply` through the lists for outputs `first..first + out.len()`.
    fn gather(&self, input: &[f32], out: &mut [f32], first: usize) {
        let k = self.per_output;
        let r = first * k..(first + out.len()) * k;
        let (s, w) = (&self.sources[r.clone()], &self.weights[r]);
        match k {
            1 => gather::<1>(s, w, input, out),
            2 => gather::<2>(s, w, input, out),
            3 => gather::<3>(s, w, input, out),
            4 => gather::<4>(s, w, input, out),
            5 => gather::<5>(s, w, input, out),
            6 => gather::<6>(s, w, input, out),
            k => {
                for ((o, s), w) in out.iter_mut().zip(s.chunks_exact(k)).zip(w.chunks_exact(k)) {
                    *o = s.iter().zip(w).fold(0.0, |acc, (&s, &w)| acc + w * input[s as usize]);
                }
            }
        }
    }

    /// Row `i` of the operator applied along columns, for the columns `cols` only: `out[x] = op(sum_k weight *
    /// rows[source - first][x], extra[x], out[x])` for `x` in `cols` (the sum in tap order), whole spans of rows at
    /// a time; `rows` holds rows `first..` of width `width`, `out` and `extra` are whole rows (the rest of `out` is
    /// left alone).
    #[allow(clippy::too_many_arguments)]
    fn combine_rows_map(
        &self,
        i: usize,
        rows: &[f32],
        first: usize,
        width: usize,
        cols: Range<usize>,
        extra: Option<&[f32]>,
        out: &mut [f32],
        op: impl Fn(f32, f32, f32) -> f32 + Copy,
    ) {
        let (s, w) = self.of(i);
        let (x0, len) = (cols.start, cols.len());
        let mut taps = RowTaps::new();
        for (&s, &w) in s.iter().zip(w) {
            if w != 0.0 {
                taps.push(&rows[(s as usize - first) * width + x0..][..len], w);
            }
        }
        weighted_sum_map::<false>(taps.as_slice(), extra.map(|e| &e[cols.clone()]), &mut out[cols], op);
    }

    /// `combine_rows_map` on each of `spans`.
    #[allow(clippy::too_many_arguments)]
    fn combine_rows_spans(
        &self,
        i: usize,
        rows: &[f32],
        first: usize,
        width: usize,
        spans: &[Range<usize>],
        extra: Option<&[f32]>,
        out: &mut [f32],
        op: impl Fn(f32, f32, f32) -> f32 + Copy,
    ) {
        let (s, w) = self.of(i);
        let mut taps = RowTaps::new();
        for (&s, &w) in s.iter().zip(w) {
            if w != 0.0 {
                taps.push(&rows[(s as usize - first) * width..][..width], w);
            }
        }
        for cols in spans {
            let mut sub = RowTaps::new();
            for &(row, w) in taps.as_slice() {
                sub.push(&row[cols.clone()], w);
            }
            weighted_sum_map::<false>(sub.as_slice(), extra.map(|e| &e[cols.clone()]), &mut out[cols.clone()], op);
        }
    }

    /// `combine_rows_map` writing the sums themselves.
    fn combine_rows_in(&self, i: usize, rows: &[f32], first: usize, width: usize, cols: Range<usize>, out: &mut [f32]) {
        self.combine_rows_map(i, rows, first, width, cols, None, out, |acc, _, _| acc);
    }
}

fn gather<const K: usize>(sources: &[u32], weights: &[f32], input: &[f32], out: &mut [f32]) {
    for ((o, s), w) in out.iter_mut().zip(sources.chunks_exact(K)).zip(weights.chunks_exact(K)) {
        let mut acc = 0.0f32;
        for k in 0..K {
            acc += w[k] * input[s[k] as usize];
        }
        *o = acc;
    }
}

/// `out[i] = sum_k w[k] * src[2i + k]`.
fn decimate(src: &[f32], w: [f32; 5], out: &mut [f32]) {
    let src = &src[..2 * out.len() + 3];
    for (i, o) in out.iter_mut().enumerate() {
        let s = &src[2 * i..2 * i + 5];
        *o = w[0] * s[0] + w[1] * s[1] + w[2] * s[2] + w[3] * s[3] + w[4] * s[4];
    }
}

/// `out[2q] = even . src[q..q + 3]`, `out[2q + 1] = odd . src[q + 1..q + 3]`.
fn expand(src: &[f32], even: [f32; 3], odd: [f32; 2], out: &mut [f32]) {
    let src = &src[..out.len() / 2 + 2];
    for (q, pair) in out.chunks_exact_mut(2).enumerate() {
        let s = &src[q..q + 3];
        pair[0] = even[0] * s[0] + even[1] * s[1] + even[2] * s[2];
        pair[1] = odd[0] * s[1] + odd[1] * s[2];
    }
}

/// `out[x] = op(sum_k w_k * f(rows_k[x]), extra[x], out[x])` over `taps` (row, w), `f` the absolute value if
/// `ABS`, the sum in tap order (`extra` 0 if `None`). With `op` the sum itself, the weighted sum of the rows.
fn weighted_sum_map<const ABS: bool>(
    taps: &[(&[f32], f32)],
    extra: Option<&[f32]>,
    out: &mut [f32],
    op: impl Fn(f32, f32, f32) -> f32 + Copy,
) {
    fn fused<const N: usize, const ABS: bool>(
        taps: &[(&[f32], f32)],
        extra: Option<&[f32]>,
        out: &mut [f32],
        op: impl Fn(f32, f32, f32) -> f32,
    ) {
        let n = out.len();
        let rows: [&[f32]; N] = std::array::from_fn(|k| &taps[k].0[..n]);
        let w: [f32; N] = std::array::from_fn(|k| taps[k].1);
        let f = |v: f32| if ABS { v.abs() } else { v };
        let sum = |x: usize| {
            let mut acc = w[0] * f(rows[0][x]);
            for k in 1..N {
                acc += w[k] * f(rows[k][x]);
            }
            acc
        };
        match extra {
            Some(e) => {
                let e = &e[..n];
                for (x, o) in out.iter_mut().enumerate() {
                    *o = op(sum(x), e[x], *o);
                }
            }
            None => {
                for (x, o) in out.iter_mut().enumerate() {
                    *o = op(sum(x), 0.0, *o);
                }
            }
        }
    }
    match taps.len() {
        0 => {
            for (x, o) in out.iter_mut().enumerate() {
                *o = op(0.0, extra.map_or(0.0, |e| e[x]), *o);
            }
        }
        1 => fused::<1, ABS>(taps, extra, out, op),
        2 => fused::<2, ABS>(taps, extra, out, op),
        3 => fused::<3, ABS>(taps, extra, out, op),
        4 => fused::<4, ABS>(taps, extra, out, op),
        5 => fused::<5, ABS>(taps, extra, out, op),
        _ => {
            for (x, o) in out.iter_mut().enumerate() {
                let f = |v: f32| if ABS { v.abs() } else { v };
                let mut acc = taps[0].1 * f(taps[0].0[x]);
                for &(row, w) in &taps[1..] {
                    acc += w * f(row[x]);
                }
                *o = op(acc, extra.map_or(0.0, |e| e[x]), *o);
            }
        }
    }
}

/// MATLAB's 'symmetric' padding: index `i` of a signal of `n > 0` samples mirrored about its ends, edge included.
fn mirror(i: isize, n: usize) -> usize {
    let n = n as isize;
    let p = i.rem_euclid(2 * n);
    (if p < n { p } else { 2 * n - 1 - p }) as usize
}

/// Which tiles (`tile` x `tile` pixels) of a `width x height` plane may hold something else than white paper gives
/// there.
#[derive(Clone, Debug, PartialEq)]
struct TileMap {
    width: usize,
    height: usize,
    tile: usize,
    cols: usize,
    rows: usize,
    on: Vec<bool>,
}

impl TileMap {
    fn filled(width: usize, height: usize, tile: usize, on: bool) -> Self {
        let (cols, rows) = (width.div_ceil(tile), height.div_ceil(tile));
        Self::from_tiles(width, height, tile, vec![on; cols * rows])
    }

    fn from_tiles(width: usize, height: usize, tile: usize, on: Vec<bool>) -> Self {
        let (cols, rows) = (width.div_ceil(tile), height.div_ceil(tile));
        debug_assert_eq!(on.len(), cols * rows);
        Self { width, height, tile, cols, rows, on }
    }

    fn at(&self, ty: usize, tx: usize) -> bool {
        self.on[ty * self.cols + tx]
    }

    fn union(&self, other: &Self) -> Self {
        debug_assert_eq!((self.width, self.height, self.tile), (other.width, other.height, other.tile));
        let on = self.on.iter().zip(&other.on).map(|(&a, &b)| a | b).collect();
        Self::from_tiles(self.width, self.height, self.tile, on)
    }

    /// The tiles (of `n`) that pixels `lo..hi` meet.
    fn tiles(&self, lo: usize, hi: usize, n: usize) -> Range<usize> {
        if hi <= lo { 0..0 } else { (lo / self.tile).min(n)..((hi - 1) / self.tile + 1).min(n) }
    }

    /// The tiles (of `tile` pixels) of a `width x height` output whose rows read the rows of tiles `rows(t)` of
    /// `self` and whose columns read its columns of tiles `cols(c)`, if any of those is active.
    fn read_through(
        &self,
        width: usize,
        height: usize,
        tile: usize,
        rows: impl Fn(usize) -> Range<usize>,
        cols: impl Fn(usize) -> Range<usize>,
    ) -> Self {
        let (out_cols, out_rows) = (width.div_ceil(tile), height.div_ceil(tile));
        let cols: Vec<Range<usize>> = (0..out_cols).map(cols).collect();
        let mut on = vec![false; out_rows * out_cols];
        let mut mid = vec![false; self.cols];
        for (t, out) in on.chunks_exact_mut(out_cols.max(1)).take(out_rows).enumerate() {
            mid.fill(false);
            for s in rows(t) {
                for (m, &a) in mid.iter_mut().zip(&self.on[s * self.cols..][..self.cols]) {
                    *m |= a;
                }
            }
            for (o, c) in out.iter_mut().zip(&cols) {
                *o = mid[c.clone()].iter().fold(false, |a, &m| a | m);
            }
        }
        Self::from_tiles(width, height, tile, on)
    }

    /// The tiles (of `tile` pixels) of the output (`width x height`) of `ty x tx` that read an active tile of
    /// `self`.
    fn through(&self, ty: &Taps, tx: &Taps, width: usize, height: usize, tile: usize) -> Self {
        let span = |taps: &Taps, i: usize, n: usize, tiles: usize| {
            let (lo, hi) = taps.source_span(i * tile..((i + 1) * tile).min(n));
            self.tiles(lo, hi, tiles)
        };
        self.read_through(width, height, tile, |t| span(ty, t, height, self.rows), |c| span(tx, c, width, self.cols))
    }

    /// The tiles whose pixels, grown by `dy` rows and `dx` columns each side, meet an active tile.
    fn grown(&self, dy: usize, dx: usize) -> Self {
        let t = self.tile;
        let span = |i: usize, d: usize, n: usize, tiles: usize| {
            self.tiles((i * t).saturating_sub(d), ((i + 1) * t).min(n) + d, tiles)
        };
        self.read_through(
            self.width,
            self.height,
            t,
            |r| span(r, dy, self.height, self.rows),
            |c| span(c, dx, self.width, self.cols),
        )
    }
}

/// Sorted spans merged where they overlap or touch, in place: the number of merged spans, at the front.
fn merge_spans(spans: &mut [Range<usize>]) -> usize {
    let mut k = 0;
    for i in 0..spans.len() {
        if k > 0 && spans[i].start <= spans[k - 1].end {
            spans[k - 1].end = spans[k - 1].end.max(spans[i].end);
        } else {
            spans[k] = spans[i].clone();
            k += 1;
        }
    }
    k
}

/// The columns to compute along the rows of a plane, from a `TileMap`: for pixel rows `rows`, the runs of active
/// tiles of the rows of tiles they meet (runs closer than `MIN_GAP` as one), each grown by `grow` columns each side
/// (within the plane), in order, merged. Kept for windows of up to two rows of tiles (any window of up to
/// `tile + 1` rows); a wider window gets every column.
struct Spans {
    height: usize,
    tile: usize,
    spans: Vec<Range<usize>>,
    /// Per row of tiles `t` and `k < 2`, where the spans of the window of rows of tiles `t..=t + k` lie.
    windows: Vec<[(u32, u32); 2]>,
    all: Range<usize>,
}

impl Spans {
    fn new(map: &TileMap, grow: usize) -> Self {
        let t = map.tile;
        let mut runs: Vec<Range<usize>> = Vec::new();
        let mut first = Vec::with_capacity(map.rows + 1);
        first.push(0);
        for row in map.on.chunks(map.cols.max(1)).take(map.rows) {
            let start = runs.len();
            let mut c = 0;
            while c < row.len() {
                if row[c] {
                    let from = c;
                    while c < row.len() && row[c] {
                        c += 1;
                    }
                    let run = (from * t).saturating_sub(grow)..(c * t + grow).min(map.width);
                    match runs[start..].last_mut() {
                        Some(last) if run.start < last.end + MIN_GAP => last.end = run.end,
                        _ => runs.push(run),
                    }
                } else {
                    c += 1;
                }
            }
            first.push(runs.len());
        }
        let mut spans = Vec::with_capacity(runs.len() * 3);
        let windows = (0..map.rows)
            .map(|r| {
                std::array::from_fn(|k| {
                    let start = spans.len();
                    spans.extend_from_slice(&runs[first[r]..first[(r + k + 1).min(map.rows)]]);
                    if k > 0 {
                        spans[start..].sort_unstable_by_key(|r| r.start);
                    }
                    let merged = merge_spans(&mut spans[start..]);
                    spans.truncate(start + merged);
                    (start as u32, spans.len() as u32)
                })
            })
            .collect();
        Self { height: map.height, tile: t, spans, windows, all: 0..map.width }
    }

    fn get(&self, rows: Range<usize>) -> &[Range<usize>] {
        let end = rows.end.min(self.height);
        if rows.start >= end {
            return &[];
        }
        let (t0, t1) = (rows.start / self.tile, (end - 1) / self.tile);
        match self.windows.get(t0).and_then(|w| w.get(t1 - t0)) {
            Some(&(a, b)) => &self.spans[a as usize..b as usize],
            None => std::slice::from_ref(&self.all),
        }
    }
}

/// The tiles of `image` holding a value other than 1 (those of `known` are taken as holding one), and with `free`
/// (columns of the rows of `known`'s tiles), whether the image is 1 there too.
fn scan(image: &[f32], known: &TileMap, free: Option<&RowSpans>) -> (TileMap, bool) {
    const ONE: u32 = 0x3f80_0000;
    let (width, height, tile) = (known.width, known.height, known.tile);
    let mut on = known.on.clone();
    let outside = on
        .par_chunks_mut(known.cols.max(1))
        .enumerate()
        .map(|(t, flags)| {
            let rows = t * tile..((t + 1) * tile).min(height);
            let mut outside = false;
            for (c, f) in flags.iter_mut().enumerate() {
                if *f {
                    continue;
                }
                let cols = c * tile..((c + 1) * tile).min(width);
                let mut other = [0u32; TILE];
                for y in rows.clone() {
                    let row = &image[y * width..][cols.clone()];
                    match <&[f32; TILE]>::try_from(row) {
                        Ok(part) => {
                            for k in 0..TILE {
                                other[k] |= part[k].to_bits() ^ ONE;
                            }
                        }
                        Err(_) => {
                            for (o, &v) in other.iter_mut().zip(row) {
                                *o |= v.to_bits() ^ ONE;
                            }
                        }
                    }
                }
                if other.iter().fold(0, |a, &o| a | o) != 0 {
                    *f = true;
                    outside = true;
                }
            }
            if let Some(free) = free {
                let mut other = [0u32; CHUNK];
                for y in rows {
                    for r in free.row(y) {
                        let part = &image[y * width..][r.clone()];
                        let chunks = part.chunks_exact(CHUNK);
                        for &v in chunks.remainder() {
                            other[0] |= v.to_bits() ^ ONE;
                        }
                        for c in chunks {
                            for (o, &v) in other.iter_mut().zip(c) {
                                *o |= v.to_bits() ^ ONE;
                            }
                        }
                    }
                }
                outside |= other.iter().fold(0, |a, &o| a | o) != 0;
            }
            outside
        })
        .reduce(|| false, |a, b| a | b);
    (TileMap::from_tiles(width, height, tile, on), free.is_some() && !outside)
}

/// The chunks of the rows of `image` on the tiles of `tiles` holding a value other than 1.
fn row_mask(image: &[f32], tiles: &TileMap) -> RowMask {
    let (width, tile) = (tiles.width, tiles.tile);
    let mut mask = RowMask::empty(width, tiles.height);
    let words = mask.words;
    for (y, bits) in mask.bits.chunks_exact_mut(words.max(1)).enumerate().take(tiles.height) {
        for (k, chunk) in image[y * width..][..width].chunks(CHUNK).enumerate() {
            if tiles.at(y / tile, k * CHUNK / tile) && chunk.iter().any(|&v| v != 1.0) {
                bits[k / 64] |= 1 << (k % 64);
            }
        }
    }
    mask
}

/// Which chunks of `CHUNK` columns of each row of a `width x height` plane may hold something else than white paper
/// gives there (a bit per chunk).
#[derive(Clone, Debug)]
struct RowMask {
    width: usize,
    height: usize,
    words: usize,
    bits: Vec<u64>,
}

impl RowMask {
    fn empty(width: usize, height: usize) -> Self {
        let words = width.div_ceil(CHUNK).div_ceil(64);
        Self { width, height, words, bits: vec![0; words * height] }
    }

    /// Into `out`: the columns of row `y` outside its active chunks, in order.
    fn spans_inverse(&self, y: usize, out: &mut Vec<Range<usize>>) {
        let bits = &self.bits[y * self.words..][..self.words];
        let chunks = self.width.div_ceil(CHUNK);
        let mut i = 0;
        while i < chunks {
            // The next inactive chunk, then the next active one.
            let free = !bits[i / 64] >> (i % 64);
            if free == 0 {
                i = (i / 64 + 1) * 64;
                continue;
            }
            i += free.trailing_zeros() as usize;
            if i >= chunks {
                break;
            }
            let from = i;
            loop {
                let run = (!bits[i / 64] >> (i % 64)).trailing_ones() as usize;
                i += run;
                if run == 0 || i % 64 != 0 || i >= chunks {
                    break;
                }
            }
            out.push(from * CHUNK..(i.min(chunks) * CHUNK).min(self.width));
        }
    }

    /// Into `out`: the runs of active chunks of rows `rows` (of any of them), each grown by `grow` columns each
    /// side (within the plane), runs closer than `MIN_GAP` as one; `acc` is scratch of `words` words.
    fn spans(&self, rows: Range<usize>, grow: usize, acc: &mut [u64], out: &mut Vec<Range<usize>>) {
        acc.fill(0);
        for y in rows.start..rows.end.min(self.height) {
            for (a, &v) in acc.iter_mut().zip(&self.bits[y * self.words..][..self.words]) {
                *a |= v;
            }
        }
        let chunks = self.width.div_ceil(CHUNK);
        let mut i = 0;
        while i < chunks {
            // The next active chunk, then the next inactive one, a word at a time.
            let word = acc[i / 64] >> (i % 64);
            if word == 0 {
                i = (i / 64 + 1) * 64;
                continue;
            }
            i += word.trailing_zeros() as usize;
            let from = i;
            loop {
                let ones = (acc[i / 64] >> (i % 64)).trailing_ones() as usize;
                i += ones;
                if ones == 0 || i % 64 != 0 || i >= chunks {
                    break;
                }
            }
            let i_end = i.min(chunks);
            let run = (from * CHUNK).saturating_sub(grow)..(i_end * CHUNK + grow).min(self.width);
            match out.last_mut() {
                Some(last) if run.start < last.end + MIN_GAP => last.end = run.end,
                _ => out.push(run),
            }
        }
    }
}

/// `spans` (in order, disjoint) in pieces, each with whether it lies in `within` (in order, disjoint).
fn split_spans(spans: &[Range<usize>], within: &[Range<usize>], mut f: impl FnMut(Range<usize>, bool)) {
    let mut k = 0;
    for s in spans {
        let mut x = s.start;
        while x < s.end {
            while within.get(k).is_some_and(|o| o.end <= x) {
                k += 1;
            }
            let (piece, inside) = match within.get(k) {
                Some(o) if o.start <= x => (x..o.end.min(s.end), true),
                Some(o) => (x..o.start.min(s.end), false),
                None => (x..s.end, false),
            };
            x = piece.end;
            f(piece, inside);
        }
    }
}

/// The columns `0..width` outside `spans` (in order, disjoint), in runs.
fn gaps(spans: &[Range<usize>], width: usize, mut f: impl FnMut(Range<usize>)) {
    let mut x = 0;
    for s in spans {
        if s.start > x {
            f(x..s.start);
        }
        x = x.max(s.end);
    }
    if x < width {
        f(x..width);
    }
}

/// Per row of a plane, the columns to compute.
#[derive(Clone, PartialEq)]
struct RowSpans {
    spans: Vec<Range<usize>>,
    index: Vec<(u32, u32)>,
}

impl RowSpans {
    fn empty() -> Self {
        Self { spans: Vec::new(), index: Vec::new() }
    }

    fn row(&self, y: usize) -> &[Range<usize>] {
        match self.index.get(y) {
            Some(&(a, b)) => &self.spans[a as usize..b as usize],
            None => &[],
        }
    }

    /// For rows `0..n`, the spans of `mask` over the rows `window(row)`, grown by `grow` columns.
    fn from_mask(mask: &RowMask, n: usize, window: impl Fn(usize) -> Range<usize>, grow: usize) -> Self {
        let mut spans = Vec::new();
        let mut acc = vec![0u64; mask.words];
        let mut row = Vec::new();
        let index = (0..n)
            .map(|y| {
                row.clear();
                mask.spans(window(y), grow, &mut acc, &mut row);
                let start = spans.len() as u32;
                spans.extend_from_slice(&row);
                (start, spans.len() as u32)
            })
            .collect();
        Self { spans, index }
    }

    /// Per row, the columns on the active tiles of `tiles` outside the active chunks of `mask`.
    fn outside(mask: &RowMask, tiles: &TileMap) -> Self {
        let mut spans = Vec::new();
        let mut free = Vec::new();
        let index = (0..mask.height)
            .map(|y| {
                let start = spans.len() as u32;
                free.clear();
                mask.spans_inverse(y, &mut free);
                for r in &free {
                    // Split along the tiles, keeping the active ones.
                    let mut x = r.start;
                    while x < r.end {
                        let end = ((x / tiles.tile + 1) * tiles.tile).min(r.end);
                        if tiles.at(y / tiles.tile, x / tiles.tile) {
                            let joined =
                                spans.len() as u32 > start && spans.last().is_some_and(|l: &Range<usize>| l.end == x);
                            match spans.last_mut() {
                                Some(last) if joined => last.end = end,
                                _ => spans.push(x..end),
                            }
                        }
                        x = end;
                    }
                }
                (start, spans.len() as u32)
            })
            .collect();
        Self { spans, index }
    }

    /// For rows `0..n`, the spans of `tiles` over the rows `window(row)`.
    fn from_tiles(tiles: &Spans, n: usize, window: impl Fn(usize) -> Range<usize>) -> Self {
        let mut spans = Vec::new();
        let index = (0..n)
            .map(|y| {
                let start = spans.len() as u32;
                spans.extend_from_slice(tiles.get(window(y)));
                (start, spans.len() as u32)
            })
            .collect();
        Self { spans, index }
    }
}

/// Whether `taps`, along rows (`apply`) and along columns (`combine_rows_in`), turns white paper (all 1) into
/// exactly 1: what the activity maps assume outside their tiles.
fn keeps_white(taps: &Taps) -> bool {
    let n = taps.outputs();
    let inputs = taps.sources.iter().map(|&s| s as usize + 1).max().unwrap_or(0);
    let ones = vec![1.0f32; inputs];
    let mut out = vec![0.0f32; n];
    taps.apply(&ones, &mut out);
    let rows_ok = out.iter().all(|&v| v == 1.0);
    let columns_ok = (0..n).all(|i| {
        let mut o = [0.0f32];
        taps.combine_rows_in(i, &ones, 0, 1, 0..1, &mut o);
        o[0] == 1.0
    });
    rows_ok && columns_ok
}

/// `out = (ty x tx) input` on the columns `active` gives each row, columns first; `finish(result row, out row,
/// span)` for each span of each row (`result` holds the span). `input` has rows of `in_width`, `out` rows of
/// `out_width`. With `direct`, `tx` writes into the out row itself and `finish` is not called.
#[allow(clippy::too_many_arguments)]
fn columns_first<F>(
    ty: &Taps,
    tx: &Taps,
    input: &[f32],
    in_width: usize,
    out: &mut [f32],
    out_width: usize,
    active: &RowSpans,
    direct: bool,
    finish: F,
) where
    F: Fn(&[f32], &mut [f32], Range<usize>) + Sync,
{
    if out_width == 0 || in_width == 0 {
        return;
    }
    let rows = (TASK_PIXELS / out_width).max(1);
    let min = min_len(out.len());
    out.par_chunks_mut(rows * out_width).with_min_len(min).enumerate().for_each(|(c, chunk)| {
        let mut column = Buffer::new(in_width);
        let mut result = Buffer::new(out_width);
        for (r, out_row) in chunk.chunks_exact_mut(out_width).enumerate() {
            let y = c * rows + r;
            for span in active.row(y) {
                let (lo, hi) = tx.source_span(span.clone());
                ty.combine_rows_in(y, input, 0, in_width, lo..hi, &mut column);
                if direct {
                    tx.apply_in(&column, out_row, span.clone());
                } else {
                    tx.apply_in(&column, &mut result, span.clone());
                    finish(&result, out_row, span.clone());
                }
            }
        }
    });
}

/// Rows `range` of `(ty x tx) input`, rows filtered first: row `y` on the columns `spans(y)`, through
/// `emit(row index, filtered rows, first filtered row, spans)` for each row with spans, which combines the
/// filtered rows (of `out_width`) along columns with `ty`. Filtered row `k` is computed on the columns
/// `source_spans(k)`, which must hold the spans of the rows of `range` reading it.
#[allow(clippy::too_many_arguments)]
fn expand_rows<'s>(
    ty: &Taps,
    tx: &Taps,
    input: &[f32],
    in_width: usize,
    range: Range<usize>,
    out_width: usize,
    spans: &dyn Fn(usize) -> &'s [Range<usize>],
    source_spans: &dyn Fn(usize) -> &'s [Range<usize>],
    mut emit: impl FnMut(usize, &[f32], usize, &[Range<usize>]),
) {
    if range.is_empty() {
        return;
    }
    let (lo, hi) = ty.source_span(range.clone());
    let mut filtered = Buffer::new((hi - lo) * out_width);
    for (k, row) in filtered.chunks_exact_mut(out_width).enumerate() {
        let source = &input[(lo + k) * in_width..][..in_width];
        for span in source_spans(lo + k) {
            tx.apply_in(source, row, span.clone());
        }
    }
    for y in range {
        let s = spans(y);
        if !s.is_empty() {
            emit(y, &filtered, lo, s);
        }
    }
}

/// `out[x] = op(sum_k weight * f(src[y + dy, x + dx]), extra[x], out[x])` for `x` in `cols` over `taps` (dy, dx,
/// weight), zero outside the image; `f` the absolute value if `ABS`. `out` and `extra` are whole rows (the rest of
/// `out` is left alone).
#[allow(clippy::too_many_arguments)]
fn shifted_sum<const ABS: bool>(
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

/// The normalised coefficient `band / den` and `1 / den` (one division: the pass is bound by it).
#[inline]
fn normalised(band: f32, den: f32) -> (f32, f32) {
    let inv = 1.0 / den;
    (band * inv, inv)
}

/// The sign of `b` as the gradient of `|b|` takes it (`sign(0) = 0`).
#[inline]
fn sign(b: f32) -> f32 {
    if b > 0.0 {
        1.0
    } else if b < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// `sum v^2` in `f64` along a row of `width` values given in spans (in order, the values outside them 0): lane
/// `x % 8` for the first `8 * (width / 8)` columns, then the lanes summed, then the last columns one by one. The
/// same bits as with the whole row (adding 0 changes nothing).
struct RowSum {
    lanes: [f64; 8],
    rest: [f64; 8],
    rest_len: usize,
    chunked: usize,
}

impl RowSum {
    fn new(width: usize) -> Self {
        Self { lanes: [0.0; 8], rest: [0.0; 8], rest_len: 0, chunked: width / 8 * 8 }
    }

    /// The values `v` of columns `x0..x0 + v.len()`.
    fn add(&mut self, x0: usize, v: &[f32]) {
        let sq = |x: f32| f64::from(x) * f64::from(x);
        let lanes_end = self.chunked.clamp(x0, x0 + v.len()) - x0;
        let (lanes, rest) = v.split_at(lanes_end);
        let head = ((8 - x0 % 8) % 8).min(lanes.len());
        let (head, body) = lanes.split_at(head);
        for (k, &x) in head.iter().enumerate() {
            self.lanes[(x0 + k) % 8] += sq(x);
        }
        let chunks = body.chunks_exact(8);
        let tail = chunks.remainder();
        for c in chunks {
            for (l, &x) in self.lanes.iter_mut().zip(c) {
                *l += sq(x);
            }
        }
        for (l, &x) in self.lanes.iter_mut().zip(tail) {
            *l += sq(x);
        }
        for &x in rest {
            if let Some(r) = self.rest.get_mut(self.rest_len) {
                *r = sq(x);
                self.rest_len += 1;
            }
        }
    }

    fn total(&self) -> f64 {
        let mut sum = self.lanes.iter().sum::<f64>();
        for &r in &self.rest[..self.rest_len] {
            sum += r;
        }
        sum
    }
}

/// One pyramid level: its size, its normalisation and the reference's normalised band.
struct Level {
    width: usize,
    height: usize,
    sigma: f32,
    /// `A(y, x) = sum weight * |band(y + dy, x + dx)|`: `conv2(|band|, F2, 'same')` as (dy, dx, weight).
    kernel: Vec<(isize, isize, f32)>,
    /// The adjoint of `kernel`: the same weights at the opposite offsets.
    kernel_t: Vec<(isize, isize, f32)>,
    /// How many rows up or down `kernel` reaches.
    reach: usize,
    /// How many columns left or right `kernel` reaches.
    reach_x: usize,
    /// The count the level's squared differences are averaged over.
    count: f64,
    /// The reference's normalised band.
    reference: Vec<f32>,
}

impl Level {
    fn pixels(&self) -> usize {
        self.width * self.height
    }

    /// `sigma + conv2(|band|, F2, 'same')` along row `y` of `band` (`rows` rows, outside which it is 0), on the
    /// columns `cols`.
    fn denominator(&self, band: &[f32], rows: usize, y: usize, cols: Range<usize>, out: &mut [f32]) {
        let sigma = self.sigma;
        shifted_sum::<true>(&self.kernel, band, self.width, rows, y, &[cols], None, out, |a, _, _| a + sigma);
    }

    /// Row `y` of `band` (`rows` rows, 0 outside) normalised on the columns `cols`, its denominator as
    /// `denominator` computes it (in the same pass away from the borders): `d = v - r` (`(v, inv) =
    /// normalised(band, den)`), and with `GRAD` `q = 2 d inv` and `g = -q v`, into the whole rows `d`, `q`, `g`
    /// (`q` and `g` unused without `GRAD`); `den` is a whole row of scratch.
    #[allow(clippy::too_many_arguments)]
    fn normalise<const GRAD: bool>(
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
            pointwise::<GRAD>(
                &brow[r.clone()],
                &den[r.clone()],
                &rrow[r.clone()],
                &mut d[r.clone()],
                pick::<GRAD>(q, r.clone()),
                pick::<GRAD>(g, r),
            );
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
                1 => fused_normalise::<1, GRAD>(inner, sigma, bs, rs, ds, qs, gs),
                2 => fused_normalise::<2, GRAD>(inner, sigma, bs, rs, ds, qs, gs),
                3 => fused_normalise::<3, GRAD>(inner, sigma, bs, rs, ds, qs, gs),
                4 => fused_normalise::<4, GRAD>(inner, sigma, bs, rs, ds, qs, gs),
                _ => fused_normalise::<5, GRAD>(inner, sigma, bs, rs, ds, qs, gs),
            }
        }
    }
}

/// `d = v - r` with `(v, inv) = normalised(b, den)`, and with `GRAD` `q = 2 d inv`, `g = -q v`.
fn pointwise<const GRAD: bool>(b: &[f32], den: &[f32], r: &[f32], d: &mut [f32], q: &mut [f32], g: &mut [f32]) {
    let n = d.len();
    let (b, den, r) = (&b[..n], &den[..n], &r[..n]);
    if GRAD {
        let (q, g) = (&mut q[..n], &mut g[..n]);
        for x in 0..n {
            let (v, inv) = normalised(b[x], den[x]);
            d[x] = v - r[x];
            q[x] = 2.0 * d[x] * inv;
            g[x] = -q[x] * v;
        }
    } else {
        for x in 0..n {
            d[x] = normalised(b[x], den[x]).0 - r[x];
        }
    }
}

/// `pointwise` with `den = sigma + sum_k w_k |taps_k|` (in tap order, as `denominator` computes it) in the same
/// pass.
fn fused_normalise<const N: usize, const GRAD: bool>(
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
    normalise_block::<N, GRAD>(rows, w, sigma, b, r, d, q, g);
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn normalise_block<const N: usize, const GRAD: bool>(
    rows: [&[f32]; N],
    w: [f32; N],
    sigma: f32,
    b: &[f32],
    r: &[f32],
    d: &mut [f32],
    q: &mut [f32],
    g: &mut [f32],
) {
    let n = d.len();
    let rows: [&[f32]; N] = rows.map(|t| &t[..n]);
    let (b, r) = (&b[..n], &r[..n]);
    let den = |x: usize| {
        let mut acc = w[0] * rows[0][x].abs();
        for k in 1..N {
            acc += w[k] * rows[k][x].abs();
        }
        acc + sigma
    };
    if GRAD {
        let (q, g) = (&mut q[..n], &mut g[..n]);
        for x in 0..n {
            let (v, inv) = normalised(b[x], den(x));
            d[x] = v - r[x];
            q[x] = 2.0 * d[x] * inv;
            g[x] = -q[x] * v;
        }
    } else {
        for x in 0..n {
            d[x] = normalised(b[x], den(x)).0 - r[x];
        }
    }
}

/// How far an output of `up` applied after `down` lies from the inputs it reads (padding taps included).
fn composite_reach(down: &Taps, up: &Taps) -> usize {
    let mut reach = 0;
    for x in 0..up.outputs() {
        for &s in up.of(x).0 {
            for &t in down.of(s as usize).0 {
                reach = reach.max((t as usize).abs_diff(x));
            }
        }
    }
    reach
}

/// The operators between level `l` and level `l + 1`, per axis, and their adjoints.
struct Step {
    down_x: Taps,
    down_y: Taps,
    up_x: Taps,
    up_y: Taps,
    down_x_t: Taps,
    down_y_t: Taps,
    up_x_t: Taps,
    up_y_t: Taps,
    /// How far (rows, columns) an output of `U D` reaches among its inputs.
    reach_y: usize,
    reach_x: usize,
}

impl Step {
    fn new(width: usize, height: usize) -> Self {
        let (w2, h2) = (width.div_ceil(2), height.div_ceil(2));
        let (down_x, down_y) = (Taps::downsample(width), Taps::downsample(height));
        let (up_x, up_y) = (Taps::upsample(w2, width), Taps::upsample(h2, height));
        Self {
            reach_y: composite_reach(&down_y, &up_y),
            reach_x: composite_reach(&down_x, &up_x),

            down_x_t: down_x.transpose(width),
            down_y_t: down_y.transpose(height),
            up_x_t: up_x.transpose(w2),
            up_y_t: up_y.transpose(h2),
            down_x,
            down_y,
            up_x,
            up_y,
        }
    }
}

/// Per-call buffers, kept between calls.
struct Scratch {
    /// Low-pass images `J_l` (index 0 unused: it is the image); 1 outside the columns of `seen`.
    low: Vec<Vec<f32>>,
    /// The columns of each `low` image last computed.
    seen: Vec<Option<RowSpans>>,
    /// Per level the gradient with respect to the band, then to the low-pass image (index 0 unused: it is the
    /// caller's output).
    grad: Vec<Vec<f32>>,
    /// Per level `l + 1`, `U^T` of the gradient with respect to band `l` (index 0 unused).
    up: Vec<Vec<f32>>,
}

impl Scratch {
    fn new(levels: &[Level]) -> Self {
        let alloc =
            |v: f32| levels.iter().enumerate().map(|(l, lv)| vec![v; if l > 0 { lv.pixels() } else { 0 }]).collect();
        let seen = levels.iter().map(|_| None).collect();
        Self { low: alloc(1.0), seen, grad: alloc(0.0), up: alloc(0.0) }
    }
}

/// Where the band-pass image of a level comes from.
#[derive(Clone, Copy)]
enum Band<'a> {
    /// `L = fine - U coarse` (levels 0..4).
    Expanded { fine: &'a [f32], coarse: &'a [f32], coarse_width: usize, step: &'a Step },
    /// The last low-pass image itself (level 5).
    Low(&'a [f32]),
}

impl Band<'_> {
    /// Rows `range` (of width `width`) of the band, each row `y` at least on the columns `spans(y)` (the rest is
    /// whatever the buffer held); `window(k)` must hold the spans of the rows of `range` reading row `k` of the
    /// coarse image.
    fn rows<'s>(
        &self,
        range: Range<usize>,
        width: usize,
        spans: &dyn Fn(usize) -> &'s [Range<usize>],
        window: &dyn Fn(usize) -> &'s [Range<usize>],
    ) -> Buffer {
        let mut out = Buffer::new(range.len() * width);
        match *self {
            Band::Low(low) => out.copy_from_slice(&low[range.start * width..range.end * width]),
            Band::Expanded { fine, coarse, coarse_width, step } => {
                let y0 = range.start;
                let (ty, tx) = (&step.up_y, &step.up_x);
                expand_rows(ty, tx, coarse, coarse_width, range, width, spans, window, |y, f, lo, s| {
                    let row = &mut out[(y - y0) * width..][..width];
                    let fine = Some(&fine[y * width..][..width]);
                    ty.combine_rows_spans(y, f, lo, width, s, fine, row, |u, j, _| j - u);
                });
            }
        }
        out
    }
}

/// The columns to compute at one level.
#[derive(Clone)]
struct LevelSpans {
    /// Of the band pass's outputs (its `work` tiles).
    own: RowSpans,
    /// Of its normalised values: the outputs' within the normalisation's reach.
    normalised: RowSpans,
    /// Of its band: the normalised values' within the normalisation's reach.
    band: RowSpans,
    /// Per row of the next level, of its rows filtered along rows for the band's expansion: the band's of the
    /// rows that read it (none at the last level).
    coarse: RowSpans,
}

/// Per level, the columns a call computes; everywhere else white paper's values hold.
#[derive(Clone)]
struct Activity {
    /// Index `l >= 1`: where `J_l`, of the image or of the reference, may differ from 1.
    low: Vec<RowSpans>,
    /// The band pass: where the normalised difference, and the gradient with respect to the band, may be
    /// non-zero.
    work: Vec<LevelSpans>,
    /// Index `l + 1`: where `U^T dL_l` may be non-zero (index 0 unused).
    up: Vec<RowSpans>,
    /// Where `dJ_l` may be non-zero; and per row `k` of level `l + 1`, those of the rows of level `l` reading it
    /// through `D^T` (the last level's: none).
    fine: Vec<RowSpans>,
    fine_readers: Vec<RowSpans>,
    /// Level 0's columns that `U^T` reads for the columns of `up[1]`.
    margin: RowSpans,
}

/// Which pixels of a `width x height` plane may hold something else than white paper gives there, through the
/// operators' taps exactly (the tiles' maps, pixel by pixel).
struct Support {
    width: usize,
    height: usize,
    on: Vec<bool>,
}

impl Support {
    /// Every pixel of the active chunks of `mask`.
    fn from_chunks(mask: &RowMask) -> Self {
        let mut on = vec![false; mask.width * mask.height];
        for (y, row) in on.chunks_exact_mut(mask.width.max(1)).enumerate().take(mask.height) {
            let bits = &mask.bits[y * mask.words..][..mask.words];
            for (k, chunk) in row.chunks_mut(CHUNK).enumerate() {
                chunk.fill(bits[k / 64] >> (k % 64) & 1 == 1);
            }
        }
        Self { width: mask.width, height: mask.height, on }
    }

    fn union(&self, other: &Self) -> Self {
        Self { on: self.on.iter().zip(&other.on).map(|(&a, &b)| a | b).collect(), ..*self }
    }

    /// The pixels of the output (`width x height`) of `ty x tx` with an active source (padding taps included).
    fn through(&self, ty: &Taps, tx: &Taps, width: usize, height: usize) -> Self {
        let mut on = vec![false; width * height];
        on.par_chunks_mut(width.max(1)).enumerate().take(height).for_each(|(i, out)| {
            let mut mid = vec![false; self.width];
            for &s in ty.of(i).0 {
                for (m, &a) in mid.iter_mut().zip(&self.on[s as usize * self.width..][..self.width]) {
                    *m |= a;
                }
            }
            // Counts of active inputs before each column: an output reads one iff its span holds some.
            let mut before = Vec::with_capacity(self.width + 1);
            before.push(0u32);
            for &m in &mid {
                before.push(before[before.len() - 1] + m as u32);
            }
            for (x, o) in out.iter_mut().enumerate() {
                let (lo, hi) = tx.source_span(x..x + 1);
                *o = before[hi] > before[lo];
            }
        });
        Self { width, height, on }
    }

    /// Grown by `dy` rows and `dx` columns each side.
    fn grown(&self, dy: usize, dx: usize) -> Self {
        let (w, h) = (self.width, self.height);
        let mut on = vec![false; w * h];
        for y in 0..h {
            for s in y.saturating_sub(dy)..(y + dy + 1).min(h) {
                for x in 0..w {
                    if self.on[s * w + x] {
                        on[y * w + x.saturating_sub(dx)..y * w + (x + dx + 1).min(w)].fill(true);
                    }
                }
            }
        }
        Self { on, ..*self }
    }

    /// The chunks holding an active pixel.
    fn chunks(&self) -> RowMask {
        let mut mask = RowMask::empty(self.width, self.height);
        let words = mask.words;
        for (y, bits) in mask.bits.chunks_exact_mut(words.max(1)).enumerate().take(self.height) {
            for (k, chunk) in self.on[y * self.width..][..self.width].chunks(CHUNK).enumerate() {
                if chunk.iter().fold(false, |a, &b| a | b) {
                    bits[k / 64] |= 1 << (k % 64);
                }
            }
        }
        mask
    }
}

/// The normalised Laplacian pyramid distance (Laparra, Ballé, Berardino, Simoncelli 2016).
pub struct Nlpd {
    width: usize,
    height: usize,
    pixels: usize,
    frame_pixels: f64,
    levels: Vec<Level>,
    steps: Vec<Step>,
    /// The reference's tiles holding a value other than 1, and the columns of their rows outside the chunks
    /// holding one; `None` if the activity maps are not to be used (every tile is then computed).
    reference_tiles: Option<(TileMap, RowSpans)>,
    /// The columns to compute where the image is 1 outside those chunks (the reference's), pixel-exact.
    reference_activity: Option<Activity>,
    /// Pixels of one task of the normalisation pass (a field so that tests can put seams everywhere).
    band_task_pixels: usize,
    /// Rows of one task of the normalisation pass (0: from the thread count); the results do not depend on it.
    band_task_rows: usize,
    pool: Mutex<Vec<Scratch>>,
}

impl fmt::Debug for Nlpd {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Nlpd")
            .field("width", &self.width)
            .field("height", &self.height)
            .field("frame_pixels", &self.frame_pixels)
            .finish_non_exhaustive()
    }
}

impl Nlpd {
    /// `width x height` window of the drawing; `reference` its reference picture; `frame_pixels`: the pixel count
    /// of the whole frame the window is cut from, used instead of the window's own count when averaging at each
    /// level (so a window cut with a white margin around the drawing gives the full frame's value: outside the
    /// window both images are white and every level is 0 there). Level k averages over frame_pixels / 4^k.
    ///
    /// The module docs say how the window must be cut for that (origin on the 32-px grid, 128 px of white around
    /// the drawing). A `reference` of the wrong length is cut or padded with white; a `frame_pixels` below the
    /// window's own count (or not finite) is taken as the window's count.
    pub fn new(width: usize, height: usize, reference: &[f32], frame_pixels: f64) -> Self {
        // A size whose pixel count overflows cannot come with an image: it is taken as empty.
        let pixels = width.checked_mul(height).unwrap_or(0);
        let frame_pixels = if frame_pixels.is_finite() { frame_pixels.max(pixels as f64) } else { pixels as f64 };
        let mut nlpd = Self {
            width,
            height,
            pixels,
            frame_pixels,
            levels: Vec::new(),
            steps: Vec::new(),
            reference_tiles: None,
            reference_activity: None,
            band_task_pixels: TASK_PIXELS_BAND,
            band_task_rows: 0,
            pool: Mutex::new(Vec::new()),
        };
        if pixels == 0 {
            return nlpd;
        }
        let (mut w, mut h) = (width, height);
        for (l, filter) in DN_FILTERS.iter().enumerate() {
            let kernel: Vec<(isize, isize, f32)> =
                filter.iter().map(|&(r, c, v)| (2 - r as isize, 2 - c as isize, v)).collect();
            let kernel_t = kernel.iter().map(|&(dy, dx, v)| (-dy, -dx, v)).collect();
            let reach = kernel.iter().map(|&(dy, _, _)| dy.unsigned_abs()).max().unwrap_or(0);
            let reach_x = kernel.iter().map(|&(_, dx, _)| dx.unsigned_abs()).max().unwrap_or(0);
            let count = frame_pixels / 4f64.powi(l as i32);
            let sigma = SIGMAS[l];
            nlpd.levels.push(Level {
                width: w,
                height: h,
                sigma,
                kernel,
                kernel_t,
                reach,
                reach_x,
                count,
                reference: Vec::new(),
            });
            if l + 1 < LEVELS {
                nlpd.steps.push(Step::new(w, h));
                (w, h) = (w.div_ceil(2), h.div_ceil(2));
            }
        }
        let reference = conform(reference, pixels);
        let mut scratch = Scratch::new(&nlpd.levels);
        let bands = nlpd.pyramid(&reference, &mut scratch);
        for (l, band) in bands.iter().enumerate() {
            let level = &nlpd.levels[l];
            let (w, rows) = (level.width, (TASK_PIXELS / level.width).max(1));
            let mut target = vec![0.0f32; level.pixels()];
            target.par_chunks_mut(rows * w).enumerate().for_each(|(c, chunk)| {
                let mut den = vec![0.0f32; w];
                for (r, o) in chunk.chunks_exact_mut(w).enumerate() {
                    let y = c * rows + r;
                    level.denominator(band, level.height, y, 0..w, &mut den);
                    for ((o, &b), &n) in o.iter_mut().zip(&band[y * w..][..w]).zip(den.iter()) {
                        *o = normalised(b, n).0;
                    }
                }
            });
            nlpd.levels[l].reference = target;
        }
        nlpd.give_back(scratch);
        // The maps assume that white paper gives exactly 1 through every operator, and (see SUM_BOUND) a bounded
        // reference; the activity that the reference alone gives is kept for the calls whose image is white
        // wherever the reference is.
        let white = nlpd.steps.iter().all(|s| [&s.down_x, &s.down_y, &s.up_x, &s.up_y].into_iter().all(keeps_white));
        let bounded = nlpd.levels.iter().all(|lv| lv.reference.iter().all(|r| r.abs() <= BOUNDED));
        if white && bounded {
            let (tiles, _) = scan(&reference, &TileMap::filled(width, height, TILE, false), None);
            let chunks = row_mask(&reference, &tiles);
            nlpd.reference_activity = Some(nlpd.activity_exact(&chunks));
            let free = RowSpans::outside(&chunks, &tiles);
            nlpd.reference_tiles = Some((tiles, free));
        }
        nlpd
    }

    fn take_scratch(&self) -> Scratch {
        let cached = self.pool.lock().unwrap_or_else(|e| e.into_inner()).pop();
        cached.unwrap_or_else(|| Scratch::new(&self.levels))
    }

    fn give_back(&self, scratch: Scratch) {
        self.pool.lock().unwrap_or_else(|e| e.into_inner()).push(scratch);
    }

    /// The columns to compute for `image` (every one if the maps are off), for the value and, if `gradient`, for
    /// the gradient: the reference's if the image is 1 outside the reference's chunks holding something else,
    /// else from the tiles.
    fn activity(&self, image: &[f32], gradient: bool) -> Cow<'_, Activity> {
        let (tiles, within) = match &self.reference_tiles {
            Some((tiles, free)) => scan(image, tiles, Some(free)),
            None => (self.all_tiles(), false),
        };
        match &self.reference_activity {
            Some(act) if within => Cow::Borrowed(act),
            _ => Cow::Owned(self.activity_tiles(tiles, gradient)),
        }
    }

    /// Every tile of level 0.
    fn all_tiles(&self) -> TileMap {
        let level0 = &self.levels[0];
        TileMap::filled(level0.width, level0.height, TILE, true)
    }

    /// Row windows of the tables of a level's band pass: the outputs' own row, the normalised values' rows within
    /// the normalisation's reach, the band's within twice; per row of the next level, its rows filtered for the
    /// band's expansion: those of the rows that read it.
    fn band_windows(&self, l: usize) -> (usize, usize, impl Fn(usize) -> Range<usize> + '_) {
        let r = self.levels[l].reach;
        let coarse_rows = move |k: usize| match self.steps.get(l) {
            Some(step) => {
                let (lo, hi) = step.up_y_t.source_span(k..k + 1);
                lo.saturating_sub(2 * r)..hi + 2 * r
            }
            None => 0..0,
        };
        (r, self.levels.get(l + 1).map_or(0, |n| n.height), coarse_rows)
    }

    /// The columns of level 0 that `U^T` reads for the columns `up[1]` (none without them).
    fn up_sources(&self, up: &[RowSpans]) -> RowSpans {
        let (Some(step), Some(up)) = (self.steps.first(), up.get(1)) else {
            return RowSpans::empty();
        };
        let h = self.levels[0].height;
        let mut rows: Vec<Vec<Range<usize>>> = vec![Vec::new(); h];
        for q in 0..self.levels[1].height {
            let (lo, hi) = step.up_y_t.source_span(q..q + 1);
            for span in up.row(q) {
                let (xs, xe) = step.up_x_t.source_span(span.clone());
                for row in &mut rows[lo..hi.min(h)] {
                    row.push(xs..xe);
                }
            }
        }
        let mut spans = Vec::new();
        let index = rows
            .iter_mut()
            .map(|row| {
                row.sort_unstable_by_key(|r| r.start);
                let n = merge_spans(row);
                let start = spans.len() as u32;
                spans.extend_from_slice(&row[..n]);
                (start, spans.len() as u32)
            })
            .collect();
        RowSpans { spans, index }
    }

    /// The rows of level `l` reading row `k` of level `l + 1` through `D^T`.
    fn readers(&self, l: usize, k: usize) -> Range<usize> {
        let (lo, hi) = self.steps[l].down_y.source_span(k..k + 1);
        lo..hi
    }

    /// The activity that follows from the tiles where the image or the reference is not white.
    fn activity_tiles(&self, tiles: TileMap, gradient: bool) -> Activity {
        let lv = &self.levels;
        let window = |y: usize, k: usize| y.saturating_sub(k)..y + k + 1;
        let rows = |t: &TileMap, h: usize| RowSpans::from_tiles(&Spans::new(t, 0), h, |y| window(y, 0));
        let mut low = vec![tiles];
        for (l, step) in self.steps.iter().enumerate() {
            let next = low[l].through(&step.down_y, &step.down_x, lv[l + 1].width, lv[l + 1].height, TILE);
            low.push(next);
        }
        // Outside `work`, levels 0..4: J_l = 1 and U J_{l+1} = U D J_l = 1, the band 0, its normalised value 0
        // for both images, the gradient with respect to it 0. Level 5: the band is J_5, 1 for both images past the
        // normalisation's reach, twice (the gradient spreads back through it).
        let top = &lv[LEVELS - 1];
        let work: Vec<TileMap> = (0..LEVELS)
            .map(|l| match self.steps.get(l) {
                Some(step) => low[l].grown(step.reach_y, step.reach_x),
                None => low[l].grown(2 * top.reach, 2 * top.reach_x),
            })
            .collect();
        let (mut up, mut fine, mut fine_readers) = (Vec::new(), Vec::new(), Vec::new());
        if gradient {
            let mut down = work[LEVELS - 1].clone();
            fine.push(rows(&down, top.height));
            fine_readers.push(RowSpans::empty());
            for (l, step) in self.steps.iter().enumerate().rev() {
                let (w2, h2) = (lv[l + 1].width, lv[l + 1].height);
                let up_tiles = work[l].through(&step.up_y_t, &step.up_x_t, w2, h2, TILE);
                let coarse = down.union(&up_tiles);
                up.push(rows(&up_tiles, h2));
                let (w, h) = (lv[l].width, lv[l].height);
                down = work[l].union(&coarse.through(&step.down_y_t, &step.down_x_t, w, h, TILE));
                let spans = Spans::new(&down, 0);
                fine.push(RowSpans::from_tiles(&spans, h, |y| window(y, 0)));
                fine_readers.push(RowSpans::from_tiles(&spans, h2, |k| self.readers(l, k)));
            }
            up.push(RowSpans::empty());
            up.reverse();
            fine.reverse();
            fine_readers.reverse();
        }
        let work = work
            .iter()
            .enumerate()
            .map(|(l, t)| {
                let (h, rx) = (lv[l].height, lv[l].reach_x);
                let (r, next, coarse_rows) = self.band_windows(l);
                let (own, normalised, band) = (Spans::new(t, 0), Spans::new(t, rx), Spans::new(t, 2 * rx));
                LevelSpans {
                    own: RowSpans::from_tiles(&own, h, |y| window(y, 0)),
                    normalised: RowSpans::from_tiles(&normalised, h, |y| window(y, r)),
                    band: RowSpans::from_tiles(&band, h, |y| window(y, 2 * r)),
                    coarse: RowSpans::from_tiles(&band, next, coarse_rows),
                }
            })
            .collect();
        let low = low.iter().zip(lv).map(|(t, level)| rows(t, level.height)).collect();
        let margin = self.up_sources(&up);
        Activity { low, work, up, fine, fine_readers, margin }
    }

    /// The activity, pixel-exact, that follows from the chunks where the image or the reference is not white.
    fn activity_exact(&self, chunks: &RowMask) -> Activity {
        let lv = &self.levels;
        let window = |y: usize, k: usize| y.saturating_sub(k)..y + k + 1;
        let rows = |p: &Support| RowSpans::from_mask(&p.chunks(), p.height, |y| window(y, 0), 0);
        let mut low = vec![Support::from_chunks(chunks)];
        for (l, step) in self.steps.iter().enumerate() {
            let next = low[l].through(&step.down_y, &step.down_x, lv[l + 1].width, lv[l + 1].height);
            low.push(next);
        }
        // As `activity_tiles`; the band of levels 0..4 is 0 unless J_l or U J_{l+1} differs from 1.
        let top = &lv[LEVELS - 1];
        let work: Vec<Support> = (0..LEVELS)
            .map(|l| match self.steps.get(l) {
                Some(step) => low[l].union(&low[l + 1].through(&step.up_y, &step.up_x, lv[l].width, lv[l].height)),
                None => low[l].grown(2 * top.reach, 2 * top.reach_x),
            })
            .collect();
        let mut down = work[LEVELS - 1].union(&work[LEVELS - 1]);
        let (mut up, mut fine, mut fine_readers) = (vec![], vec![rows(&down)], vec![RowSpans::empty()]);
        for (l, step) in self.steps.iter().enumerate().rev() {
            let (w2, h2) = (lv[l + 1].width, lv[l + 1].height);
            let up_pixels = work[l].through(&step.up_y_t, &step.up_x_t, w2, h2);
            let coarse = down.union(&up_pixels);
            up.push(rows(&up_pixels));
            down = work[l].union(&coarse.through(&step.down_y_t, &step.down_x_t, lv[l].width, lv[l].height));
            let mask = down.chunks();
            fine.push(RowSpans::from_mask(&mask, lv[l].height, |y| window(y, 0), 0));
            fine_readers.push(RowSpans::from_mask(&mask, h2, |k| self.readers(l, k), 0));
        }
        up.push(RowSpans::empty());
        up.reverse();
        fine.reverse();
        fine_readers.reverse();
        let work = work
            .iter()
            .enumerate()
            .map(|(l, p)| {
                let (h, rx) = (lv[l].height, lv[l].reach_x);
                let (r, next, coarse_rows) = self.band_windows(l);
                let mask = p.chunks();
                LevelSpans {
                    own: RowSpans::from_mask(&mask, h, |y| window(y, 0), 0),
                    normalised: RowSpans::from_mask(&mask, h, |y| window(y, r), rx),
                    band: RowSpans::from_mask(&mask, h, |y| window(y, 2 * r), 2 * rx),
                    coarse: RowSpans::from_mask(&mask, next, coarse_rows, 2 * rx),
                }
            })
            .collect();
        let low = low.iter().map(rows).collect();
        let margin = self.up_sources(&up);
        Activity { low, work, up, fine, fine_readers, margin }
    }

    /// The low-pass images `J_1..J_5` of `image` into `s`, on the columns of `act` (elsewhere they are 1).
    fn lowpass(&self, image: &[f32], s: &mut Scratch, act: &Activity) {
        for (l, step) in self.steps.iter().enumerate() {
            let (w, w2) = (self.levels[l].width, self.levels[l + 1].width);
            let (lower, upper) = s.low.split_at_mut(l + 1);
            let fine: &[f32] = if l == 0 { image } else { &lower[l] };
            let out = &mut upper[0];
            let spans = &act.low[l + 1];
            // Columns computed last time and maybe not now go back to white first.
            let seen = &mut s.seen[l + 1];
            if seen.as_ref() != Some(spans) {
                if let Some(seen) = seen.as_ref() {
                    for (y, row) in out.chunks_exact_mut(w2).enumerate() {
                        for r in seen.row(y) {
                            row[r.clone()].fill(1.0);
                        }
                    }
                }
                *seen = Some(spans.clone());
            }
            columns_first(&step.down_y, &step.down_x, fine, w, out, w2, spans, true, |_, _, _| {});
        }
    }

    /// Where band `l` comes from, once `s` holds the low-pass images of `image`.
    fn band<'a>(&'a self, l: usize, image: &'a [f32], s: &'a Scratch) -> Band<'a> {
        if l + 1 == LEVELS {
            return Band::Low(&s.low[l]);
        }
        let fine = if l == 0 { image } else { &s.low[l] };
        Band::Expanded { fine, coarse: &s.low[l + 1], coarse_width: self.levels[l + 1].width, step: &self.steps[l] }
    }

    /// The whole pyramid of `image`: its bands, level by level (every tile computed).
    fn pyramid(&self, image: &[f32], s: &mut Scratch) -> Vec<Vec<f32>> {
        let all = self.activity_tiles(self.all_tiles(), false);
        self.lowpass(image, s, &all);
        (0..LEVELS)
            .map(|l| {
                let level = &self.levels[l];
                let whole = 0..level.width;
                let whole = std::slice::from_ref(&whole);
                self.band(l, image, s).rows(0..level.height, level.width, &|_| whole, &|_| whole).to_vec()
            })
            .collect()
    }

    /// Level `l`: the sum of squared differences of the normalised bands, and with `grad`, the unscaled gradient
    /// with respect to the band, `q + sign(band) * F2^T g` (`q = 2 d / den`, `g = -q Y`, `d = Y - Y_reference`),
    /// computed on the columns of `spans` (0 elsewhere: `grad.out` is written whole), and `U^T` of it on the columns
    /// of `grad.up`. Rows are shared among tasks, each computing the few rows around its own that the
    /// normalisation reads; the sum is taken row by row, then over the rows of `band_task_pixels` tasks, then over
    /// those.
    fn band_pass(
        &self,
        l: usize,
        band: Band<'_>,
        grad: Option<GradOut<'_>>,
        spans: &LevelSpans,
        lazy: Option<&RowSpans>,
    ) -> f64 {
        let level = &self.levels[l];
        let (w, h, reach) = (level.width, level.height, level.reach);
        // Rows of a task: an even count (a task's outputs of U^T are rows `y0 / 2..y1 / 2`).
        let rows = match self.band_task_rows {
            0 => h.div_ceil(6 * rayon::current_num_threads()).max(32),
            n => n,
        }
        .next_multiple_of(2);
        // The columns of each row to compute: the outputs on the row's tiles; the normalised values where the
        // outputs of the rows within `reach` read them; the band where those read it.
        let own = |y: usize| spans.own.row(y);
        let normalised_cols = |y: usize| spans.normalised.row(y);
        let band_cols = |y: usize| spans.band.row(y);
        let band_window = |k: usize| spans.coarse.row(k);
        let up = grad.as_ref().and_then(|g| g.up.as_ref().map(|u| (u.1, u.2)));
        // Whether U^T row `q` reads rows of task `q / (rows / 2)` only (computed by the task).
        let inside = |q: usize, (_, step): (&RowSpans, &Step)| {
            let (lo, hi) = step.up_y_t.source_span(q..q + 1);
            let y0 = q / (rows / 2) * rows;
            lo >= y0 && hi <= (y0 + rows).min(h)
        };
        let task = |c: usize, out: Option<&mut [f32]>, ut: Option<&mut [f32]>, sums: &mut [f64]| {
            let (y0, y1) = (c * rows, ((c + 1) * rows).min(h));
            // Normalised rows needed: the task's own, and for the gradient `reach` more each side for F2^T;
            // band rows: `reach` more again for the denominators.
            let halo = if out.is_some() { reach } else { 0 };
            let (n0, n1) = (y0.saturating_sub(halo), (y1 + halo).min(h));
            let (b0, b1) = (n0.saturating_sub(reach), (n1 + reach).min(h));
            sums.fill(0.0);
            if (b0..b1).all(|y| band_cols(y).is_empty()) {
                if let Some(out) = out {
                    for (y, row) in (y0..y1).zip(out.chunks_exact_mut(w)) {
                        match lazy {
                            Some(margin) => margin.row(y).iter().for_each(|r| row[r.clone()].fill(0.0)),
                            None => row.fill(0.0),
                        }
                    }
                }
                if let Some(ut) = ut {
                    ut.fill(0.0);
                }
                return;
            }
            let local = band.rows(b0..b1, w, &band_cols, &band_window);
            let (band, rows_b) = (&local[..], b1 - b0);
            let mut den = Buffer::new(w);
            let mut d = Buffer::new(w);
            let Some(out) = out else {
                for y in y0..y1 {
                    let spans = own(y);
                    if spans.is_empty() {
                        continue;
                    }
                    let rrow = &level.reference[y * w..][..w];
                    let mut row_sum = RowSum::new(w);
                    level.normalise::<false>(band, rows_b, y - b0, spans, rrow, &mut d, &mut [], &mut [], &mut den);
                    for s in spans {
                        row_sum.add(s.start, &d[s.clone()]);
                    }
                    sums[y - y0] = row_sum.total();
                }
                return;
            };
            let mut g = Buffer::new((n1 - n0) * w);
            let mut spare = Buffer::new(w);
            for y in n0..n1 {
                let spans = normalised_cols(y);
                if spans.is_empty() {
                    continue;
                }
                let rrow = &level.reference[y * w..][..w];
                let grow = &mut g[(y - n0) * w..][..w];
                // A row of the task's own takes `q` into its output (outside its own columns, overwritten below);
                // a row around them into a spare row.
                let mine = (y0..y1).contains(&y);
                let qrow = if mine { &mut out[(y - y0) * w..][..w] } else { &mut spare[..] };
                level.normalise::<true>(band, rows_b, y - b0, spans, rrow, &mut d, qrow, grow, &mut den);
                if mine {
                    let mut row_sum = RowSum::new(w);
                    for s in own(y) {
                        row_sum.add(s.start, &d[s.clone()]);
                    }
                    sums[y - y0] = row_sum.total();
                }
            }
            for y in y0..y1 {
                let orow = &mut out[(y - y0) * w..][..w];
                let lrow = &local[(y - b0) * w..][..w];
                let (g, n) = (&g, n1 - n0);
                shifted_sum::<false>(&level.kernel_t, g, w, n, y - n0, own(y), Some(lrow), orow, |a, b, o| {
                    o + sign(b) * a
                });
                // 0 elsewhere, or where U^T reads it only (the rest is left to `rows_first`).
                match lazy {
                    Some(margin) => split_spans(margin.row(y), own(y), |r, mine| {
                        if !mine {
                            orow[r].fill(0.0);
                        }
                    }),
                    None => gaps(own(y), w, |r| orow[r].fill(0.0)),
                }
            }
            if let (Some(ut), Some(up)) = (ut, up) {
                let w2 = self.levels[l + 1].width;
                for (k, row) in ut.chunks_exact_mut(w2).enumerate() {
                    let q = y0 / 2 + k;
                    if inside(q, up) {
                        up_transposed(up.1, q, out, y0, w, up.0.row(q), &mut den, row);
                    }
                }
            }
        };
        let sum_rows = (self.band_task_pixels / w).max(1);
        let mut sums = vec![0.0f64; h];
        match grad {
            None => sums
                .par_chunks_mut(rows)
                .with_min_len(min_len(w * h))
                .enumerate()
                .for_each(|(c, s)| task(c, None, None, s)),
            Some(GradOut { out, up: None }) => out
                .par_chunks_mut(rows * w)
                .zip(sums.par_chunks_mut(rows))
                .with_min_len(min_len(w * h))
                .enumerate()
                .for_each(|(c, (out, s))| task(c, Some(out), None, s)),
            Some(GradOut { out, up: Some((ut, spans_up, step)) }) => {
                let w2 = self.levels[l + 1].width;
                out.par_chunks_mut(rows * w)
                    .zip(ut.par_chunks_mut(rows / 2 * w2))
                    .zip(sums.par_chunks_mut(rows))
                    .with_min_len(min_len(w * h))
                    .enumerate()
                    .for_each(|(c, ((out, ut), s))| task(c, Some(out), Some(ut), s));
                // The rows of U^T that read two tasks' rows.
                let mut column = Buffer::new(w);
                for (q, row) in ut.chunks_exact_mut(w2).enumerate() {
                    if !inside(q, (spans_up, step)) {
                        up_transposed(step, q, out, 0, w, spans_up.row(q), &mut column, row);
                    }
                }
            }
        }
        // The sums of the tasks of `sum_rows` rows, in order, then their sum.
        let partials: Vec<f64> = sums.chunks(sum_rows).map(|s| s.iter().fold(0.0, |a, &v| a + v)).collect();
        partials.iter().sum()
    }

    /// The distance of `image` (`pixels` values), and its gradient into `grad` (same length) if asked.
    fn evaluate(&self, image: &[f32], grad: Option<&mut [f32]>) -> f64 {
        // On a thread of the pool (its parallel loops then start there, not each from outside).
        rayon::scope(|_| self.evaluate_here(image, grad))
    }

    fn evaluate_here(&self, image: &[f32], grad: Option<&mut [f32]>) -> f64 {
        let act = self.activity(image, grad.is_some());
        let mut grad = grad;
        match self.evaluate_on(image, grad.as_deref_mut(), &act, self.reference_tiles.is_some()) {
            Some(distance) => distance,
            None => {
                let dense = self.activity_tiles(self.all_tiles(), grad.is_some());
                self.evaluate_on(image, grad, &dense, false).unwrap_or(f64::NAN)
            }
        }
    }

    /// `evaluate` on the columns of `act`; with `check`, `None` (and no gradient) if a level's sum is past
    /// `SUM_BOUND` or not finite.
    fn evaluate_on(&self, image: &[f32], mut grad: Option<&mut [f32]>, act: &Activity, check: bool) -> Option<f64> {
        let mut s = self.take_scratch();
        self.lowpass(image, &mut s, act);
        let mut gs = std::mem::take(&mut s.grad);
        let mut ut = std::mem::take(&mut s.up);
        let mut sums = [0.0f64; LEVELS];
        for (l, sum) in sums.iter_mut().enumerate() {
            let out = match grad.as_deref_mut() {
                Some(g) if l == 0 => Some(g),
                Some(_) => Some(&mut gs[l][..]),
                None => None,
            };
            let grad_out = out.map(|out| GradOut {
                out,
                up: self.steps.get(l).map(|step| (&mut ut[l + 1][..], &act.up[l + 1], step)),
            });
            let lazy = (l == 0 && grad_out.is_some()).then_some(&act.margin);
            *sum = self.band_pass(l, self.band(l, image, &s), grad_out, &act.work[l], lazy);
        }
        if check && !sums.iter().all(|&sum| sum <= SUM_BOUND) {
            s.grad = gs;
            s.up = ut;
            self.give_back(s);
            return None;
        }
        let distance =
            sums.iter().zip(&self.levels).map(|(&sum, lv)| (sum / lv.count).sqrt()).sum::<f64>() / LEVELS as f64;
        if let Some(grad) = grad {
            // d distance / d sum_b = 1 / (LEVELS * 2 sqrt(sum_b * count_b)); 0 (a subgradient) where sum_b = 0.
            let scale = |l: usize| {
                let sum = sums[l];
                if sum > 0.0 { (1.0 / (2.0 * LEVELS as f64 * (sum * self.levels[l].count).sqrt())) as f32 } else { 0.0 }
            };
            // Outside its columns, `U^T dL_l` is 0 and `dJ_{l+1} - c U^T dL_l` is `dJ_{l+1}`, and outside `fine`,
            // `dJ_l` is 0, provided `c * 0 = 0`: not for an infinite `c`, every column is then computed.
            let dense;
            let dense_adjoint = !(0..LEVELS).all(|l| scale(l).is_finite());
            // Level 0's output: its band pass's own columns, and 0 where U^T reads; the rest is 0.
            let own0 = &act.work[0].own;
            let act = if dense_adjoint {
                for (y, row) in grad.chunks_exact_mut(self.levels[0].width).enumerate() {
                    gaps(own0.row(y), row.len(), |r| row[r].fill(0.0));
                }
                dense = self.activity_tiles(self.all_tiles(), true);
                &dense
            } else {
                act
            };
            let top = scale(LEVELS - 1);
            gs[LEVELS - 1].iter_mut().for_each(|g| *g *= top);
            for (l, step) in self.steps.iter().enumerate().rev() {
                let (w, w2, c) = (self.levels[l].width, self.levels[l + 1].width, scale(l));
                let (lower, upper) = gs.split_at_mut(l + 1);
                let fine: &mut [f32] = if l == 0 { &mut *grad } else { &mut lower[l] };
                let coarse = &mut upper[0];
                // `fine` holds dL_l / c; L_l = J_l - U J_{l+1} and J_{l+1} = D J_l, so
                // dJ_l = dL_l + D^T (dJ_{l+1} - U^T dL_l).
                if dense_adjoint {
                    columns_first(
                        &step.up_y_t,
                        &step.up_x_t,
                        fine,
                        w,
                        coarse,
                        w2,
                        &act.up[l + 1],
                        false,
                        |r, o, span| {
                            for (o, &u) in o[span.clone()].iter_mut().zip(&r[span]) {
                                *o -= c * u;
                            }
                        },
                    );
                } else {
                    let (ut, spans) = (&ut[l + 1], &act.up[l + 1]);
                    let rows = (TASK_PIXELS / w2).max(1);
                    let min = min_len(coarse.len());
                    coarse
                        .par_chunks_mut(rows * w2)
                        .zip(ut.par_chunks(rows * w2))
                        .with_min_len(min)
                        .enumerate()
                        .for_each(|(k, (o, u))| {
                            for (r, (o, u)) in o.chunks_exact_mut(w2).zip(u.chunks_exact(w2)).enumerate() {
                                for span in spans.row(k * rows + r) {
                                    for (o, &u) in o[span.clone()].iter_mut().zip(&u[span.clone()]) {
                                        *o -= c * u;
                                    }
                                }
                            }
                        });
                }
                let written = (l == 0 && !dense_adjoint).then_some(own0);
                rows_first(step, coarse, w2, fine, w, &act.fine[l], &act.fine_readers[l], written, c);
            }
        }
        s.grad = gs;
        s.up = ut;
        self.give_back(s);
        Some(distance)
    }
}

/// Row `q` of `U^T fine` (`fine` holding rows `first..` of width `w`) on the columns `spans`, into `out` (a whole
/// row); `column` is a whole row of scratch of the fine width.
#[allow(clippy::too_many_arguments)]
fn up_transposed(
    step: &Step,
    q: usize,
    fine: &[f32],
    first: usize,
    w: usize,
    spans: &[Range<usize>],
    column: &mut [f32],
    out: &mut [f32],
) {
    for span in spans {
        let (lo, hi) = step.up_x_t.source_span(span.clone());
        step.up_y_t.combine_rows_in(q, fine, first, w, lo..hi, column);
        step.up_x_t.apply_in(column, out, span.clone());
    }
}

/// Where the band pass of a level writes the gradient with respect to the band: `out`, and for levels 0..4,
/// `U^T out` on the columns of the spans, the operators of the step.
struct GradOut<'a> {
    out: &'a mut [f32],
    up: Option<(&'a mut [f32], &'a RowSpans, &'a Step)>,
}

/// `fine = c fine + D^T coarse` on the columns of `active` (`readers`: per row of `coarse`, those of the rows
/// reading it), rows filtered first. With `written`, `fine` holds values on those columns only (0 elsewhere, not
/// read), and is written whole.
#[allow(clippy::too_many_arguments)]
fn rows_first(
    step: &Step,
    coarse: &[f32],
    w2: usize,
    fine: &mut [f32],
    w: usize,
    active: &RowSpans,
    readers: &RowSpans,
    written: Option<&RowSpans>,
    c: f32,
) {
    if w == 0 || w2 == 0 {
        return;
    }
    let rows = (TASK_PIXELS_ROWS_FIRST / w).max(1);
    let (ty, tx) = (&step.down_y_t, &step.down_x_t);
    let min = min_len(fine.len());
    fine.par_chunks_mut(rows * w).with_min_len(min).enumerate().for_each(|(k, chunk)| {
        let y0 = k * rows;
        let range = y0..y0 + chunk.len() / w;
        if written.is_some() {
            for (y, o) in range.clone().zip(chunk.chunks_exact_mut(w)) {
                gaps(active.row(y), w, |r| o[r].fill(0.0));
            }
        }
        let (mut inside, mut outside) = (Vec::new(), Vec::new());
        expand_rows(ty, tx, coarse, w2, range, w, &|y| active.row(y), &|k| readers.row(k), |y, f, lo, s| {
            let o = &mut chunk[(y - y0) * w..][..w];
            match written {
                None => ty.combine_rows_spans(y, f, lo, w, s, None, o, |d, _, o| c * o + d),
                Some(written) => {
                    inside.clear();
                    outside.clear();
                    split_spans(s, written.row(y), |r, mine| if mine { inside.push(r) } else { outside.push(r) });
                    ty.combine_rows_spans(y, f, lo, w, &inside, None, o, |d, _, o| c * o + d);
                    ty.combine_rows_spans(y, f, lo, w, &outside, None, o, |d, _, _| c * 0.0 + d);
                }
            }
        });
    });
}

/// `image` cut or padded with white to `pixels` values.
fn conform(image: &[f32], pixels: usize) -> Vec<f32> {
    let mut out = image[..image.len().min(pixels)].to_vec();
    out.resize(pixels, 1.0);
    out
}

impl Perceptual for Nlpd {
    fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// An `image` of the wrong length is cut or padded with white.
    fn distance(&self, image: &[f32]) -> f64 {
        if self.levels.is_empty() {
            return 0.0;
        }
        let pixels = self.pixels;
        if image.len() == pixels { self.evaluate(image, None) } else { self.evaluate(&conform(image, pixels), None) }
    }

    /// An `image` of the wrong length is cut or padded with white; entries of `grad` that match no pixel are 0.
    fn distance_and_gradient(&self, image: &[f32], grad: &mut [f32]) -> f64 {
        let pixels = self.pixels;
        if self.levels.is_empty() {
            grad.fill(0.0);
            return 0.0;
        }
        if image.len() == pixels && grad.len() == pixels {
            return self.evaluate(image, Some(grad));
        }
        let mut inner = vec![0.0f32; pixels];
        let value = self.evaluate(&conform(image, pixels), Some(&mut inner));
        let known = pixels.min(image.len()).min(grad.len());
        grad[..known].copy_from_slice(&inner[..known]);
        grad[known..].fill(0.0);
        value
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `NLP_dist.m` transcribed literally, in `f64`: padded arrays, 2-D filters, `conv2` 'full' then its central
    /// part; the mean at level `k` over `frame / 4^k`.
    mod matlab {
        use super::super::{DN_FILTERS, FILTER, LEVELS, SIGMAS, mirror};

        #[derive(Clone)]
        pub struct Plane {
            pub v: Vec<f64>,
            pub w: usize,
            pub h: usize,
        }

        impl Plane {
            fn at(&self, y: usize, x: usize) -> f64 {
                self.v[y * self.w + x]
            }

            fn from_fn(w: usize, h: usize, f: impl Fn(usize, usize) -> f64) -> Self {
                Self { v: (0..h).flat_map(|y| (0..w).map(move |x| (y, x))).map(|(y, x)| f(y, x)).collect(), w, h }
            }
        }

        fn f2(ky: usize, kx: usize) -> f64 {
            f64::from(FILTER[ky]) * f64::from(FILTER[kx])
        }

        /// `imfilter(I, f'*f, 'symmetric')`, or with zero padding.
        fn imfilter(i: &Plane, symmetric: bool) -> Plane {
            Plane::from_fn(i.w, i.h, |y, x| {
                let mut sum = 0.0;
                for ky in 0..5 {
                    for kx in 0..5 {
                        let (sy, sx) = (y as isize + ky as isize - 2, x as isize + kx as isize - 2);
                        if symmetric {
                            sum += f2(ky, kx) * i.at(mirror(sy, i.h), mirror(sx, i.w));
                        } else if sy >= 0 && sx >= 0 && (sy as usize) < i.h && (sx as usize) < i.w {
                            sum += f2(ky, kx) * i.at(sy as usize, sx as usize);
                        }
                    }
                }
                sum
            })
        }

        fn downsample(j: &Plane) -> Plane {
            let r = imfilter(j, true);
            Plane::from_fn(j.w.div_ceil(2), j.h.div_ceil(2), |y, x| r.at(2 * y, 2 * x))
        }

        fn upsample(i: &Plane, odd: (usize, usize)) -> Plane {
            let padded = Plane::from_fn(i.w + 2, i.h + 2, |y, x| {
                i.at(y.saturating_sub(1).min(i.h - 1), x.saturating_sub(1).min(i.w - 1))
            });
            let (r, c) = (2 * padded.h, 2 * padded.w);
            let z =
                Plane::from_fn(c, r, |y, x| if y % 2 == 0 && x % 2 == 0 { 4.0 * padded.at(y / 2, x / 2) } else { 0.0 });
            let f = imfilter(&z, false);
            Plane::from_fn(c - 4 - odd.0, r - 4 - odd.1, |y, x| f.at(y + 2, x + 2))
        }

        /// The bands of `laplacian_pyramid_s` and their normalised values.
        pub fn nlp(image: &[f64], w: usize, h: usize) -> (Vec<Plane>, Vec<Plane>) {
            let mut j = Plane { v: image.to_vec(), w, h };
            let mut bands = Vec::new();
            for _ in 0..LEVELS - 1 {
                let i = downsample(&j);
                let up = upsample(&i, (2 * i.w - j.w, 2 * i.h - j.h));
                bands.push(Plane { v: j.v.iter().zip(&up.v).map(|(a, b)| a - b).collect(), w: j.w, h: j.h });
                j = i;
            }
            bands.push(j);
            let normalised = bands
                .iter()
                .enumerate()
                .map(|(l, p)| {
                    let mut k = [[0.0f64; 5]; 5];
                    for &(r, c, v) in DN_FILTERS[l] {
                        k[r][c] = f64::from(v);
                    }
                    Plane::from_fn(p.w, p.h, |oy, ox| {
                        let (fy, fx) = (oy + 2, ox + 2);
                        let mut a = 0.0;
                        for sy in fy.saturating_sub(4)..=fy.min(p.h - 1) {
                            for sx in fx.saturating_sub(4)..=fx.min(p.w - 1) {
                                a += p.at(sy, sx).abs() * k[fy - sy][fx - sx];
                            }
                        }
                        p.at(oy, ox) / (f64::from(SIGMAS[l]) + a)
                    })
                })
                .collect();
            (normalised, bands)
        }

        pub fn distance(a: &[Plane], b: &[Plane], frame: f64) -> f64 {
            a.iter()
                .zip(b)
                .enumerate()
                .map(|(l, (p, q))| {
                    let sum: f64 = p.v.iter().zip(&q.v).map(|(a, b)| (a - b) * (a - b)).sum();
                    (sum / (frame / 4f64.powi(l as i32))).sqrt()
                })
                .sum::<f64>()
                / LEVELS as f64
        }
    }

    /// A small deterministic generator (xorshift64*), uniform in [0, 1).
    struct Rng(u64);

    impl Rng {
        fn next(&mut self) -> f32 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            ((self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 40) as f32) / (1u64 << 24) as f32
        }

        fn below(&mut self, n: usize) -> usize {
            ((self.next() * n as f32) as usize).min(n.saturating_sub(1))
        }
    }

    /// A segment of grey `value`, `thickness` px wide, from `a` to `b` (pixel centres at half-integers).
    fn stroke(image: &mut [f32], w: usize, a: (f32, f32), b: (f32, f32), thickness: f32, value: f32) {
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let len2 = (dx * dx + dy * dy).max(1e-6);
        for (p, v) in image.iter_mut().enumerate() {
            let (px, py) = ((p % w) as f32 + 0.5 - a.0, (p / w) as f32 + 0.5 - a.1);
            let t = ((px * dx + py * dy) / len2).clamp(0.0, 1.0);
            if (px - t * dx).hypot(py - t * dy) <= thickness / 2.0 {
                *v = value;
            }
        }
    }

    /// Grey noise in [0.3, 1] with `strokes` dark random strokes (none on an image narrower than 8 px, which they
    /// would flatten, and flat regions are the kink of `|band|`).
    fn noisy(rng: &mut Rng, w: usize, h: usize, strokes: usize) -> Vec<f32> {
        let mut image: Vec<f32> = (0..w * h).map(|_| 0.3 + 0.7 * rng.next()).collect();
        for _ in 0..if w.min(h) < 8 { 0 } else { strokes } {
            let a = (rng.next() * w as f32, rng.next() * h as f32);
            let b = (rng.next() * w as f32, rng.next() * h as f32);
            let (thickness, value) = (1.0 + 2.0 * rng.next(), 0.1 * rng.next());
            stroke(&mut image, w, a, b, thickness, value);
        }
        image
    }

    /// A random reference and a random image with a few strokes.
    fn pair(rng: &mut Rng, w: usize, h: usize) -> (Vec<f32>, Vec<f32>) {
        (noisy(rng, w, h, 2), noisy(rng, w, h, 4))
    }

    fn gradient(nlpd: &Nlpd, image: &[f32]) -> (f64, Vec<f32>) {
        let mut g = vec![f32::NAN; image.len()];
        let v = nlpd.distance_and_gradient(image, &mut g);
        (v, g)
    }

    /// Compares `grad` with central differences of the `f64` transcription at up to `count` random pixels, each
    /// moved by ±1e-5; a pixel whose step moves a band coefficient across the kink of `|.|` is skipped. Returns
    /// the number of pixels compared, or the first disagreement.
    fn check_gradient(
        nlpd: &Nlpd,
        reference: &[f32],
        image: &[f32],
        grad: &[f32],
        count: usize,
        rng: &mut Rng,
    ) -> Result<usize, String> {
        let (w, h) = nlpd.size();
        let step = 1e-5;
        let wide = |v: &[f32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>();
        let (target, _) = matlab::nlp(&wide(reference), w, h);
        let signs = |bands: &[matlab::Plane]| -> Vec<i8> {
            bands.iter().flat_map(|b| b.v.iter().map(|&v| (v > 0.0) as i8 - (v < 0.0) as i8)).collect()
        };
        let base = wide(image);
        let base_signs = signs(&matlab::nlp(&base, w, h).1);
        let largest = grad.iter().fold(0.0f64, |m, &g| m.max(f64::from(g).abs()));
        let mut pixels: Vec<usize> = (0..image.len()).collect();
        for k in 0..count.min(pixels.len()) {
            let pick = k + rng.below(pixels.len() - k);
            pixels.swap(k, pick);
        }
        pixels.truncate(count);
        let mut compared = 0;
        for p in pixels {
            let moved = |by: f64| {
                let mut x = base.clone();
                x[p] += by;
                matlab::nlp(&x, w, h)
            };
            let (plus, minus) = (moved(step), moved(-step));
            if signs(&plus.1) != base_signs || signs(&minus.1) != base_signs {
                continue;
            }
            let frame = nlpd.frame_pixels;
            let fd =
                (matlab::distance(&plus.0, &target, frame) - matlab::distance(&minus.0, &target, frame)) / (2.0 * step);
            let analytic = f64::from(grad[p]);
            if (fd - analytic).abs() > 1e-3 * fd.abs().max(analytic.abs()) + 1e-6 * largest {
                return Err(format!("pixel {p}: finite difference {fd:e}, analytic {analytic:e}"));
            }
            compared += 1;
        }
        Ok(compared)
    }

    #[test]
    fn follows_the_matlab_reference() {
        let mut rng = Rng(9);
        for (w, h) in [(23, 17), (16, 9), (1, 1), (2, 3), (1, 6), (37, 2), (70, 41)] {
            let (reference, image) = pair(&mut rng, w, h);
            let frame = (w * h) as f64 * 1.5;
            let fast = Nlpd::new(w, h, &reference, frame).distance(&image);
            let wide = |v: &[f32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>();
            let slow =
                matlab::distance(&matlab::nlp(&wide(&image), w, h).0, &matlab::nlp(&wide(&reference), w, h).0, frame);
            assert!(((fast - slow) / slow).abs() < 1e-5, "{w}x{h}: {fast} vs {slow}");
        }
    }

    #[test]
    fn identical_images_give_zero() {
        let mut rng = Rng(7);
        for (w, h) in [(1, 1), (1, 7), (7, 1), (2, 3), (23, 17), (65, 33)] {
            let (reference, _) = pair(&mut rng, w, h);
            let nlpd = Nlpd::new(w, h, &reference, (w * h) as f64);
            let (v, g) = gradient(&nlpd, &reference);
            assert_eq!(v, 0.0, "{w}x{h}");
            assert_eq!(nlpd.distance(&reference), 0.0, "{w}x{h}");
            assert!(g.iter().all(|&g| g == 0.0), "{w}x{h}");
        }
    }

    #[test]
    fn gradient_matches_finite_differences() {
        let mut rng = Rng(42);
        for (w, h) in [(23, 17), (40, 33), (5, 3), (1, 9), (2, 2)] {
            let (reference, image) = pair(&mut rng, w, h);
            let nlpd = Nlpd::new(w, h, &reference, (w * h) as f64 * 1.3);
            let (v, g) = gradient(&nlpd, &image);
            assert!(v > 0.0);
            let compared =
                check_gradient(&nlpd, &reference, &image, &g, 30, &mut rng).unwrap_or_else(|e| panic!("{w}x{h}: {e}"));
            assert!(compared >= (w * h).min(30) * 2 / 3, "{w}x{h}: only {compared} pixels away from the kink");
        }
    }

    #[test]
    fn finite_differences_catch_a_wrong_adjoint() {
        let mut rng = Rng(5);
        let (w, h) = (23, 17);
        let (reference, image) = pair(&mut rng, w, h);
        let frame = (w * h) as f64;
        let mut flipped = Nlpd::new(w, h, &reference, frame);
        for tap in &mut flipped.levels[1].kernel_t {
            tap.2 = -tap.2;
        }
        let (_, g) = gradient(&flipped, &image);
        assert!(check_gradient(&flipped, &reference, &image, &g, 30, &mut rng).is_err());
        let mut swapped = Nlpd::new(w, h, &reference, frame);
        swapped.steps[2].down_y_t = Taps::upsample(3, 5);
        let (_, g) = gradient(&swapped, &image);
        assert!(check_gradient(&swapped, &reference, &image, &g, 30, &mut rng).is_err());
    }

    #[test]
    fn distance_grows_as_a_stroke_fades() {
        let (w, h) = (96, 64);
        let line = |value: f32| {
            let mut image = vec![1.0f32; w * h];
            stroke(&mut image, w, (10.0, 12.0), (85.0, 50.0), 2.0, value);
            image
        };
        let nlpd = Nlpd::new(w, h, &line(0.0), (w * h) as f64);
        let distances: Vec<f64> =
            [0.9f32, 0.5, 0.1].iter().map(|&opacity| nlpd.distance(&line(1.0 - opacity))).collect();
        assert!(distances[0] > 0.0 && distances[0] < distances[1] && distances[1] < distances[2], "{distances:?}");
    }

    #[test]
    fn a_window_with_a_white_margin_gives_the_frame_value() {
        let (fw, fh) = (480, 400);
        let draw = |faded: bool| {
            let mut image = vec![1.0f32; fw * fh];
            stroke(&mut image, fw, (170.0, 165.0), (230.0, 215.0), 2.0, 0.0);
            stroke(&mut image, fw, (175.0, 213.0), (225.0, 167.0), 1.5, if faded { 0.6 } else { 0.0 });
            if faded {
                stroke(&mut image, fw, (190.0, 175.0), (190.0, 205.0), 1.0, 0.3);
            }
            image
        };
        let (reference, image) = (draw(false), draw(true));
        // The drawing lies in x 169..231, y 164..216: the window from (32, 32) keeps 128 px of white around it.
        let (x0, y0, ww, wh) = (32, 32, 328, 312);
        let cut =
            |frame: &[f32]| -> Vec<f32> { (0..wh).flat_map(|y| frame[(y0 + y) * fw + x0..][..ww].to_vec()).collect() };
        let full = Nlpd::new(fw, fh, &reference, (fw * fh) as f64);
        let window = Nlpd::new(ww, wh, &cut(&reference), (fw * fh) as f64);
        let (vf, gf) = gradient(&full, &image);
        let (vw, gw) = gradient(&window, &cut(&image));
        assert!(vf > 0.0);
        assert!(((vf - vw) / vf).abs() < 1e-6, "frame {vf}, window {vw}");
        // Past the drawing's 64 px the window's border folds back what lies beyond it (a pixel there is never drawn).
        let largest = gf.iter().fold(0.0f32, |m, &g| m.max(g.abs()));
        for (y, row) in gw.chunks_exact(ww).enumerate().skip(64).take(wh - 128) {
            for (x, &g) in row.iter().enumerate().skip(64).take(ww - 128) {
                let f = gf[(y0 + y) * fw + x0 + x];
                assert!((g - f).abs() <= 1e-5 * largest, "gradient at ({x}, {y}): window {g}, frame {f}");
            }
        }
        // With 64 px of white only, the coarsest level's normalisation (which reads 32 px neighbours of a
        // low-pass image that is 1 on white paper, 0 past the window) still sees the drawing: close, not equal.
        let (x0, y0, ww, wh) = (96, 96, 200, 184);
        let cut =
            |frame: &[f32]| -> Vec<f32> { (0..wh).flat_map(|y| frame[(y0 + y) * fw + x0..][..ww].to_vec()).collect() };
        let window = Nlpd::new(ww, wh, &cut(&reference), (fw * fh) as f64);
        let v64 = window.distance(&cut(&image));
        assert!(((vf - v64) / vf).abs() < 1e-3, "frame {vf}, window with 64 px {v64}");
    }

    #[test]
    fn results_are_the_same_bits_whatever_the_thread_count() {
        let mut rng = Rng(11);
        let (w, h) = (257, 131);
        let (reference, image) = pair(&mut rng, w, h);
        let nlpd = Nlpd::new(w, h, &reference, (w * h) as f64);
        let (v, g) = gradient(&nlpd, &image);
        let (v2, g2) = gradient(&nlpd, &image);
        assert_eq!(v.to_bits(), v2.to_bits());
        assert!(g.iter().zip(&g2).all(|(a, b)| a.to_bits() == b.to_bits()));
        for threads in [1, 3] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a thread pool");
            let (v3, g3) = pool.install(|| gradient(&nlpd, &image));
            assert_eq!(v.to_bits(), v3.to_bits(), "{threads} threads");
            assert!(g.iter().zip(&g3).all(|(a, b)| a.to_bits() == b.to_bits()), "{threads} threads");
            assert_eq!(pool.install(|| nlpd.distance(&image)).to_bits(), v.to_bits());
        }
    }

    #[test]
    fn task_seams_change_nothing() {
        let mut rng = Rng(17);
        let (w, h) = (40, 33);
        let (reference, image) = pair(&mut rng, w, h);
        let whole = Nlpd::new(w, h, &reference, (w * h) as f64);
        let (v, g) = gradient(&whole, &image);
        for rows in [1, 2, 5] {
            let mut seamed = Nlpd::new(w, h, &reference, (w * h) as f64);
            seamed.band_task_pixels = rows * w;
            let (vs, gs) = gradient(&seamed, &image);
            assert!(((vs - v) / v).abs() < 1e-12, "{rows} rows a task: {vs} vs {v}");
            let largest = g.iter().fold(0.0f32, |m, &g| m.max(g.abs()));
            assert!(g.iter().zip(&gs).all(|(a, b)| (a - b).abs() <= 1e-6 * largest), "{rows} rows a task");
            assert_eq!(seamed.distance(&image).to_bits(), vs.to_bits());
            if rows == 2 {
                check_gradient(&seamed, &reference, &image, &gs, 30, &mut rng).unwrap();
            }
        }
    }

    /// Whether two gradients hold the same bits (any NaN as any NaN).
    fn same_bits(a: &[f32], b: &[f32]) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()))
    }

    fn same_value(a: f64, b: f64) -> bool {
        a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
    }

    /// `nlpd` with every pixel computed.
    fn dense(w: usize, h: usize, reference: &[f32], frame: f64) -> Nlpd {
        let mut nlpd = Nlpd::new(w, h, reference, frame);
        nlpd.reference_tiles = None;
        nlpd.reference_activity = None;
        nlpd
    }

    /// Segments (from, to, thickness) in `region` (x0, y0, x1, y1), drawn with darkness `depth(k)` (1 black).
    type Segment = ((f32, f32), (f32, f32), f32);

    fn segments(rng: &mut Rng, region: (f32, f32, f32, f32), count: usize) -> Vec<Segment> {
        let (x0, y0, x1, y1) = region;
        let mut at = || (x0 + rng.next() * (x1 - x0), y0 + rng.next() * (y1 - y0));
        (0..count).map(|_| (at(), at(), 1.0)).map(|(a, b, t)| (a, b, t + (a.0 - b.0).abs() % 1.0)).collect()
    }

    fn draw(w: usize, h: usize, segments: &[Segment], depth: impl Fn(usize) -> f32) -> Vec<f32> {
        let mut image = vec![1.0f32; w * h];
        for (k, &(a, b, thickness)) in segments.iter().enumerate() {
            stroke(&mut image, w, a, b, thickness, 1.0 - depth(k));
        }
        image
    }

    #[test]
    fn skipping_white_paper_changes_no_bit() {
        let mut rng = Rng(29);
        let (w, h) = (331, 229);
        let strokes = segments(&mut rng, (120.0, 80.0, 230.0, 150.0), 24);
        let reference = draw(w, h, &strokes, |_| 1.0);
        let faded = draw(w, h, &strokes, |k| 0.15 + 0.85 * ((k * 7) % 10) as f32 / 10.0);
        let mut outside = faded.clone();
        stroke(&mut outside, w, (20.0, 200.0), (60.0, 215.0), 1.5, 0.4);
        // Along a stroke of the reference, a few pixels off it: in its tiles, maybe not in its chunks.
        let mut beside = faded.clone();
        let ((ax, ay), (bx, by), _) = strokes[0];
        stroke(&mut beside, w, (ax + 5.0, ay + 6.0), (bx + 5.0, by + 6.0), 1.0, 0.7);
        let mut spoilt = faded.clone();
        spoilt[150 * w + 170] = f32::NAN;
        let mut huge = faded.clone();
        huge[100 * w + 150] = 1e30;
        let white = vec![1.0f32; w * h];
        let frame = (w * h) as f64 * 1.7;
        let masked = Nlpd::new(w, h, &reference, frame);
        let every = dense(w, h, &reference, frame);
        assert!(masked.reference_activity.is_some());
        assert!(matches!(masked.activity(&faded, true), Cow::Borrowed(_)));
        assert!(matches!(masked.activity(&outside, true), Cow::Owned(_)));
        // In turn on one instance (its buffers hold what the one before computed), and again.
        let images = [&faded, &outside, &beside, &white, &reference, &spoilt, &huge, &faded, &beside, &faded];
        for (k, image) in images.into_iter().enumerate() {
            let (vm, gm) = gradient(&masked, image);
            let (vd, gd) = gradient(&every, image);
            assert!(same_value(vm, vd), "image {k}: {vm} vs {vd}");
            assert!(same_bits(&gm, &gd), "image {k}");
            assert!(same_value(masked.distance(image), every.distance(image)), "image {k}");
            assert!(same_value(masked.distance(image), vd), "image {k}");
        }
        let (vd, gd) = gradient(&every, &faded);
        assert!(vd > 0.0 && gd.iter().any(|&g| g != 0.0));
        // Whatever the rows of a task and the threads.
        for rows in [2, 6, 64] {
            let mut seamed = Nlpd::new(w, h, &reference, frame);
            seamed.band_task_rows = rows;
            for image in [&faded, &outside] {
                let (vs, gs) = gradient(&seamed, image);
                let (vd, gd) = gradient(&every, image);
                assert!(same_value(vs, vd) && same_bits(&gs, &gd), "{rows} rows a task");
            }
        }
        for threads in [1, 3] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a thread pool");
            let (vt, gt) = pool.install(|| gradient(&masked, &faded));
            assert!(same_value(vt, vd) && same_bits(&gt, &gd), "{threads} threads");
        }
    }

    #[test]
    fn an_infinite_scale_changes_no_bit() {
        // The reference but for one pixel amid black, the least above 0: a sum so small that its level's scale is
        // infinite, and the gradient not finite; every column is then computed.
        let (w, h) = (160, 120);
        let mut reference = vec![1.0f32; w * h];
        for y in 50..80 {
            reference[y * w + 60..y * w + 90].fill(0.0);
        }
        let mut tiny = reference.clone();
        tiny[65 * w + 75] = f32::from_bits(1);
        let (masked, every) = (Nlpd::new(w, h, &reference, (w * h) as f64), dense(w, h, &reference, (w * h) as f64));
        let (vm, gm) = gradient(&masked, &tiny);
        let (vd, gd) = gradient(&every, &tiny);
        assert!(vd > 0.0 && gd.iter().any(|g| !g.is_finite()));
        assert!(same_value(vm, vd) && same_bits(&gm, &gd));
    }

    #[test]
    fn skipping_white_paper_follows_the_matlab_reference() {
        let mut rng = Rng(31);
        let (w, h) = (150, 97);
        let strokes = segments(&mut rng, (50.0, 30.0, 100.0, 70.0), 8);
        let reference = draw(w, h, &strokes, |_| 1.0);
        let image = draw(w, h, &strokes, |k| 0.2 + 0.1 * k as f32);
        let nlpd = Nlpd::new(w, h, &reference, (w * h) as f64);
        assert!(matches!(nlpd.activity(&image, true), Cow::Borrowed(_)));
        let (v, g) = gradient(&nlpd, &image);
        let wide = |v: &[f32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>();
        let slow = matlab::distance(
            &matlab::nlp(&wide(&image), w, h).0,
            &matlab::nlp(&wide(&reference), w, h).0,
            (w * h) as f64,
        );
        assert!(((v - slow) / slow).abs() < 1e-5, "{v} vs {slow}");
        // On white paper most steps cross the kink of |band| (0 there): whichever do not must agree.
        check_gradient(&nlpd, &reference, &image, &g, 40, &mut rng).unwrap();
    }

    #[test]
    fn spans_of_an_operator_give_its_values() {
        let mut rng = Rng(37);
        for n in [1usize, 2, 5, 8, 17, 40, 41] {
            let m = n.div_ceil(2);
            for taps in [
                Taps::downsample(n),
                Taps::upsample(m, n),
                Taps::downsample(n).transpose(n),
                Taps::upsample(m, n).transpose(m),
            ] {
                let inputs = taps.sources.iter().map(|&s| s as usize + 1).max().unwrap_or(0);
                let input: Vec<f32> = (0..inputs).map(|_| rng.next() - 0.5).collect();
                let mut whole = vec![0.0; taps.outputs()];
                taps.apply(&input, &mut whole);
                for _ in 0..20 {
                    let a = rng.below(taps.outputs() + 1);
                    let b = a + rng.below(taps.outputs() + 1 - a);
                    let mut part = vec![f32::NAN; taps.outputs()];
                    taps.apply_in(&input, &mut part, a..b);
                    assert!(same_bits(&part[a..b], &whole[a..b]), "n = {n}, {a}..{b}");
                    assert!(part[..a].iter().chain(&part[b..]).all(|v| v.is_nan()), "n = {n}, {a}..{b}");
                    let (lo, hi) = taps.source_span(a..b);
                    assert!((a..b).all(|i| taps.of(i).0.iter().all(|&s| (lo..hi).contains(&(s as usize)))));
                }
            }
        }
    }

    #[test]
    fn regular_interiors_match_the_tap_lists() {
        let mut rng = Rng(23);
        for n in 1..40usize {
            let m = n.div_ceil(2);
            let down = Taps::downsample(n);
            let up = Taps::upsample(m, n);
            for taps in [Taps::downsample(n), Taps::upsample(m, n), down.transpose(n), up.transpose(m)] {
                let inputs = taps.sources.iter().map(|&s| s as usize + 1).max().unwrap_or(0);
                let input: Vec<f32> = (0..inputs).map(|_| rng.next()).collect();
                let (mut fast, mut slow) = (vec![0.0; taps.outputs()], vec![0.0; taps.outputs()]);
                taps.apply(&input, &mut fast);
                taps.gather(&input, &mut slow, 0);
                assert_eq!(fast, slow, "n = {n}");
                if n >= 8 {
                    assert!(!matches!(taps.regular, Regular::None), "n = {n}: no regular interior found");
                }
            }
        }
    }

    #[test]
    fn white_paper_has_no_band() {
        let (w, h) = (64, 48);
        let white = vec![1.0f32; w * h];
        let nlpd = Nlpd::new(w, h, &white, (w * h) as f64);
        let bands = nlpd.pyramid(&white, &mut Scratch::new(&nlpd.levels));
        for band in &bands[..LEVELS - 1] {
            assert!(band.iter().all(|&v| v == 0.0));
        }
        assert!(bands[LEVELS - 1].iter().all(|&v| v == 1.0));
    }

    #[test]
    fn any_size_and_any_length_is_handled() {
        let mut rng = Rng(3);
        for (w, h) in [(0, 0), (0, 5), (5, 0), (1, 1), (1, 2), (2, 1), (3, 5), (33, 1), (1, 70)] {
            let (reference, image) = pair(&mut rng, w, h);
            let nlpd = Nlpd::new(w, h, &reference, 0.0);
            assert_eq!(nlpd.size(), (w, h));
            let (v, g) = gradient(&nlpd, &image);
            assert!(v.is_finite() && g.iter().all(|g| g.is_finite()), "{w}x{h}");
            assert_eq!(v, nlpd.distance(&image));
            let short = &image[..image.len() / 2];
            let mut g = vec![f32::NAN; 2];
            assert!(nlpd.distance_and_gradient(short, &mut g).is_finite() && g.iter().all(|g| g.is_finite()));
            assert!(nlpd.distance(&[image.clone(), vec![1.0; 3]].concat()).is_finite());
            assert!(Nlpd::new(w, h, &[], f64::NAN).distance(&image).is_finite());
        }
        let huge = Nlpd::new(usize::MAX, 3, &[0.5], 1.0);
        let mut g = vec![f32::NAN; 4];
        assert_eq!(huge.distance_and_gradient(&[0.0; 4], &mut g), 0.0);
        assert!(g.iter().all(|&g| g == 0.0));
    }
}
