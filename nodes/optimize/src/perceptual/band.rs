//! A level's band pass: the band made from the low-pass images, normalized, its squared difference to the
//! reference's summed and its gradient taken, in parallel blocks of rows that recompute the few rows at their
//! seams; `U^T` of the gradient is taken on the way. The sums are fixed in order: the same bits whatever the
//! blocks and the threads.

use std::ops::Range;

use rayon::prelude::*;

use super::buffer::Buffer;
use super::nlpd::{Band, Nlpd, Step};
use super::normalize::{Level, shifted_sum, sign};
use super::planes::{min_len, up_transposed};
use super::spans::{RowSpans, gaps, split_spans};
use super::white_paper::LevelSpans;

/// Where the band pass of a level writes the gradient with respect to the band: `out`, and for levels 0..4,
/// `U^T out` on the columns of the spans, the operators of the step.
pub(super) struct GradOut<'a> {
    pub(super) out: &'a mut [f32],
    pub(super) up: Option<(&'a mut [f32], &'a RowSpans, &'a Step)>,
}

impl Nlpd {
    /// Level `l`: the sum of squared differences of the normalized bands, and with `grad`, the unscaled gradient
    /// with respect to the band, `q + sign(band) * F2^T g` (`q = 2 d / den`, `g = -q Y`, `d = Y - Y_reference`),
    /// computed on the columns of `spans` (0 elsewhere: `grad.out` is written whole), and `U^T` of it on the columns
    /// of `grad.up`. Rows are shared among tasks, each computing the few rows around its own that the
    /// normalization reads; the sum is taken row by row, then over the rows of `band_task_pixels` tasks, then over
    /// those.
    pub(super) fn band_pass(
        &self,
        l: usize,
        band: Band<'_>,
        grad: Option<GradOut<'_>>,
        spans: &LevelSpans,
        lazy: Option<&RowSpans>,
    ) -> f64 {
        let level = &self.levels[l];
        let (w, h) = (level.width, level.height);
        // Rows of a task: an even count (a task's outputs of U^T are rows `y0 / 2..y1 / 2`).
        let rows = match self.band_task_rows {
            0 => h.div_ceil(6 * rayon::current_num_threads()).max(32),
            n => n,
        }
        .next_multiple_of(2);
        let up = grad.as_ref().and_then(|g| g.up.as_ref().map(|u| (u.1, u.2)));
        let coarse_width = self.levels.get(l + 1).map_or(0, |next| next.width);
        let task = BandTask { level, band, spans, lazy, up, rows, coarse_width };
        let sum_rows = (self.band_task_pixels / w).max(1);
        let mut sums = vec![0.0f64; h];
        match grad {
            None => sums
                .par_chunks_mut(rows)
                .with_min_len(min_len(w * h))
                .enumerate()
                .for_each(|(c, s)| task.run(c, None, None, s)),
            Some(GradOut { out, up: None }) => out
                .par_chunks_mut(rows * w)
                .zip(sums.par_chunks_mut(rows))
                .with_min_len(min_len(w * h))
                .enumerate()
                .for_each(|(c, (out, s))| task.run(c, Some(out), None, s)),
            Some(GradOut { out, up: Some((ut, spans_up, step)) }) => {
                let w2 = coarse_width;
                out.par_chunks_mut(rows * w)
                    .zip(ut.par_chunks_mut(rows / 2 * w2))
                    .zip(sums.par_chunks_mut(rows))
                    .with_min_len(min_len(w * h))
                    .enumerate()
                    .for_each(|(c, ((out, ut), s))| task.run(c, Some(out), Some(ut), s));
                // The rows of U^T that read two tasks' rows.
                let mut column = Buffer::new(w);
                for (q, row) in ut.chunks_exact_mut(w2).enumerate() {
                    if !task.inside(q, step) {
                        up_transposed(step, q, out, 0, w, spans_up.row(q), &mut column, row);
                    }
                }
            }
        }
        // The sums of the tasks of `sum_rows` rows, in order, then their sum.
        let partials: Vec<f64> = sums.chunks(sum_rows).map(|s| s.iter().fold(0.0, |a, &v| a + v)).collect();
        partials.iter().sum()
    }
}

/// One task of a level's band pass: a block of `rows` rows.
struct BandTask<'a> {
    level: &'a Level,
    band: Band<'a>,
    /// The columns of each row to compute: of the outputs; of the normalized values, where the outputs of the rows
    /// within `reach` read them; of the band, where those read it.
    spans: &'a LevelSpans,
    /// Level 0's columns that `U^T` reads, with the gradient (see `white_paper`).
    lazy: Option<&'a RowSpans>,
    /// Where `U^T` of the output is taken, and the step's operators (levels 0..4, with the gradient).
    up: Option<(&'a RowSpans, &'a Step)>,
    rows: usize,
    /// The width of the next level (0 at the last).
    coarse_width: usize,
}

impl BandTask<'_> {
    /// Whether U^T row `q` reads rows of task `q / (rows / 2)` only (computed by the task).
    fn inside(&self, q: usize, step: &Step) -> bool {
        let (lo, hi) = step.up_y_t.source_span(q..q + 1);
        let y0 = q / (self.rows / 2) * self.rows;
        lo >= y0 && hi <= (y0 + self.rows).min(self.level.height)
    }

    /// Task `c`: the sums of its rows into `sums`, and with `out`, their gradient (and with `ut`, its `U^T`).
    fn run(&self, c: usize, out: Option<&mut [f32]>, ut: Option<&mut [f32]>, sums: &mut [f64]) {
        let (w, h, reach) = (self.level.width, self.level.height, self.level.reach);
        let (y0, y1) = (c * self.rows, ((c + 1) * self.rows).min(h));
        // Normalized rows needed: the task's own, and for the gradient `reach` more each side for F2^T;
        // band rows: `reach` more again for the denominators.
        let halo = if out.is_some() { reach } else { 0 };
        let (n0, n1) = (y0.saturating_sub(halo), (y1 + halo).min(h));
        let (b0, b1) = (n0.saturating_sub(reach), (n1 + reach).min(h));
        sums.fill(0.0);
        if (b0..b1).all(|y| self.spans.band.row(y).is_empty()) {
            if let Some(out) = out {
                for (y, row) in (y0..y1).zip(out.chunks_exact_mut(w)) {
                    match self.lazy {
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
        let local = self.band.rows(b0..b1, w, &|y| self.spans.band.row(y), &|k| self.spans.coarse.row(k));
        let band = BandRows { values: &local, first: b0, count: b1 - b0 };
        match out {
            None => self.value_rows(&band, y0..y1, sums),
            Some(out) => self.gradient_rows(&band, y0..y1, n0..n1, out, ut, sums),
        }
    }

    /// The sums of rows `own` of the task.
    fn value_rows(&self, band: &BandRows<'_>, own: Range<usize>, sums: &mut [f64]) {
        let (level, w) = (self.level, self.level.width);
        let mut den = Buffer::new(w);
        let mut d = Buffer::new(w);
        let y0 = own.start;
        for y in own {
            let spans = self.spans.own.row(y);
            if spans.is_empty() {
                continue;
            }
            let rrow = &level.reference[y * w..][..w];
            let mut row_sum = RowSum::new(w);
            let (values, count, at) = (band.values, band.count, y - band.first);
            level.normalize::<false>(values, count, at, spans, rrow, &mut d, &mut [], &mut [], &mut den);
            for s in spans {
                row_sum.add(s.start, &d[s.clone()]);
            }
            sums[y - y0] = row_sum.total();
        }
    }

    /// The sums of rows `own` of the task and their gradient into `out` (from the normalized rows `normalized`),
    /// and with `ut`, `U^T` of it where it reads the task's rows only.
    fn gradient_rows(
        &self,
        band: &BandRows<'_>,
        own: Range<usize>,
        normalized: Range<usize>,
        out: &mut [f32],
        ut: Option<&mut [f32]>,
        sums: &mut [f64],
    ) {
        let (level, w) = (self.level, self.level.width);
        let (y0, n0) = (own.start, normalized.start);
        let own_cols = |y: usize| self.spans.own.row(y);
        let mut den = Buffer::new(w);
        let mut d = Buffer::new(w);
        let mut g = Buffer::new(normalized.len() * w);
        let mut spare = Buffer::new(w);
        for y in normalized.clone() {
            let spans = self.spans.normalized.row(y);
            if spans.is_empty() {
                continue;
            }
            let rrow = &level.reference[y * w..][..w];
            let grow = &mut g[(y - n0) * w..][..w];
            // A row of the task's own takes `q` into its output (outside its own columns, overwritten below);
            // a row around them into a spare row.
            let mine = own.contains(&y);
            let qrow = if mine { &mut out[(y - y0) * w..][..w] } else { &mut spare[..] };
            let (values, count, at) = (band.values, band.count, y - band.first);
            level.normalize::<true>(values, count, at, spans, rrow, &mut d, qrow, grow, &mut den);
            if mine {
                let mut row_sum = RowSum::new(w);
                for s in own_cols(y) {
                    row_sum.add(s.start, &d[s.clone()]);
                }
                sums[y - y0] = row_sum.total();
            }
        }
        for y in own.clone() {
            let orow = &mut out[(y - y0) * w..][..w];
            let lrow = &band.values[(y - band.first) * w..][..w];
            let (g, n) = (&g, normalized.len());
            shifted_sum::<false>(&level.kernel_t, g, w, n, y - n0, own_cols(y), Some(lrow), orow, |a, b, o| {
                o + sign(b) * a
            });
            // 0 elsewhere, or where U^T reads it only (the rest is left to `rows_first`).
            match self.lazy {
                Some(margin) => split_spans(margin.row(y), own_cols(y), |r, mine| {
                    if !mine {
                        orow[r].fill(0.0);
                    }
                }),
                None => gaps(own_cols(y), w, |r| orow[r].fill(0.0)),
            }
        }
        if let (Some(ut), Some((spans_up, step))) = (ut, self.up) {
            for (k, row) in ut.chunks_exact_mut(self.coarse_width).enumerate() {
                let q = y0 / 2 + k;
                if self.inside(q, step) {
                    up_transposed(step, q, out, y0, w, spans_up.row(q), &mut den, row);
                }
            }
        }
    }
}

/// Rows `first..first + count` of a level's band.
struct BandRows<'a> {
    values: &'a [f32],
    first: usize,
    count: usize,
}

/// `sum v^2` in `f64` along a row of `width` values given in spans (in order, the values outside them 0): lane
/// `x % 8` for the first `8 * (width / 8)` columns, then the lanes summed, then the last columns one by one. The
/// same bits as with the whole row (adding 0 changes nothing).
struct RowSum {
    lanes: [f64; 8],
    pub(super) rest: [f64; 8],
    rest_len: usize,
    chunked: usize,
}

impl RowSum {
    pub(super) fn new(width: usize) -> Self {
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
