//! Line extraction of regionink (SPEC 2): the `extract_lines` stage.
//!
//! From a [`Scene`](regionink_core::Scene), the [`Camera`](regionink_core::Camera) and the
//! [`Buffers`](regionink_core::Buffers) that `render_buffers` drew with it, to
//! [`Lines`](regionink_core::Lines): the visible occluding contours, boundaries and creases as
//! image-space polylines whose vertices remember their 3D point, depth, mesh edge and object.
//!
//! - [`weld`]: vertices merged by position (seams must not become boundaries).
//! - [`topology`]: edge adjacency and the classification of edges into kinds.
//! - [`visibility`]: the depth test of one sample, on the line's own side.
//! - [`segments`]: near-plane and frame clipping, sampling, splitting by visibility.
//! - [`polylines`]: visible pieces joined at degree-2 vertices into polylines.
//! - [`extract`]: the pipeline; [`stage`]: the stage; [`params`]: its parameters.
//!
//! **Invariant:** no panic on any input (non-manifold, degenerate, non-finite, empty, camera
//! inside a mesh); no file I/O; the output is the same for any thread count.

// `!(x > y)` is how this crate says "not greater, or NaN": every such test must reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod extract;
pub mod params;
pub mod polylines;
pub mod segments;
pub mod stage;
pub mod topology;
pub mod visibility;
pub mod weld;

pub use extract::{Stats, extract, extract_with_stats};
pub use params::ExtractLinesParams;
pub use stage::ExtractLines;

/// Registers `extract_lines`.
pub fn register(registry: &mut regionink_core::Registry) {
    registry.register(ExtractLines);
}

#[cfg(test)]
mod tests {
    use regionink_core::Stage;

    #[test]
    fn registers_the_stage_with_documented_defaults() {
        let (names, problems) = regionink_core::Registry::check_registration(super::register, &[]);
        assert_eq!((names, problems), (vec!["extract_lines".to_string()], vec![]));
        let stage = super::ExtractLines;
        assert_eq!(stage.outputs(&Default::default())[0].name, "lines");
    }
}
