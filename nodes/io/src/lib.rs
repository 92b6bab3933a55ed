//! The sinks and the `exec` stage of regionink: everything that leaves the process.
//!
//! - [`visualize`]: an image, or one channel of buffers, as an 8-bit RGBA `Image` value (the
//!   visualizations are defined there, and only there).
//! - [`write_png`]: the same visualization written as an 8-bit PNG.
//! - [`write_exr`]: buffers or a float image as OpenEXR (`f32`, lossless).
//! - [`write_json`]: any value's payload as JSON.
//! - [`write_svg`]: lines as SVG; [`draw`]: lines as pictures and SVG.
//! - [`plot_loss`]: an optimization's history as a chart, SVG and PNG (drawn with
//!   `regionink_draw::chart`).
//! - [`exec`]: runs an external program as a stage (the plugin protocol is documented there).
//! - Drawings from other tools: [`load_svg`] (an SVG's polylines as lines, through usvg) and
//!   [`load_exr`] (a depth pass as buffers); [`exr_layout`] is the EXR layout of buffers that
//!   `write_exr` writes for compositors and `load_exr` reads back (channel names, background
//!   depth, the camera as `worldToCamera` / `worldToNDC`).
//!
//! **Invariant:** every file a stage here writes goes through `Context::write_file`, every file
//! it depends on through `Context::read_file` / `depend_on_file`; the only exception is `exec`'s
//! scratch folder, a fresh temporary directory deleted after the run.
//!
//! **Invariant:** same value and parameters, same bytes: encoders run single-threaded with fixed
//! settings and write no timestamps.

mod codec;
pub mod exec;
pub mod exr_layout;
pub mod lines_picture;
pub mod load_exr;
pub mod load_svg;
pub mod plot_loss;
pub mod visualize;
pub mod write_animation;
pub mod write_exr;
pub mod write_json;
pub mod write_png;
pub mod write_svg;

pub use codec::ExrCompression;
pub use exec::{Exec, ExecParams, StructuredFormat};
pub use load_exr::{LoadExr, LoadExrParams};
pub use load_svg::{LoadSvg, LoadSvgParams};
pub use plot_loss::{PlotLossParams, PlotLossStage};
pub use visualize::{Visualize, VisualizeParams, visualize};
pub use write_animation::{WriteAnimation, WriteAnimationParams};
pub use write_exr::{WriteExr, WriteExrParams};
pub use write_json::{WriteJson, WriteJsonParams};
pub use write_png::{Channel, WritePng, WritePngParams};
pub use write_svg::{WriteSvg, WriteSvgParams};

/// Registers `visualize`, `write_png`, `write_animation`, `write_exr`, `write_json`, `write_svg`, `plot_loss`,
/// `exec`, `load_svg` and `load_exr`.
pub fn register(registry: &mut regionink_core::Registry) {
    registry.register(Visualize);
    registry.register(WritePng);
    registry.register(WriteAnimation);
    registry.register(WriteExr);
    registry.register(WriteJson);
    registry.register(WriteSvg);
    registry.register(PlotLossStage);
    registry.register(Exec);
    registry.register(LoadSvg);
    registry.register(LoadExr);
}

#[cfg(test)]
mod tests {
    use regionink_core::{DynStage, Registry};

    #[test]
    fn registers_every_stage_with_documented_defaults() {
        let mut registry = Registry::new();
        super::register(&mut registry);
        assert_eq!(
            registry.names(),
            [
                "exec",
                "load_exr",
                "load_svg",
                "plot_loss",
                "visualize",
                "write_animation",
                "write_exr",
                "write_json",
                "write_png",
                "write_svg"
            ]
        );
        for stage in registry.iter() {
            // Every field of the defaults is documented, in order.
            let defaults = stage.default_params_ron();
            let parsed = stage.parse_params(&defaults).expect("defaults parse");
            let names: Vec<&str> = stage.param_docs().iter().map(|d| d.name).collect();
            let fields: Vec<String> = defaults
                .trim_start_matches('(')
                .trim_end_matches(')')
                .split(',')
                .filter_map(|f| f.split_once(':').map(|(k, _)| k.to_string()))
                .filter(|k| !k.contains('"') && !k.is_empty())
                .collect();
            assert_eq!(names, fields, "{}: {defaults}", stage.name());
            // Sinks, loaders and `exec` need a path or a program; `visualize` works with its
            // defaults, and `plot_loss` needs one of its two optional paths (its `validate` says so).
            let needs_a_param = !["visualize", "plot_loss"].contains(&stage.name());
            assert_eq!(stage.param_docs().iter().any(|d| d.required), needs_a_param, "{}", stage.name());
            // Unknown fields are refused.
            assert!(stage.parse_params("(no_such_field: 1)").is_err(), "{}", stage.name());
            let _ = DynStage::inputs(stage.as_ref(), &parsed);
            // Sinks, and `exec` with no ports declared, have no outputs; `visualize` and the
            // loaders have one.
            let outputs: Vec<String> = DynStage::outputs(stage.as_ref(), &parsed).into_iter().map(|p| p.name).collect();
            let expected: &[&str] = match stage.name() {
                "visualize" => &["image"],
                "load_svg" => &["lines"],
                "load_exr" => &["buffers"],
                _ => &[],
            };
            // The blank defaults of a required path are validation issues.
            if needs_a_param && stage.name().starts_with("load_") {
                assert_eq!(stage.validate(&parsed)[0].param, "path", "{}", stage.name());
            }
            assert_eq!(outputs, expected, "{}", stage.name());
        }
    }
}
