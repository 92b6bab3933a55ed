//! The 1-D operators applied to 2-D planes on the given columns of each row, in parallel blocks of rows:
//! columns first (a column pass into one row of scratch, then the row pass), rows first (the rows a block reads
//! filtered into a buffer, then combined down the columns), and `U^T` one output row at a time.

use std::ops::Range;

use rayon::prelude::*;

use super::buffer::Buffer;
use super::nlpd::Step;
use super::spans::{RowSpans, gaps, split_spans};
use super::taps::Taps;

/// Output pixels of one parallel task.
pub(super) const TASK_PIXELS: usize = 16 * 1024;

/// Output pixels of one parallel task that first filters the rows it needs into a buffer of its own (more pixels
/// a task, fewer rows filtered twice at the seams).
const TASK_PIXELS_ROWS_FIRST: usize = 64 * 1024;

/// Pixels of one task of the normalization pass, which recomputes a few rows at its seams.
pub(super) const TASK_PIXELS_BAND: usize = 96 * 1024;

/// Planes of fewer pixels are computed by one thread (sharing them would cost more than it saves).
const SMALL: usize = 64 * 1024;

/// The least number of items of a parallel loop over a plane of `pixels` pixels to give one thread.
pub(super) fn min_len(pixels: usize) -> usize {
    if pixels < SMALL { usize::MAX } else { 1 }
}

/// `out = (ty x tx) input` on the columns `active` gives each row, columns first; `finish(result row, out row,
/// span)` for each span of each row (`result` holds the span). `input` has rows of `in_width`, `out` rows of
/// `out_width`. With `direct`, `tx` writes into the out row itself and `finish` is not called.
#[allow(clippy::too_many_arguments)]
pub(super) fn columns_first<F>(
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
pub(super) fn expand_rows<'s>(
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

/// `fine = c fine + D^T coarse` on the columns of `active` (`readers`: per row of `coarse`, those of the rows
/// reading it), rows filtered first. With `written`, `fine` holds values on those columns only (0 elsewhere, not
/// read), and is written whole.
#[allow(clippy::too_many_arguments)]
pub(super) fn rows_first(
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

/// Row `q` of `U^T fine` (`fine` holding rows `first..` of width `w`) on the columns `spans`, into `out` (a whole
/// row); `column` is a whole row of scratch of the fine width.
#[allow(clippy::too_many_arguments)]
pub(super) fn up_transposed(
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
