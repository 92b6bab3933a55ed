//! The `extract_lines` stage: ports, parameters and the call into [`crate::extract`].

use std::sync::Arc;

use regionink_core::stage::{outputs, typed_input};
use regionink_core::{Context, Inputs, Outputs, ParamIssue, PortSpec, Stage, StageError, Value, ValueKind};

use crate::extract::extract_with_stats;
use crate::params::{self, ExtractLinesParams};

/// The `extract_lines` stage.
pub struct ExtractLines;

impl Stage for ExtractLines {
    type Params = ExtractLinesParams;

    fn name(&self) -> &'static str {
        "extract_lines"
    }

    fn version(&self) -> u32 {
        3
    }

    fn doc(&self) -> &'static str {
        "Finds the visible occluding contours, boundaries and creases of the scene's meshes (vertices welded \
         by position first), tests them against the depth buffer, splits them where visibility changes, clips \
         them to the image and chains them into polylines at degree-2 vertices. Also each triangle's surface \
         patch (its piece of surface between boundaries, creases and material boundaries: what region \
         colours keyed `ByPatch` follow)."
    }

    fn validate(&self, p: &Self::Params) -> Vec<ParamIssue> {
        params::validate(p)
    }

    fn inputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![
            PortSpec::new("scene", ValueKind::Scene, "the meshes"),
            PortSpec::new("camera", ValueKind::Camera, "the camera the buffers were rendered with"),
            PortSpec::new("buffers", ValueKind::Buffers, "depth, normal and object-id buffers from render_buffers"),
        ]
    }

    fn outputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("lines", ValueKind::Lines, "visible feature lines as image-space polylines")]
    }

    fn run(&self, ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let scene = typed_input::<regionink_core::Scene>(inputs, "scene")?;
        let camera = typed_input::<regionink_core::Camera>(inputs, "camera")?;
        let buffers = typed_input::<regionink_core::Buffers>(inputs, "buffers")?;
        let (lines, stats) = extract_with_stats(ctx, scene, camera, buffers, p)?;
        if !(p.contours || p.boundaries || p.creases) {
            ctx.warn("every kind is switched off (contours, boundaries, creases): no line is extracted");
        } else if lines.polylines.is_empty() {
            let found: usize = stats.candidates.iter().sum();
            ctx.warn(format!("no visible line: {found} candidate feature edge(s), none visible in the image"));
        }
        Ok(outputs([("lines", Value::Lines(Arc::new(lines)))]))
    }
}
