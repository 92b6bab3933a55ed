//! Planar map of regionink (SPEC 3, 4 and 6): the `planar_map`, `prefilter` and `threshold`
//! stages, and the pictures `planar_image`, `write_planar_svg` and `simplified_image`. Every
//! algorithm that builds or rebuilds a planar map lives here.
//!
//! - [`build`]: input clean-up (point merging, dangling-end snapping: extensions of the paper),
//!   spade's constrained Delaunay triangulation, regions, curves, variables.
//! - [`labels`]: the region-label image at depth-buffer resolution, background flags and depth
//!   percentiles.
//! - [`correspond`]: curves of two frames matched through the mesh edges they lie on (SPEC 9),
//!   and the priors a keyframe's decisions give another frame.
//! - [`prefilter`]: short interior curves, small islands and (extension) sub-pixel slivers
//!   removed until nothing changes; the initial z.
//! - [`threshold`]: the map rebuilt from the curves kept (below tau deleted, or any keep-set),
//!   regions merged by union-find, the SPEC 6 invariant checked on every run.
//! - [`silhouettes`] (extension): silhouettes before details, the post-pass on thresholding's
//!   keep-set that keeps an object's outline while lines inside it are kept.
//! - [`debug`]: figure 6a / 6b pictures; [`stage`]: the map stages; [`simplified`]: `threshold`
//!   and `simplified_image` (figure 6c); [`synthetic`]: the benchmarks' busy drawing.
//!
//! **Invariant:** no panic on any input; no file I/O except the SVG sink's, through its
//! `Context`; deterministic whatever the thread count (the parallel steps are rayon maps over
//! fixed chunks, collected in input order).

// `!(x > y)` is how this crate says "not greater, or NaN".
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod build;
pub mod correspond;
pub mod debug;
pub mod labels;
pub mod prefilter;
pub mod silhouettes;
pub mod simplified;
pub mod stage;
pub mod synthetic;
pub mod threshold;

pub use build::{Tolerances, Topology, build_topology, segments_of};
pub use prefilter::{Coherence, PrefilterParams, initial_z, prefilter, prefilter_coherent};
pub use silhouettes::{Restored, keep_silhouettes};
pub use simplified::{SimplifiedImageStage, ThresholdStage};
pub use stage::{PlanarImageStage, PlanarMapParams, PlanarMapStage, PrefilterStage, WritePlanarSvgStage, planar_map};
pub use threshold::{
    RegionColours, colour_by_patch, colour_by_surface, patch_keys, rebuild, surface_keys, threshold, threshold_with,
    unsimplified,
};

/// Registers `planar_map`, `prefilter`, `planar_image`, `write_planar_svg`, `threshold` and
/// `simplified_image`.
pub fn register(registry: &mut regionink_core::Registry) {
    registry.register(PlanarMapStage);
    registry.register(PrefilterStage);
    registry.register(PlanarImageStage);
    registry.register(WritePlanarSvgStage);
    registry.register(ThresholdStage);
    registry.register(SimplifiedImageStage);
}

#[cfg(test)]
mod tests {
    #[test]
    fn registers_the_stages_with_documented_defaults() {
        let (names, problems) = regionink_core::Registry::check_registration(super::register, &["write_planar_svg"]);
        assert_eq!(
            names,
            ["planar_image", "planar_map", "prefilter", "simplified_image", "threshold", "write_planar_svg"]
        );
        assert_eq!(problems, Vec::<String>::new());
    }
}
