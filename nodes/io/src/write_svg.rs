//! `write_svg`: the sink that writes [`Lines`](regionink_core::Lines) as SVG, one path per
//! polyline with its kind as class (see [`crate::lines_picture::lines_svg`]).

use regionink_core::stage::{typed_input, write_sink};
use regionink_core::{Context, Inputs, Outputs, Params, PortSpec, Stage, StageError, ValueKind};
use serde::{Deserialize, Serialize};

use crate::lines_picture::lines_svg;

/// Parameters of `write_svg`.
#[derive(Serialize, Deserialize, Clone, Debug, Default, Params)]
#[serde(default, deny_unknown_fields)]
pub struct WriteSvgParams {
    /// output SVG file, relative to the graph folder
    #[param(required, writes = "SVG")]
    pub path: String,
}

/// The `write_svg` stage.
pub struct WriteSvg;

impl Stage for WriteSvg {
    type Params = WriteSvgParams;

    fn name(&self) -> &'static str {
        "write_svg"
    }
    fn version(&self) -> u32 {
        1
    }
    fn doc(&self) -> &'static str {
        "Writes lines as SVG: one path per polyline, class contour | boundary | crease, id line-N; black 1 px \
         strokes on white, the same picture write_png draws."
    }
    fn inputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("lines", ValueKind::Lines, "the lines to write")]
    }
    fn run(&self, ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let lines = typed_input::<regionink_core::Lines>(inputs, "lines")?;
        write_sink(ctx, &p.path, || Ok(lines_svg(lines).into_bytes()))
    }
}
