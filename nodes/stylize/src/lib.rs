//! Stylization and compositing of regionink (SPEC 7, paper 4.1).
//!
//! - [`geometry`]: curves resampled and displaced (smoothing, wobble) once; strokes and fills
//!   both read them, so fills meet lines after stylization.
//! - [`long_strokes`]: curves joined through junctions into long strokes.
//! - [`rings`]: each region's boundary as rings of curves and frame edges.
//! - [`style`]: the stroke modifiers, the region styles, and [`style::stylize`].
//! - [`surface`]: curve points anchored to the rest-pose surface, for noise that moves with the
//!   object (`space: Surface`).
//! - [`outline`]: a stroke's width profile as polygons; [`composite`]: the styled drawing rasterized (tiny-skia) and as SVG.
//! - [`stage`]: the stages `stylize` and `composite`.
//!
//! **Invariant:** deterministic: seeds drive every random choice and parallel work is collected
//! in order.

pub mod composite;
pub mod geometry;
pub mod long_strokes;
pub mod outline;
pub mod rings;
pub mod stage;
pub mod style;
pub mod surface;

pub use stage::{CompositeStage, StylizeStage};
pub use style::{RegionStyle, StrokeModifier, StyleParams, stylize};

/// Registers `stylize` and `composite`.
pub fn register(registry: &mut regionink_core::Registry) {
    registry.register(StylizeStage);
    registry.register(CompositeStage);
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use regionink_core::{Context, Inputs, Stage, Value};

    #[test]
    fn registers_the_stages_with_documented_defaults() {
        let (names, problems) = regionink_core::Registry::check_registration(super::register, &[]);
        assert_eq!(names, ["composite", "stylize"]);
        assert_eq!(problems, Vec::<String>::new());
        // A look written the way the docs show it parses.
        let mut registry = regionink_core::Registry::new();
        super::register(&mut registry);
        let stylize = registry.get("stylize").unwrap();
        let p = stylize
            .parse_params(
                "(strokes: [Smooth(radius: 2.0), Wobble(amplitude: 2.0, wavelength: 60.0, seed: 1), Width(2.5), \
                 Taper(length: 24.0, min: 0.35), Sketchy(passes: 3, jitter: 1.2, overshoot: 5.0, seed: 1), \
                 Colour((28, 28, 32)), Opacity(0.9)], regions: Toon(base: Flat((200, 180, 150)), lights: \
                 [(direction: (0.0, 1.0, 0.5), colour: (255, 255, 255), intensity: 0.8)], ambient: 0.3, bands: 3))",
            )
            .expect("the documented look parses");
        assert!(stylize.validate(&p).is_empty());
        let bad = stylize.parse_params("(strokes: [Opacity(2.0)], chain_angle: 400.0)").unwrap();
        let issues = stylize.validate(&bad);
        assert_eq!(issues.len(), 2, "{issues:?}");
    }

    #[test]
    fn surface_noise_without_lines_is_an_error_that_names_the_parameter() {
        let registry = {
            let mut r = regionink_core::Registry::new();
            super::register(&mut r);
            r
        };
        let stylize = registry.get("stylize").unwrap();
        let p = stylize
            .parse_params("(strokes: [Wobble(amplitude: 2.0, wavelength: 60.0, seed: 1, space: Surface), Width(2.0)])")
            .expect("space: Surface parses");
        assert!(stylize.validate(&p).is_empty());
        let map = regionink_planar::synthetic::random_map(1, 120, 80, 6);
        let buffers = regionink_planar::synthetic::fake_buffers(120, 80);
        let inputs: Inputs = [
            ("drawing".to_string(), Value::PlanarMap(Arc::new(map))),
            ("buffers".to_string(), Value::Buffers(Arc::new(buffers))),
        ]
        .into();
        let ctx = Context::detached("stylize", std::path::Path::new("."));
        let err = stylize.run(&ctx, &inputs, &p).unwrap_err();
        assert_eq!(err.param.as_deref(), Some("strokes"), "{err}");
        assert!(err.to_string().contains("connect the `lines` input"), "{err}");
    }

    #[test]
    fn a_planar_map_without_buffers_is_a_clear_error() {
        let map = regionink_planar::synthetic::random_map(1, 120, 80, 6);
        let inputs: Inputs = [("drawing".to_string(), Value::PlanarMap(Arc::new(map)))].into();
        let ctx = Context::detached("stylize", std::path::Path::new("."));
        let err = super::StylizeStage.run(&ctx, &inputs, &Default::default()).unwrap_err();
        assert!(err.to_string().contains("connect `buffers`"), "{err}");
        let buffers = regionink_planar::synthetic::fake_buffers(120, 80);
        let map = regionink_planar::synthetic::random_map(1, 120, 80, 6);
        let inputs: Inputs = [
            ("drawing".to_string(), Value::PlanarMap(Arc::new(map.clone()))),
            ("buffers".to_string(), Value::Buffers(Arc::new(buffers))),
        ]
        .into();
        let out = super::StylizeStage.run(&ctx, &inputs, &Default::default()).unwrap();
        let styled = out["styled"].as_styled().unwrap().clone();
        // Every curve of an unsimplified map is drawn.
        let drawn: usize = styled.strokes.iter().map(|s| s.curves.len()).sum();
        assert_eq!(drawn, map.curves.len());
    }
}
