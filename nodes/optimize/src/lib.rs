//! Optimization of regionink (SPEC 5); thresholding (SPEC 6) is `regionink_planar::threshold`.
//!
//! - [`coverage`]: strokes rasterized once into sparse, pixel-major coverage lists; the
//!   black-on-white composite and its exact derivative.
//! - [`region`], [`perceptual`], [`density`]: the three terms R, P, D with analytic gradients.
//! - [`objective`]: S = w1 R + w2 P + w3 D over one map, and the figure 9 ablations.
//! - [`optimizer`]: Adam / gradient descent, rounds and intermittent thresholding.
//! - [`temporal`]: coherence across frames: curves matched through the mesh edges they lie on,
//!   keyframes' priors, and the temporal term T.
//! - [`stage`]: the stages `optimize` and `priorities_image`.
//!
//! **Invariant:** deterministic: every parallel sum is over fixed chunks combined in order, so
//! the same map and parameters give the same bits whatever the thread count.

pub mod coverage;
pub mod density;
pub mod objective;
pub mod optimizer;
pub mod perceptual;
pub mod region;
pub mod temporal;

#[cfg(test)]
pub(crate) mod testutil;

pub mod stage;

pub use objective::Ablation;
pub use optimizer::{OptimizeParams, Optimizer, optimize};
pub use stage::{OptimizeStage, PrioritiesImageStage};

/// Registers `optimize` and `priorities_image`.
pub fn register(registry: &mut regionink_core::Registry) {
    registry.register(OptimizeStage);
    registry.register(PrioritiesImageStage);
}

#[cfg(test)]
mod tests {
    #[test]
    fn registers_the_stages_with_documented_defaults() {
        let (names, problems) = regionink_core::Registry::check_registration(super::register, &[]);
        assert_eq!((names, problems), (vec!["optimize".to_string(), "priorities_image".to_string()], vec![]));
        // Every parameter is documented (none of their defaults nests).
        let mut registry = regionink_core::Registry::new();
        super::register(&mut registry);
        for stage in registry.iter() {
            let defaults = stage.default_params_ron();
            assert_eq!(defaults.matches(':').count(), stage.param_docs().len(), "{defaults}");
        }
    }
}
