//! Optimisation and thresholding of regionink (SPEC 5 and 6).
//!
//! - [`coverage`]: strokes rasterised once into sparse, pixel-major coverage lists; the
//!   black-on-white composite and its exact derivative.
//! - [`region`], [`perceptual`], [`density`]: the three terms R, P, D with analytic gradients.
//! - [`objective`]: S = w1 R + w2 P + w3 D over one map, and the figure 9 ablations.
//! - [`optimizer`]: Adam / gradient descent, rounds and intermittent thresholding.
//! - [`threshold`]: priorities below tau deleted, regions merged, the map rebuilt and checked.
//! - [`stage`]: the stages `optimize`, `threshold`, `simplified_image`, `priorities_image`.
//! - [`plot`]: the `plot_loss` sink: the objective's terms per round as SVG and PNG.
//!
//! **Invariant:** deterministic: every parallel sum is over fixed chunks combined in order, so
//! the same map and parameters give the same bits whatever the thread count.

pub mod coverage;
pub mod density;
pub mod objective;
pub mod optimizer;
pub mod perceptual;
pub mod plot;
pub mod region;
pub mod threshold;

#[cfg(test)]
pub(crate) mod testutil;

pub mod stage;

pub use objective::Ablation;
pub use optimizer::{Optimiser, OptimizeParams, optimize};
pub use plot::PlotLossStage;
pub use stage::{OptimizeStage, PrioritiesImageStage, SimplifiedImageStage, ThresholdStage};
pub use threshold::threshold;

/// Registers `optimize`, `threshold`, `simplified_image`, `priorities_image` and `plot_loss`.
pub fn register(registry: &mut regionink_core::Registry) {
    registry.register(OptimizeStage);
    registry.register(ThresholdStage);
    registry.register(SimplifiedImageStage);
    registry.register(PrioritiesImageStage);
    registry.register(PlotLossStage);
}

#[cfg(test)]
mod tests {
    #[test]
    fn registers_the_stages_with_documented_defaults() {
        let mut registry = regionink_core::Registry::new();
        super::register(&mut registry);
        let mut names = registry.names();
        names.sort();
        assert_eq!(names, ["optimize", "plot_loss", "priorities_image", "simplified_image", "threshold"]);
        assert_eq!(registry.parameter_contract_problems(), Vec::<String>::new());
        for name in names {
            let stage = registry.get(name).unwrap();
            let defaults = stage.default_params_ron();
            let parsed = stage.parse_params(&defaults).expect("defaults parse");
            // Every parameter is documented.
            assert_eq!(defaults.matches(':').count(), stage.param_docs().len(), "{name}: {defaults}");
            if name != "plot_loss" {
                assert!(stage.validate(&parsed).is_empty(), "{name}");
            }
        }
    }
}
