//! `write_svg`: the sink that writes [`Lines`](regionink_core::Lines) as SVG, one path per
//! polyline with its kind as class (see [`crate::lines_picture::lines_svg`]).

use regionink_core::stage::{input, path_issues, write_sink};
use regionink_core::{Context, Inputs, Outputs, ParamDoc, ParamIssue, PortSpec, Stage, StageError, ValueKind};
use serde::{Deserialize, Serialize};

use crate::lines_picture::lines_svg;

/// Parameters of `write_svg`.
#[derive(Serialize, Deserialize, Clone, Debug, Default)]
#[serde(default, deny_unknown_fields)]
pub struct WriteSvgParams {
    /// Output file, relative to the graph folder.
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
    fn param_docs(&self) -> Vec<ParamDoc> {
        vec![ParamDoc::req("path", "output SVG file, relative to the graph folder")]
    }
    fn validate(&self, p: &Self::Params) -> Vec<ParamIssue> {
        path_issues("path", &p.path, "SVG")
    }
    fn inputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("lines", ValueKind::Lines, "the lines to write")]
    }
    fn outputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![]
    }
    fn effects(&self, p: &Self::Params) -> regionink_core::Effects {
        regionink_core::Effects::writes(&[("path", &p.path)])
    }
    fn run(&self, ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let lines = input(inputs, "lines")?.as_lines().ok_or_else(|| StageError::new("input `lines` is not Lines"))?;
        write_sink(ctx, &p.path, || Ok(lines_svg(lines).into_bytes()))
    }
}
