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
//! taps (with their regular interior computed as a stencil) and applied to rows and to whole rows at a time; the
//! gradient runs through their transposes, and through the normalisation (the `|.|` inside it included, with
//! `sign(0) = 0`) by hand. Each level's band is made, normalised and differentiated in one pass over row blocks
//! that recompute the few rows at their seams, so it is never stored. Storage is `f32`, sums `f64`; rows are
//! shared among rayon's threads and every sum is taken in a fixed order, so the results are the same bits
//! whatever the thread count. Cost: linear in the pixels, the coarser levels adding a third; on the 2-core
//! development machine (baseline x86-64 code) a 1920x1080 window takes about 10 ms for value and gradient, 5 ms
//! for the value. Memory: the reference's normalised pyramid and 2/3 of an image of scratch (kept for the next
//! call), a few rows per thread.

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
/// Output pixels of one parallel task.
const TASK_PIXELS: usize = 16 * 1024;
/// Output pixels of one parallel task that first filters the rows it needs into a buffer of its own (more pixels
/// a task, fewer rows filtered twice at the seams).
const TASK_PIXELS_ROWS_FIRST: usize = 64 * 1024;
/// Pixels of one task of the normalisation pass, which recomputes a few rows at its seams.
const TASK_PIXELS_BAND: usize = 96 * 1024;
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
        let spare = SPARE.try_with(|s| s.try_borrow_mut().ok().and_then(|mut s| s.pop())).ok().flatten();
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
        let mut taps = Self { per_output, sources, weights, regular: Regular::None };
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

    /// The first and one past the last source of outputs `range`.
    fn source_span(&self, range: Range<usize>) -> (usize, usize) {
        let r = range.start * self.per_output..range.end * self.per_output;
        let s = &self.sources[r];
        let lo = s.iter().copied().min().unwrap_or(0) as usize;
        let hi = s.iter().copied().max().map_or(lo, |h| h as usize + 1);
        (lo, hi)
    }

    /// `out[i] = sum_k weight * input[source]` along one row.
    fn apply(&self, input: &[f32], out: &mut [f32]) {
        let n = out.len();
        match self.regular {
            Regular::None => self.gather(input, out, 0),
            Regular::Decimate { start, end, w } => {
                self.gather(input, &mut out[..start], 0);
                decimate(&input[2 * start - 2..2 * end + 1], w, &mut out[start..end]);
                self.gather(input, &mut out[end..n], end);
            }
            Regular::Expand { start, end, even, odd } => {
                self.gather(input, &mut out[..2 * start], 0);
                expand(&input[start - 1..end + 1], even, odd, &mut out[2 * start..2 * end]);
                self.gather(input, &mut out[2 * end..n], 2 * end);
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

    /// Row `i` of the operator applied along columns: `out = sum_k weight * rows[source - first]`, whole rows at a
    /// time; `rows` holds rows `first..` of width `width`.
    fn combine_rows(&self, i: usize, rows: &[f32], first: usize, width: usize, out: &mut [f32]) {
        let (s, w) = self.of(i);
        let mut taps = RowTaps::new();
        let mut extra = Vec::new();
        for (&s, &w) in s.iter().zip(w) {
            if w != 0.0 {
                let row = &rows[(s as usize - first) * width..][..width];
                if taps.len < MAX_TAPS { taps.push(row, w) } else { extra.push((row, w)) }
            }
        }
        weighted_sum::<false>(taps.as_slice(), out);
        for (row, w) in extra {
            for (o, &v) in out.iter_mut().zip(row) {
                *o += w * v;
            }
        }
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

/// `out[x] = sum_k w_k * f(rows_k[x])` over `taps` (row, w), `f` the absolute value if `ABS`, in tap order.
fn weighted_sum<const ABS: bool>(taps: &[(&[f32], f32)], out: &mut [f32]) {
    fn fused<const N: usize, const ABS: bool>(taps: &[(&[f32], f32)], out: &mut [f32]) {
        let rows: [&[f32]; N] = std::array::from_fn(|k| &taps[k].0[..out.len()]);
        let w: [f32; N] = std::array::from_fn(|k| taps[k].1);
        for (x, o) in out.iter_mut().enumerate() {
            let f = |v: f32| if ABS { v.abs() } else { v };
            let mut acc = w[0] * f(rows[0][x]);
            for k in 1..N {
                acc += w[k] * f(rows[k][x]);
            }
            *o = acc;
        }
    }
    match taps.len() {
        0 => out.fill(0.0),
        1 => fused::<1, ABS>(taps, out),
        2 => fused::<2, ABS>(taps, out),
        3 => fused::<3, ABS>(taps, out),
        4 => fused::<4, ABS>(taps, out),
        5 => fused::<5, ABS>(taps, out),
        _ => {
            fused::<5, ABS>(&taps[..5], out);
            for &(row, w) in &taps[5..] {
                for (o, &v) in out.iter_mut().zip(row) {
                    *o += w * if ABS { v.abs() } else { v };
                }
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

/// `out = (ty x tx) input`, each result row handed to `finish(row index, result, out row)`. `input` has rows of
/// `in_width`, `out` rows of `out_width`. `rows_first` filters along rows before columns (cheaper when the operator
/// enlarges the image), else columns first.
#[allow(clippy::too_many_arguments)]
fn separable<F>(
    ty: &Taps,
    tx: &Taps,
    input: &[f32],
    in_width: usize,
    out: &mut [f32],
    out_width: usize,
    rows_first: bool,
    finish: F,
) where
    F: Fn(usize, &[f32], &mut [f32]) + Sync,
{
    if out_width == 0 || in_width == 0 {
        return;
    }
    if rows_first {
        let rows = (TASK_PIXELS_ROWS_FIRST / out_width).max(1);
        out.par_chunks_mut(rows * out_width).enumerate().for_each(|(c, chunk)| {
            let y0 = c * rows;
            expand_rows(ty, tx, input, in_width, y0..y0 + chunk.len() / out_width, out_width, |y, r| {
                finish(y, r, &mut chunk[(y - y0) * out_width..][..out_width]);
            });
        });
    } else {
        let rows = (TASK_PIXELS / out_width).max(1);
        out.par_chunks_mut(rows * out_width).enumerate().for_each(|(c, chunk)| {
            let mut column = Buffer::new(in_width);
            let mut result = Buffer::new(out_width);
            for (r, out_row) in chunk.chunks_exact_mut(out_width).enumerate() {
                ty.combine_rows(c * rows + r, input, 0, in_width, &mut column);
                tx.apply(&column, &mut result);
                finish(c * rows + r, &result, out_row);
            }
        });
    }
}

/// Rows `range` of `(ty x tx) input`, rows filtered first, each handed to `emit(row index, row)`.
fn expand_rows(
    ty: &Taps,
    tx: &Taps,
    input: &[f32],
    in_width: usize,
    range: Range<usize>,
    out_width: usize,
    mut emit: impl FnMut(usize, &[f32]),
) {
    let (lo, hi) = ty.source_span(range.clone());
    let mut filtered = Buffer::new((hi - lo) * out_width);
    for (k, row) in filtered.chunks_exact_mut(out_width).enumerate() {
        tx.apply(&input[(lo + k) * in_width..][..in_width], row);
    }
    let mut result = Buffer::new(out_width);
    for y in range {
        ty.combine_rows(y, &filtered, lo, out_width, &mut result);
        emit(y, &result);
    }
}

/// `out[x] = sum_k weight * f(src[y + dy, x + dx])` over `taps` (dy, dx, weight), zero outside the image; `f`
/// the absolute value if `ABS`.
fn shifted_sum<const ABS: bool>(
    taps: &[(isize, isize, f32)],
    src: &[f32],
    width: usize,
    height: usize,
    y: usize,
    out: &mut [f32],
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
    for x in (0..x0).chain(x1..w) {
        out[x as usize] = edge(x);
    }
    if x0 < x1 {
        let mut inner = RowTaps::new();
        for &(row, dx, weight) in rows {
            inner.push(&row[(x0 + dx) as usize..(x1 + dx) as usize], weight);
        }
        weighted_sum::<ABS>(inner.as_slice(), &mut out[x0 as usize..x1 as usize]);
    }
}

/// The normalised coefficient `band / den` and `1 / den` (one division: the pass is bound by it).
#[inline]
fn normalised(band: f32, den: f32) -> (f32, f32) {
    let inv = 1.0 / den;
    (band * inv, inv)
}

/// `sum v^2` in `f64`, in a fixed order.
fn sum_squares(v: &[f32]) -> f64 {
    let mut lanes = [0.0f64; 8];
    let chunks = v.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for (l, &x) in lanes.iter_mut().zip(c) {
            *l += f64::from(x) * f64::from(x);
        }
    }
    let mut sum = lanes.iter().sum::<f64>();
    for &x in rest {
        sum += f64::from(x) * f64::from(x);
    }
    sum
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
    /// The count the level's squared differences are averaged over.
    count: f64,
    /// The reference's normalised band.
    reference: Vec<f32>,
}

impl Level {
    fn pixels(&self) -> usize {
        self.width * self.height
    }

    /// `sigma + conv2(|band|, F2, 'same')` along row `y` of `band` (`rows` rows, outside which it is 0).
    fn denominator(&self, band: &[f32], rows: usize, y: usize, out: &mut [f32]) {
        shifted_sum::<true>(&self.kernel, band, self.width, rows, y, out);
        for d in out.iter_mut() {
            *d += self.sigma;
        }
    }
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
}

impl Step {
    fn new(width: usize, height: usize) -> Self {
        let (w2, h2) = (width.div_ceil(2), height.div_ceil(2));
        let (down_x, down_y) = (Taps::downsample(width), Taps::downsample(height));
        let (up_x, up_y) = (Taps::upsample(w2, width), Taps::upsample(h2, height));
        Self {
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
    /// Low-pass images `J_l` (index 0 unused: it is the image).
    low: Vec<Vec<f32>>,
    /// Per level the gradient with respect to the band, then to the low-pass image (index 0 unused: it is the
    /// caller's output).
    grad: Vec<Vec<f32>>,
}

impl Scratch {
    fn new(levels: &[Level]) -> Self {
        let alloc =
            || levels.iter().enumerate().map(|(l, lv)| vec![0.0f32; if l > 0 { lv.pixels() } else { 0 }]).collect();
        Self { low: alloc(), grad: alloc() }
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
    /// Rows `range` (of width `width`) of the band.
    fn rows(&self, range: Range<usize>, width: usize) -> Buffer {
        let mut out = Buffer::new(range.len() * width);
        match *self {
            Band::Low(low) => out.copy_from_slice(&low[range.start * width..range.end * width]),
            Band::Expanded { fine, coarse, coarse_width, step } => {
                let y0 = range.start;
                expand_rows(&step.up_y, &step.up_x, coarse, coarse_width, range, width, |y, r| {
                    let row = &mut out[(y - y0) * width..][..width];
                    for ((o, &j), &u) in row.iter_mut().zip(&fine[y * width..][..width]).zip(r) {
                        *o = j - u;
                    }
                });
            }
        }
        out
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
    /// Pixels of one task of the normalisation pass (a field so that tests can put seams everywhere).
    band_task_pixels: usize,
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
            band_task_pixels: TASK_PIXELS_BAND,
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
            let count = frame_pixels / 4f64.powi(l as i32);
            let sigma = SIGMAS[l];
            nlpd.levels.push(Level {
                width: w,
                height: h,
                sigma,
                kernel,
                kernel_t,
                reach,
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
                    level.denominator(band, level.height, y, &mut den);
                    for ((o, &b), &n) in o.iter_mut().zip(&band[y * w..][..w]).zip(den.iter()) {
                        *o = normalised(b, n).0;
                    }
                }
            });
            nlpd.levels[l].reference = target;
        }
        nlpd.give_back(scratch);
        nlpd
    }

    fn take_scratch(&self) -> Scratch {
        let cached = self.pool.lock().unwrap_or_else(|e| e.into_inner()).pop();
        cached.unwrap_or_else(|| Scratch::new(&self.levels))
    }

    fn give_back(&self, scratch: Scratch) {
        self.pool.lock().unwrap_or_else(|e| e.into_inner()).push(scratch);
    }

    /// The low-pass images `J_1..J_5` of `image` into `s`.
    fn lowpass(&self, image: &[f32], s: &mut Scratch) {
        for (l, step) in self.steps.iter().enumerate() {
            let (w, w2) = (self.levels[l].width, self.levels[l + 1].width);
            let (lower, upper) = s.low.split_at_mut(l + 1);
            let fine: &[f32] = if l == 0 { image } else { &lower[l] };
            separable(&step.down_y, &step.down_x, fine, w, &mut upper[0], w2, false, |_, r, o| o.copy_from_slice(r));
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

    /// The whole pyramid of `image`: its bands, level by level.
    fn pyramid(&self, image: &[f32], s: &mut Scratch) -> Vec<Vec<f32>> {
        self.lowpass(image, s);
        (0..LEVELS)
            .map(|l| {
                let level = &self.levels[l];
                self.band(l, image, s).rows(0..level.height, level.width).to_vec()
            })
            .collect()
    }

    /// Level `l`: the sum of squared differences of the normalised bands, and with `grad`, the unscaled gradient
    /// with respect to the band, `q + sign(band) * F2^T g` (`q = 2 d / den`, `g = -q Y`, `d = Y - Y_reference`).
    /// Rows are shared among tasks, each computing the few rows around its own that the normalisation reads.
    fn band_pass(&self, l: usize, band: Band<'_>, grad: Option<&mut [f32]>) -> f64 {
        let level = &self.levels[l];
        let (w, h, reach) = (level.width, level.height, level.reach);
        let rows = (self.band_task_pixels / w).max(1);
        let task = |c: usize, out: Option<&mut [f32]>| -> f64 {
            let (y0, y1) = (c * rows, ((c + 1) * rows).min(h));
            // Normalised rows needed: the task's own, and for the gradient `reach` more each side for F2^T;
            // band rows: `reach` more again for the denominators.
            let halo = if out.is_some() { reach } else { 0 };
            let (n0, n1) = (y0.saturating_sub(halo), (y1 + halo).min(h));
            let (b0, b1) = (n0.saturating_sub(reach), (n1 + reach).min(h));
            let local = band.rows(b0..b1, w);
            let mut den = Buffer::new(w);
            let mut d = Buffer::new(w);
            let mut sum = 0.0;
            match out {
                None => {
                    for y in y0..y1 {
                        level.denominator(&local, b1 - b0, y - b0, &mut den);
                        let lrow = &local[(y - b0) * w..][..w];
                        for (((d, &b), &n), &r) in
                            d.iter_mut().zip(lrow).zip(den.iter()).zip(&level.reference[y * w..][..w])
                        {
                            *d = normalised(b, n).0 - r;
                        }
                        sum += sum_squares(&d);
                    }
                }
                Some(out) => {
                    let mut g = Buffer::new((n1 - n0) * w);
                    for y in n0..n1 {
                        level.denominator(&local, b1 - b0, y - b0, &mut den);
                        let lrow = &local[(y - b0) * w..][..w];
                        let rrow = &level.reference[y * w..][..w];
                        let grow = &mut g[(y - n0) * w..][..w];
                        if (y0..y1).contains(&y) {
                            let qrow = &mut out[(y - y0) * w..][..w];
                            for (((((d, q), g), &b), &n), &r) in
                                d.iter_mut().zip(qrow).zip(grow).zip(lrow).zip(den.iter()).zip(rrow)
                            {
                                let (v, inv) = normalised(b, n);
                                *d = v - r;
                                *q = 2.0 * *d * inv;
                                *g = -*q * v;
                            }
                            sum += sum_squares(&d);
                        } else {
                            for (((g, &b), &n), &r) in grow.iter_mut().zip(lrow).zip(den.iter()).zip(rrow) {
                                let (v, inv) = normalised(b, n);
                                *g = -(2.0 * (v - r) * inv) * v;
                            }
                        }
                    }
                    let mut spread = den;
                    for y in y0..y1 {
                        shifted_sum::<false>(&level.kernel_t, &g, w, n1 - n0, y - n0, &mut spread);
                        let lrow = &local[(y - b0) * w..][..w];
                        for ((o, &b), &a) in out[(y - y0) * w..][..w].iter_mut().zip(lrow).zip(spread.iter()) {
                            let sign = if b > 0.0 {
                                1.0
                            } else if b < 0.0 {
                                -1.0
                            } else {
                                0.0
                            };
                            *o += sign * a;
                        }
                    }
                }
            }
            sum
        };
        let partials: Vec<f64> = match grad {
            None => (0..h.div_ceil(rows)).into_par_iter().map(|c| task(c, None)).collect(),
            Some(grad) => grad.par_chunks_mut(rows * w).enumerate().map(|(c, out)| task(c, Some(out))).collect(),
        };
        partials.iter().sum()
    }

    /// The distance of `image` (`pixels` values), and its gradient into `grad` (same length) if asked.
    fn evaluate(&self, image: &[f32], mut grad: Option<&mut [f32]>) -> f64 {
        let mut s = self.take_scratch();
        self.lowpass(image, &mut s);
        let mut gs = std::mem::take(&mut s.grad);
        let mut sums = [0.0f64; LEVELS];
        for (l, sum) in sums.iter_mut().enumerate() {
            let out = match grad.as_deref_mut() {
                Some(g) if l == 0 => Some(g),
                Some(_) => Some(&mut gs[l][..]),
                None => None,
            };
            *sum = self.band_pass(l, self.band(l, image, &s), out);
        }
        let distance =
            sums.iter().zip(&self.levels).map(|(&sum, lv)| (sum / lv.count).sqrt()).sum::<f64>() / LEVELS as f64;
        if let Some(grad) = grad {
            // d distance / d sum_b = 1 / (LEVELS * 2 sqrt(sum_b * count_b)); 0 (a subgradient) where sum_b = 0.
            let scale = |l: usize| {
                let sum = sums[l];
                if sum > 0.0 { (1.0 / (2.0 * LEVELS as f64 * (sum * self.levels[l].count).sqrt())) as f32 } else { 0.0 }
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
                separable(&step.up_y_t, &step.up_x_t, fine, w, coarse, w2, false, |_, r, o| {
                    for (o, &u) in o.iter_mut().zip(r) {
                        *o -= c * u;
                    }
                });
                separable(&step.down_y_t, &step.down_x_t, coarse, w2, fine, w, true, |_, r, o| {
                    for (o, &d) in o.iter_mut().zip(r) {
                        *o = c * *o + d;
                    }
                });
            }
        }
        s.grad = gs;
        self.give_back(s);
        distance
    }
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
