//! The gradient back through the pyramid. Each band pass leaves the gradient with respect to its band, unscaled,
//! and `U^T` of it; with `L_l = J_l - U J_{l+1}` and `J_{l+1} = D J_l`, level by level from the coarsest,
//! `dJ_l = c_l dL_l + D^T (dJ_{l+1} - c_l U^T dL_l)`, `c_l` the derivative of the distance with respect to the
//! level's sum of squares.

use rayon::prelude::*;

use super::nlpd::{LEVELS, Nlpd};
use super::planes::{TASK_PIXELS, columns_first, min_len, rows_first};
use super::spans::gaps;
use super::white_paper::Activity;

impl Nlpd {
    /// Into `grad` (level 0's band gradient, unscaled, on entry): the gradient of the distance with respect to the
    /// image. `gs[l]` holds level `l`'s band gradient (`l >= 1`; used as scratch), `ut[l + 1]` `U^T` of level `l`'s
    /// on the columns of `act.up[l + 1]`, `sums` the levels' sums of squared differences.
    pub(super) fn adjoint(
        &self,
        grad: &mut [f32],
        gs: &mut [Vec<f32>],
        ut: &[Vec<f32>],
        sums: &[f64; LEVELS],
        act: &Activity,
    ) {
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
            dense = self.activity_dense(true);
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
                columns_first(&step.up_y_t, &step.up_x_t, fine, w, coarse, w2, &act.up[l + 1], false, |r, o, span| {
                    for (o, &u) in o[span.clone()].iter_mut().zip(&r[span]) {
                        *o -= c * u;
                    }
                });
            } else {
                let (ut, spans) = (&ut[l + 1], &act.up[l + 1]);
                let rows = (TASK_PIXELS / w2).max(1);
                let min = min_len(coarse.len());
                coarse.par_chunks_mut(rows * w2).zip(ut.par_chunks(rows * w2)).with_min_len(min).enumerate().for_each(
                    |(k, (o, u))| {
                        for (r, (o, u)) in o.chunks_exact_mut(w2).zip(u.chunks_exact(w2)).enumerate() {
                            for span in spans.row(k * rows + r) {
                                for (o, &u) in o[span.clone()].iter_mut().zip(&u[span.clone()]) {
                                    *o -= c * u;
                                }
                            }
                        }
                    },
                );
            }
            let written = (l == 0 && !dense_adjoint).then_some(own0);
            rows_first(step, coarse, w2, fine, w, &act.fine[l], &act.fine_readers[l], written, c);
        }
    }
}
