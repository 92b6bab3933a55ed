//! An example third-party plugin crate: one stage, `fog_shade`, that turns depth buffers into
//! a foggy grey-blue picture. It depends only on `regionink-core` for the stage contract; its
//! `main` adds the stage to the built-in registry and hands over to the regionink CLI.

use std::sync::Arc;

use regionink_core::stage::{input, outputs, require_finite};
use regionink_core::{
    Context, ImageData, Inputs, Outputs, ParamIssue, Params, PortSpec, Registry, Stage, StageError, Value, ValueKind,
};
use serde::{Deserialize, Serialize};

/// Parameters of `fog_shade`.
#[derive(Clone, Debug, Serialize, Deserialize, Params)]
#[serde(default, deny_unknown_fields)]
pub struct FogParams {
    /// colour of the nearest surface, [r, g, b]
    pub near: [u8; 3],
    /// colour of the farthest surface
    pub far: [u8; 3],
    /// background colour
    pub background: [u8; 3],
    /// exponent of the depth ramp, > 0
    pub gamma: f32,
}

impl Default for FogParams {
    fn default() -> Self {
        Self { near: [40, 50, 70], far: [200, 215, 230], background: [255, 255, 255], gamma: 1.0 }
    }
}

/// The stage.
pub struct FogShade;

impl Stage for FogShade {
    type Params = FogParams;
    fn name(&self) -> &'static str {
        "fog_shade"
    }
    fn version(&self) -> u32 {
        1
    }
    fn doc(&self) -> &'static str {
        "Shades depth buffers as fog: near surfaces dark, far ones light, at image resolution."
    }
    fn validate(&self, p: &FogParams) -> Vec<ParamIssue> {
        let mut issues = Vec::new();
        require_finite(&mut issues, "gamma", p.gamma as f64);
        if p.gamma <= 0.0 {
            issues.push(ParamIssue::new("gamma", format!("must be > 0, got {}", p.gamma)));
        }
        issues
    }
    fn inputs(&self, _: &FogParams) -> Vec<PortSpec> {
        vec![PortSpec::new("buffers", ValueKind::Buffers, "depth buffers to shade")]
    }
    fn outputs(&self, _: &FogParams) -> Vec<PortSpec> {
        vec![PortSpec::new("image", ValueKind::Image, "the shaded picture at image resolution")]
    }
    fn run(&self, ctx: &Context, inputs: &Inputs, p: &FogParams) -> Result<Outputs, StageError> {
        let b = input(inputs, "buffers")?.as_buffers().ok_or_else(|| StageError::new("expected buffers"))?.clone();
        let step = b.scale.max(1.0).round() as u32;
        let (w, h) = (b.width / step, b.height / step);
        let mut rgba = Vec::with_capacity((w * h * 4) as usize);
        for y in 0..h {
            ctx.check_cancelled()?;
            for x in 0..w {
                // Mean of the covered depth samples in this image pixel; background if none.
                let (mut sum, mut n) = (0.0f32, 0u32);
                for dy in 0..step {
                    for dx in 0..step {
                        let i = ((y * step + dy) * b.width + x * step + dx) as usize;
                        if !b.is_background(i) {
                            sum += b.depth[i];
                            n += 1;
                        }
                    }
                }
                let c = if n == 0 {
                    p.background
                } else {
                    let t = (sum / n as f32).clamp(0.0, 1.0).powf(p.gamma);
                    std::array::from_fn(|k| (p.near[k] as f32 + t * (p.far[k] as f32 - p.near[k] as f32)).round() as u8)
                };
                rgba.extend_from_slice(&[c[0], c[1], c[2], 255]);
            }
        }
        Ok(outputs([(
            "image",
            Value::Image(Arc::new(regionink_core::Image { width: w, height: h, data: ImageData::Rgba8(rgba) })),
        )]))
    }
}

/// Registers this crate's stages.
pub fn register(registry: &mut Registry) {
    registry.register(FogShade);
}
