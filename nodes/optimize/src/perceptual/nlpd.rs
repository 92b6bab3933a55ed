//! [`Nlpd`]: the levels and the operators between them, the reference's normalized pyramid built once, the
//! low-pass images of a call and the value (the gradient is `adjoint`'s).

use std::borrow::Cow;
use std::fmt;
use std::ops::Range;
use std::sync::Mutex;

use super::Perceptual;
use super::band::GradOut;
use super::buffer::Buffer;
use super::normalize::Level;
use super::planes::{TASK_PIXELS_BAND, columns_first, expand_rows};
use super::spans::RowSpans;
use super::taps::Taps;
use super::white_paper::{Activity, SUM_BOUND};

/// Pyramid levels (`N_levels` of `NLP_dist.m`).
pub(super) const LEVELS: usize = 6;

/// The normalized Laplacian pyramid distance (Laparra, Ballé, Berardino, Simoncelli 2016).
pub struct Nlpd {
    pub(super) width: usize,
    pub(super) height: usize,
    pub(super) pixels: usize,
    pub(super) frame_pixels: f64,
    pub(super) levels: Vec<Level>,
    pub(super) steps: Vec<Step>,
    /// The columns of each row outside the reference's chunks holding a value other than 1; `None` if the skip is
    /// not to be used (every pixel is then computed).
    pub(super) reference_free: Option<RowSpans>,
    /// The columns to compute where the image is 1 at those columns, pixel-exact.
    pub(super) reference_activity: Option<Activity>,
    /// Pixels of one task of the normalization pass (a field so that tests can put seams everywhere).
    pub(super) band_task_pixels: usize,
    /// Rows of one task of the normalization pass (0: from the thread count); the results do not depend on it.
    pub(super) band_task_rows: usize,
    pub(super) pool: Mutex<Vec<Scratch>>,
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
            reference_free: None,
            reference_activity: None,
            band_task_pixels: TASK_PIXELS_BAND,
            band_task_rows: 0,
            pool: Mutex::new(Vec::new()),
        };
        if pixels == 0 {
            return nlpd;
        }
        let (mut w, mut h) = (width, height);
        for l in 0..LEVELS {
            nlpd.levels.push(Level::new(l, w, h, frame_pixels));
            if l + 1 < LEVELS {
                nlpd.steps.push(Step::new(w, h));
                (w, h) = (w.div_ceil(2), h.div_ceil(2));
            }
        }
        let reference = conform(reference, pixels);
        let mut scratch = Scratch::new(&nlpd.levels);
        let bands = nlpd.pyramid(&reference, &mut scratch);
        for (level, band) in nlpd.levels.iter_mut().zip(&bands) {
            level.reference = level.normalized_band(band);
        }
        nlpd.give_back(scratch);
        nlpd.prepare_white_paper(&reference);
        nlpd
    }

    fn take_scratch(&self) -> Scratch {
        let cached = self.pool.lock().unwrap_or_else(|e| e.into_inner()).pop();
        cached.unwrap_or_else(|| Scratch::new(&self.levels))
    }

    fn give_back(&self, scratch: Scratch) {
        self.pool.lock().unwrap_or_else(|e| e.into_inner()).push(scratch);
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
    pub(super) fn band<'a>(&'a self, l: usize, image: &'a [f32], s: &'a Scratch) -> Band<'a> {
        if l + 1 == LEVELS {
            return Band::Low(&s.low[l]);
        }
        let fine = if l == 0 { image } else { &s.low[l] };
        Band::Expanded { fine, coarse: &s.low[l + 1], coarse_width: self.levels[l + 1].width, step: &self.steps[l] }
    }

    /// The whole pyramid of `image`: its bands, level by level (every pixel computed).
    pub(super) fn pyramid(&self, image: &[f32], s: &mut Scratch) -> Vec<Vec<f32>> {
        let all = self.activity_dense(false);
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

    /// The distance of `image` (`pixels` values), and its gradient into `grad` (same length) if asked.
    fn evaluate(&self, image: &[f32], grad: Option<&mut [f32]>) -> f64 {
        // On a thread of the pool (its parallel loops then start there, not each from outside).
        rayon::scope(|_| self.evaluate_here(image, grad))
    }

    fn evaluate_here(&self, image: &[f32], grad: Option<&mut [f32]>) -> f64 {
        let act = self.activity(image, grad.is_some());
        let mut grad = grad;
        let check = matches!(act, Cow::Borrowed(_));
        match self.evaluate_on(image, grad.as_deref_mut(), &act, check) {
            Some(distance) => distance,
            None => {
                let dense = self.activity_dense(grad.is_some());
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
            self.adjoint(grad, &mut gs, &ut, &sums, act);
        }
        s.grad = gs;
        s.up = ut;
        self.give_back(s);
        Some(distance)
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

/// The operators between level `l` and level `l + 1`, per axis, and their adjoints.
pub(super) struct Step {
    pub(super) down_x: Taps,
    pub(super) down_y: Taps,
    pub(super) up_x: Taps,
    pub(super) up_y: Taps,
    pub(super) down_x_t: Taps,
    pub(super) down_y_t: Taps,
    pub(super) up_x_t: Taps,
    pub(super) up_y_t: Taps,
}

impl Step {
    pub(super) fn new(width: usize, height: usize) -> Self {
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
pub(super) struct Scratch {
    /// Low-pass images `J_l` (index 0 unused: it is the image); 1 outside the columns of `seen`.
    pub(super) low: Vec<Vec<f32>>,
    /// The columns of each `low` image last computed.
    seen: Vec<Option<RowSpans>>,
    /// Per level the gradient with respect to the band, then to the low-pass image (index 0 unused: it is the
    /// caller's output).
    pub(super) grad: Vec<Vec<f32>>,
    /// Per level `l + 1`, `U^T` of the gradient with respect to band `l` (index 0 unused).
    pub(super) up: Vec<Vec<f32>>,
}

impl Scratch {
    pub(super) fn new(levels: &[Level]) -> Self {
        let alloc =
            |v: f32| levels.iter().enumerate().map(|(l, lv)| vec![v; if l > 0 { lv.pixels() } else { 0 }]).collect();
        let seen = levels.iter().map(|_| None).collect();
        Self { low: alloc(1.0), seen, grad: alloc(0.0), up: alloc(0.0) }
    }
}

/// Where the band-pass image of a level comes from.
#[derive(Clone, Copy)]
pub(super) enum Band<'a> {
    /// `L = fine - U coarse` (levels 0..4).
    Expanded { fine: &'a [f32], coarse: &'a [f32], coarse_width: usize, step: &'a Step },
    /// The last low-pass image itself (level 5).
    Low(&'a [f32]),
}

impl Band<'_> {
    /// Rows `range` (of width `width`) of the band, each row `y` at least on the columns `spans(y)` (the rest is
    /// whatever the buffer held); `window(k)` must hold the spans of the rows of `range` reading row `k` of the
    /// coarse image.
    pub(super) fn rows<'s>(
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
