//! `write_json`: the sink that writes any value's payload as JSON.
//!
//! Owns the JSON export of values: the struct inside the [`Value`](regionink_core::Value) (a `Scene`, `Camera`,
//! `Buffers`, `Image` or free-form `Data`), serialized with serde_json — field order as the
//! structs declare them, map keys as the value holds them, so the same value always gives the
//! same bytes. Non-finite floats become `null` (serde_json's rule): in `Buffers`, background
//! depth (`+inf`) is `null`. `pretty: true` (default) indents by two spaces and ends the file
//! with a newline; `pretty: false` writes one line without a trailing newline.

use regionink_core::stage::{input, write_sink};
use regionink_core::{Context, Inputs, Outputs, Params, PortSpec, Stage, StageError};
use serde::{Deserialize, Serialize};

use crate::codec::payload_json;

/// Parameters of `write_json`.
#[derive(Serialize, Deserialize, Clone, Debug, Params)]
#[serde(default, deny_unknown_fields)]
pub struct WriteJsonParams {
    /// output JSON file, relative to the graph folder
    #[param(required, writes = "JSON")]
    pub path: String,
    /// indent the output; false writes one line
    pub pretty: bool,
}

impl Default for WriteJsonParams {
    fn default() -> Self {
        Self { path: String::new(), pretty: true }
    }
}

/// The `write_json` stage.
pub struct WriteJson;

impl Stage for WriteJson {
    type Params = WriteJsonParams;

    fn name(&self) -> &'static str {
        "write_json"
    }
    fn version(&self) -> u32 {
        1
    }
    fn doc(&self) -> &'static str {
        "Writes any value's payload (scene, camera, buffers, image or data) as JSON; non-finite numbers \
         (e.g. background depth) become null."
    }
    fn inputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::any_of("value", &[], "any value; its payload is written")]
    }
    fn run(&self, ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let value = input(inputs, "value")?;
        write_sink(ctx, &p.path, || payload_json(value, p.pretty))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_and_validation() {
        let p = WriteJsonParams::default();
        assert!(p.pretty);
        assert_eq!(regionink_core::stage::param_issues(&WriteJson, &p)[0].param, "path");
        assert_eq!(WriteJson.inputs(&p)[0].kinds_text(), "any");
    }
}
