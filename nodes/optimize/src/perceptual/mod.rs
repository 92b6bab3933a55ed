//! The perceptual distance P of SPEC 5, behind the [`Perceptual`] trait, and its one metric, [`Nlpd`].
//!
//! The metric is the normalized Laplacian pyramid distance of Laparra, Ballé, Berardino and Simoncelli
//! ("Perceptual image quality assessment using a normalized Laplacian pyramid", 2016), computed as their
//! reference MATLAB code `NLP_dist.m` does: a 6-level Laplacian pyramid (Burt & Adelson 1983, 5-tap filter
//! `[0.05, 0.25, 0.4, 0.25, 0.05]`), each band divided by `sigma_b + F2_b * |band|`, and the distance the mean
//! over the levels of the root mean squared difference of the normalized bands. The constants (`sigmas`, the
//! 5x5 `F2` filters) are the ones of `NLP_dist.m` (`DN_filters`, learnt by its authors on the McGill data set).
//!
//! Boundaries as in the MATLAB code: the low-pass filter before decimation mirrors the edge sample
//! (`imfilter 'symmetric'`), the expansion replicates a 1-pixel border and zero-pads the rest, and the
//! divisive normalization is a 2-D convolution with zero padding (`conv2 'same'`). The one departure: the mean at
//! level `k` (0-based) divides by `frame_pixels / 4^k` rather than by the level's own pixel count, so that a
//! window cut out of a white frame gives the value of the whole frame, provided the window's origin is a multiple
//! of 32 px on each axis (the decimation grids then agree) and at least 128 px of white lie between the drawing
//! and the window's border: the pyramid itself spreads a stroke over 62 px, and the coarsest level's
//! normalization reads 32-px neighbours of a low-pass image that is 1 on white paper but 0 past the border.
//! The gradient is then the frame's too over the drawing and 64 px around it.
//!
//! The reference's normalized pyramid is computed once. Every operator is separable, stored per axis as lists of
//! taps (with their regular interior computed as a stencil) and applied to rows and to whole spans of rows at a
//! time; the gradient runs through their transposes, and through the normalization (the `|.|` inside it included,
//! with `sign(0) = 0`) by hand. Each level's band is made, normalized and differentiated in one pass over row
//! blocks that recompute the few rows at their seams (and take `U^T` of their output on the way), so it is never
//! stored. Storage is `f32`, sums `f64`, taken row by row, then over fixed blocks of rows whatever the blocks the
//! rows are computed in, so the results are the same bits whatever the thread count. White paper is skipped
//! exactly (`white_paper`): every pass computes only the columns, row by row, that may hold something else.
//!
//! Cost: linear in the pixels drawn on, the coarser levels adding some; the last adjoint pass and the scan of the
//! image are linear in the window. Memory: the reference's normalized pyramid, an image of scratch (kept for the
//! next call), the columns of each row of each level (tens of kilobytes), a few rows per thread.
//!
//! The files:
//! - `taps`: 1-D linear operators as lists of taps (the pyramid's decimation and expansion, their transposes),
//!   applied along a row or down whole rows at a time, and the weighted sums of rows they share.
//! - `planes`: those operators applied to 2-D planes on given columns of each row, in parallel row blocks
//!   (columns first, or rows first through a filtered buffer), `U^T` one output row at a time.
//! - `normalize`: one pyramid level's divisive normalization (`sigma + F2 * |band|`), the normalized difference
//!   to the reference and its pointwise gradient, fused in one pass.
//! - `band`: a level's band pass: the band made, normalized, summed and differentiated row block by row block.
//! - `nlpd`: [`Nlpd`] itself: its levels and steps, the reference's normalized pyramid built once, the low-pass
//!   images of a call, the value.
//! - `adjoint`: the gradient back through the pyramid, finest level last.
//! - `white_paper`: which columns of each row of each level may differ from what white paper gives there (the
//!   rest is written as white paper gives it, the same bits as computing it).
//! - `spans`: columns per row as sorted spans, and the span arithmetic the passes share.
//! - `buffer`: per-thread scratch rows reused between tasks.
//!
//! The tests check the value against a literal transcription of `NLP_dist.m` (`matlab`, tests only) and the
//! gradient against its finite differences.

mod adjoint;
mod band;
mod buffer;
mod nlpd;
mod normalize;
mod planes;
mod spans;
mod taps;
mod white_paper;

#[cfg(test)]
mod matlab;
#[cfg(test)]
mod tests;

pub use nlpd::Nlpd;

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
