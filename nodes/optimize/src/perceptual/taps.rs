//! Separable 1-D linear operators as lists of taps: the pyramid's decimation (low-pass with MATLAB's
//! 'symmetric' padding, even samples kept) and expansion (`NLP_dist.m`'s `upsample`), their transposes, applied
//! along a row ([`Taps::apply_in`]) or down whole rows at a time ([`Taps::combine_rows_spans`]). The regular
//! interior of each operator is found once and computed as a stencil, with the same bits as its lists.

use std::ops::Range;

/// The 1-D pyramid filter of Burt & Adelson (1983).
pub(super) const FILTER: [f32; 5] = [0.05, 0.25, 0.4, 0.25, 0.05];

/// Most taps of one output of any operator here (the pyramid's have at most 5, the normalization's too).
pub(super) const MAX_TAPS: usize = 8;

/// Up to `MAX_TAPS` (row, weight) pairs, kept on the stack.
pub(super) struct RowTaps<'a> {
    pub(super) taps: [(&'a [f32], f32); MAX_TAPS],
    pub(super) len: usize,
}

impl<'a> RowTaps<'a> {
    pub(super) fn new() -> Self {
        Self { taps: [(&[], 0.0); MAX_TAPS], len: 0 }
    }

    pub(super) fn push(&mut self, row: &'a [f32], weight: f32) {
        if let Some(t) = self.taps.get_mut(self.len) {
            *t = (row, weight);
            self.len += 1;
        }
    }

    pub(super) fn as_slice(&self) -> &[(&'a [f32], f32)] {
        &self.taps[..self.len]
    }
}

/// A 1-D linear operator: for each output index, `per_output` (source, weight) pairs, padded with weight 0.
pub(super) struct Taps {
    per_output: usize,
    pub(super) sources: Vec<u32>,
    pub(super) weights: Vec<f32>,
    /// The outputs whose taps follow the pyramid's regular pattern, computed without the lists.
    pub(super) regular: Regular,
    /// Per output `i`, the smallest source of outputs `i..` and one past the largest of outputs `..=i`.
    first_source: Vec<u32>,
    last_source: Vec<u32>,
}

/// The interior of a pyramid operator, away from the boundary rules.
#[derive(Clone, Copy)]
pub(super) enum Regular {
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
    pub(super) fn downsample(n: usize) -> Self {
        let lists: Vec<Vec<(usize, f32)>> = (0..n.div_ceil(2))
            .map(|i| (0..5).map(|k| (mirror(2 * i as isize + k as isize - 2, n), FILTER[k])).collect())
            .collect();
        Self::from_lists(&lists)
    }

    /// The expansion of `NLP_dist.m`'s `upsample`, `m` -> `n` samples (`n` is `2m` or `2m - 1`): replicate one
    /// sample each side, interleave zeros, filter with gain 2, crop.
    pub(super) fn upsample(m: usize, n: usize) -> Self {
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

    pub(super) fn outputs(&self) -> usize {
        self.weights.len() / self.per_output
    }

    /// The taps of output `i`.
    pub(super) fn of(&self, i: usize) -> (&[u32], &[f32]) {
        let r = i * self.per_output..(i + 1) * self.per_output;
        (&self.sources[r.clone()], &self.weights[r])
    }

    /// The adjoint operator, as taps over this one's outputs; `inputs` is this operator's input length.
    pub(super) fn transpose(&self, inputs: usize) -> Self {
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
    pub(super) fn source_span(&self, range: Range<usize>) -> (usize, usize) {
        if range.is_empty() {
            return (0, 0);
        }
        (self.first_source[range.start] as usize, self.last_source[range.end - 1] as usize)
    }

    /// `out[i] = sum_k weight * input[source]` along one row.
    pub(super) fn apply(&self, input: &[f32], out: &mut [f32]) {
        let n = out.len();
        self.apply_in(input, out, 0..n);
    }

    /// `apply` for the outputs `cols` only (`out` is the whole row; the rest of it is left alone), each computed
    /// as `apply` computes it.
    pub(super) fn apply_in(&self, input: &[f32], out: &mut [f32], cols: Range<usize>) {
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
    pub(super) fn gather(&self, input: &[f32], out: &mut [f32], first: usize) {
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
        let taps = self.row_taps(i, rows, first, width, cols.clone());
        weighted_sum_map::<false>(taps.as_slice(), extra.map(|e| &e[cols.clone()]), &mut out[cols], op);
    }

    /// Output row `i`'s taps with a non-zero weight: columns `cols` of the source rows it reads,
    /// `rows` holding rows `first..` of width `width`.
    #[inline]
    fn row_taps<'a>(&self, i: usize, rows: &'a [f32], first: usize, width: usize, cols: Range<usize>) -> RowTaps<'a> {
        let (s, w) = self.of(i);
        let mut taps = RowTaps::new();
        for (&s, &w) in s.iter().zip(w) {
            if w != 0.0 {
                taps.push(&rows[(s as usize - first) * width + cols.start..][..cols.len()], w);
            }
        }
        taps
    }

    /// `combine_rows_map` on each of `spans`.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn combine_rows_spans(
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
        let taps = self.row_taps(i, rows, first, width, 0..width);
        for cols in spans {
            let mut sub = RowTaps::new();
            for &(row, w) in taps.as_slice() {
                sub.push(&row[cols.clone()], w);
            }
            weighted_sum_map::<false>(sub.as_slice(), extra.map(|e| &e[cols.clone()]), &mut out[cols.clone()], op);
        }
    }

    /// `combine_rows_map` writing the sums themselves.
    pub(super) fn combine_rows_in(
        &self,
        i: usize,
        rows: &[f32],
        first: usize,
        width: usize,
        cols: Range<usize>,
        out: &mut [f32],
    ) {
        self.combine_rows_map(i, rows, first, width, cols, None, out, |acc, _, _| acc);
    }
}

pub(super) fn gather<const K: usize>(sources: &[u32], weights: &[f32], input: &[f32], out: &mut [f32]) {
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
pub(super) fn weighted_sum_map<const ABS: bool>(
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
pub(super) fn mirror(i: isize, n: usize) -> usize {
    let n = n as isize;
    let p = i.rem_euclid(2 * n);
    (if p < n { p } else { 2 * n - 1 - p }) as usize
}
