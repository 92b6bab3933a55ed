//! White paper costs nothing. Where the image and the reference are exactly 1 over an operator's whole support,
//! every low-pass value is exactly 1, every band value exactly 0, and so is every normalized difference and every
//! value of the gradient (`prepare_white_paper` checks that the taps turn 1 into exactly 1). A call computes only
//! the columns, row by row, that may hold something else, and writes everything else as white paper gives it: the
//! same bits as computing every pixel. Those columns ([`Activity`]) come from the reference alone, once and
//! through every operator's taps pixel by pixel ([`Support`]); they serve every image that is 1 outside the
//! chunks (8 columns of a row) where the reference is not, as in the pipeline, where strokes only fade (a scan of
//! the image checks it). Any other image has every pixel computed. Runs of columns closer than 96 px are computed
//! as one. This holds while every value computed is finite: a reference with a normalized value past 1e15, a
//! level's sum of squared differences past 1e30, or an infinite scale of a level's gradient, and every pixel is
//! computed. Level 0's output is written by its band pass on its band's columns and where `U^T` reads, the rest by
//! the last adjoint pass.

use std::borrow::Cow;
use std::ops::Range;

use rayon::prelude::*;

use super::nlpd::{LEVELS, Nlpd};
use super::spans::{RowSpans, merge_spans};
use super::taps::Taps;

/// Columns of the chunks of a row in the reference's map.
const CHUNK: usize = 8;

/// Runs of active chunks along a row closer than this many pixels are computed as one (fewer, longer
/// spans: each costs more than computing a few dozen pixels).
const MIN_GAP: usize = 96;

/// The largest magnitude of a value of the reference's normalized bands for which the activity maps are used...
const BOUNDED: f32 = 1e15;

/// ... and of a level's sum of squared differences for which their results are kept: below both, every value of the
/// gradient with respect to a band is below 1e32 in magnitude, so that `0 * F2^T g` is 0 as the maps assume
/// (past them the call is computed again with every pixel).
pub(super) const SUM_BOUND: f64 = 1e30;

/// Per level, the columns a call computes; everywhere else white paper's values hold.
#[derive(Clone)]
pub(super) struct Activity {
    /// Index `l >= 1`: where `J_l`, of the image or of the reference, may differ from 1.
    pub(super) low: Vec<RowSpans>,
    /// The band pass: where the normalized difference, and the gradient with respect to the band, may be
    /// non-zero.
    pub(super) work: Vec<LevelSpans>,
    /// Index `l + 1`: where `U^T dL_l` may be non-zero (index 0 unused).
    pub(super) up: Vec<RowSpans>,
    /// Where `dJ_l` may be non-zero; and per row `k` of level `l + 1`, those of the rows of level `l` reading it
    /// through `D^T` (the last level's: none).
    pub(super) fine: Vec<RowSpans>,
    pub(super) fine_readers: Vec<RowSpans>,
    /// Level 0's columns that `U^T` reads for the columns of `up[1]`.
    pub(super) margin: RowSpans,
}

/// The columns to compute at one level.
#[derive(Clone)]
pub(super) struct LevelSpans {
    /// Of the band pass's outputs (its `work` pixels).
    pub(super) own: RowSpans,
    /// Of its normalized values: the outputs' within the normalization's reach.
    pub(super) normalized: RowSpans,
    /// Of its band: the normalized values' within the normalization's reach.
    pub(super) band: RowSpans,
    /// Per row of the next level, of its rows filtered along rows for the band's expansion: the band's of the
    /// rows that read it (none at the last level).
    pub(super) coarse: RowSpans,
}

impl Nlpd {
    /// Sets up the skip for `reference` (the whole window), if it holds: white paper must give exactly 1 through
    /// every operator and the reference be bounded (see `SUM_BOUND`). The activity that the reference alone gives
    /// is kept for the calls whose image is white wherever the reference is.
    pub(super) fn prepare_white_paper(&mut self, reference: &[f32]) {
        let white = self.steps.iter().all(|s| [&s.down_x, &s.down_y, &s.up_x, &s.up_y].into_iter().all(keeps_white));
        let bounded = self.levels.iter().all(|lv| lv.reference.iter().all(|r| r.abs() <= BOUNDED));
        if white && bounded {
            let chunks = row_mask(reference, self.width, self.height);
            self.reference_activity = Some(self.activity_exact(&chunks));
            self.reference_free = Some(RowSpans::outside(&chunks));
        }
    }

    /// The columns to compute for `image`, for the value and, if `gradient`, for the gradient: the reference's if
    /// the image is 1 outside the reference's chunks holding something else, else every one; and whether they are
    /// the reference's.
    pub(super) fn activity(&self, image: &[f32], gradient: bool) -> Cow<'_, Activity> {
        match (&self.reference_free, &self.reference_activity) {
            (Some(free), Some(act)) if white_on(image, self.width, free) => Cow::Borrowed(act),
            _ => Cow::Owned(self.activity_dense(gradient)),
        }
    }

    /// Every column of every level (for the value only, without `gradient`).
    pub(super) fn activity_dense(&self, gradient: bool) -> Activity {
        let lv = &self.levels;
        let full = |rows: usize, width: usize| RowSpans {
            spans: std::iter::once(0..width).collect(),
            index: vec![(0, 1); rows],
        };
        let low = lv.iter().map(|level| full(level.height, level.width)).collect();
        let work = (0..LEVELS)
            .map(|l| {
                let (w, h) = (lv[l].width, lv[l].height);
                let next = lv.get(l + 1).map_or(0, |n| n.height);
                LevelSpans { own: full(h, w), normalized: full(h, w), band: full(h, w), coarse: full(next, w) }
            })
            .collect();
        let (mut up, mut fine, mut fine_readers) = (Vec::new(), Vec::new(), Vec::new());
        if gradient {
            up.push(RowSpans::empty());
            for (l, level) in lv.iter().enumerate() {
                fine.push(full(level.height, level.width));
                match lv.get(l + 1) {
                    Some(next) => {
                        up.push(full(next.height, next.width));
                        fine_readers.push(full(next.height, level.width));
                    }
                    None => fine_readers.push(RowSpans::empty()),
                }
            }
        }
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
        // Outside `work`, levels 0..4: J_l = 1 and U J_{l+1} = 1, the band 0, its normalized value 0 for both
        // images, the gradient with respect to it 0. Level 5: the band is J_5, 1 for both images past the
        // normalization's reach, twice (the gradient spreads back through it).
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
                    normalized: RowSpans::from_mask(&mask, h, |y| window(y, r), rx),
                    band: RowSpans::from_mask(&mask, h, |y| window(y, 2 * r), 2 * rx),
                    coarse: RowSpans::from_mask(&mask, next, coarse_rows, 2 * rx),
                }
            })
            .collect();
        let low = low.iter().map(rows).collect();
        let margin = self.up_sources(&up);
        Activity { low, work, up, fine, fine_readers, margin }
    }

    /// Row windows of the tables of a level's band pass: the outputs' own row, the normalized values' rows within
    /// the normalization's reach, the band's within twice; per row of the next level, its rows filtered for the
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
}

/// Whether `taps`, along rows (`apply`) and along columns (`combine_rows_in`), turns white paper (all 1) into
/// exactly 1: what the skip assumes outside its columns.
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

/// Whether `image` (rows of `width`) is exactly 1 on the columns `free` gives each row.
fn white_on(image: &[f32], width: usize, free: &RowSpans) -> bool {
    const ONE: u32 = 0x3f80_0000;
    const ROWS: usize = 16;
    image.par_chunks(ROWS * width.max(1)).enumerate().all(|(c, block)| {
        let mut other = [0u32; CHUNK];
        for (r, row) in block.chunks_exact(width.max(1)).enumerate() {
            for span in free.row(c * ROWS + r) {
                let chunks = row[span.clone()].chunks_exact(CHUNK);
                for &v in chunks.remainder() {
                    other[0] |= v.to_bits() ^ ONE;
                }
                for chunk in chunks {
                    for (o, &v) in other.iter_mut().zip(chunk) {
                        *o |= v.to_bits() ^ ONE;
                    }
                }
            }
        }
        other.iter().fold(0, |a, &o| a | o) == 0
    })
}

/// The chunks of the rows of `image` (`width x height`) holding a value other than 1.
fn row_mask(image: &[f32], width: usize, height: usize) -> RowMask {
    let mut mask = RowMask::empty(width, height);
    let words = mask.words;
    for (y, bits) in mask.bits.chunks_exact_mut(words.max(1)).enumerate().take(height) {
        for (k, chunk) in image[y * width..][..width].chunks(CHUNK).enumerate() {
            if chunk.iter().any(|&v| v != 1.0) {
                bits[k / 64] |= 1 << (k % 64);
            }
        }
    }
    mask
}

impl RowSpans {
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

    /// Per row, the columns outside the active chunks of `mask`.
    fn outside(mask: &RowMask) -> Self {
        let mut spans = Vec::new();
        let index = (0..mask.height)
            .map(|y| {
                let start = spans.len() as u32;
                mask.spans_inverse(y, &mut spans);
                (start, spans.len() as u32)
            })
            .collect();
        Self { spans, index }
    }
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

/// Which pixels of a `width x height` plane may hold something else than white paper gives there, through the
/// operators' taps exactly.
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
