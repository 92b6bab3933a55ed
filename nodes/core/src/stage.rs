//! The stage contract: [`Stage`], the trait a pipeline stage implements, and [`DynStage`], the
//! object-safe form the engine holds.
//!
//! A stage declares typed input and output ports, a serde parameter struct with defaults, and a
//! `run` that turns inputs into outputs. Parameter structs must be
//! `#[serde(default, deny_unknown_fields)]` with a `Default` that gives every default, so that a
//! node may set any subset and the engine can list defaults.

use std::any::Any;
use std::collections::BTreeMap;
use std::sync::Arc;

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::{Context, StageError, Value, ValueKind};

/// The values on a node's input ports, by port name (absent optional ports are missing).
pub type Inputs = BTreeMap<String, Value>;
/// The values on a node's output ports, by port name.
pub type Outputs = BTreeMap<String, Value>;

/// One typed input or output port.
#[derive(Clone, Debug, PartialEq)]
pub struct PortSpec {
    /// Port name, as written in graph files (`node.port`).
    pub name: String,
    /// The kinds the port accepts or produces; empty means any kind.
    pub kinds: Vec<ValueKind>,
    /// An optional input may be left unconnected.
    pub optional: bool,
    /// One line on what the port carries.
    pub doc: String,
}

impl PortSpec {
    /// A required port of one kind.
    pub fn new(name: &str, kind: ValueKind, doc: &str) -> Self {
        Self { name: name.into(), kinds: vec![kind], optional: false, doc: doc.into() }
    }

    /// A required port accepting any of `kinds` (empty: any kind).
    pub fn any_of(name: &str, kinds: &[ValueKind], doc: &str) -> Self {
        Self { name: name.into(), kinds: kinds.to_vec(), optional: false, doc: doc.into() }
    }

    /// Marks the port optional.
    pub fn optional(mut self) -> Self {
        self.optional = true;
        self
    }

    /// Whether a value of `kind` may flow through this port.
    pub fn accepts(&self, kind: ValueKind) -> bool {
        self.kinds.is_empty() || self.kinds.contains(&kind)
    }

    /// The accepted kinds as text, e.g. `Image | Buffers` or `any`.
    pub fn kinds_text(&self) -> String {
        if self.kinds.is_empty() {
            "any".into()
        } else {
            self.kinds.iter().map(|k| k.name()).collect::<Vec<_>>().join(" | ")
        }
    }
}

/// Documentation of one parameter, as `#[derive(Params)]` reads it from the field.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamDoc {
    /// Field name in the parameter struct.
    pub name: &'static str,
    /// What it does, with its unit: the field's `///` comment.
    pub doc: &'static str,
    /// A required parameter has no meaningful default and must be set by the node.
    pub required: bool,
    /// The closed range a number must lie in (`#[param(min = .., max = ..)]`), checked by
    /// validation.
    pub range: Option<(f64, f64)>,
    /// The field's Rust type as written, e.g. `f64`, `Option<f64>`, `RegionStyle`.
    pub ty: &'static str,
}

/// A parameter struct's table: what `#[derive(Params)]` (re-exported as
/// [`crate::Params`]) generates from the fields, their `///` comments and their `#[param(..)]`
/// attributes. Stages get their parameter docs, range and required-path checks, and the files
/// they write from it.
pub trait ParamTable {
    /// Every parameter, in the struct's order.
    fn param_docs() -> Vec<ParamDoc>;
    /// What the declared checks find wrong: a number outside its range, a required path blank.
    fn table_issues(&self) -> Vec<ParamIssue>;
    /// The files the `#[param(writes = ..)]` fields name (blank ones write nothing).
    fn written_files(&self) -> Effects;
}

/// A number a `#[param(min, max)]` range applies to (an `Option` of one is checked when set).
pub trait RangeValue {
    /// The value as f64, `None` when unset.
    fn range_value(&self) -> Option<f64>;
    /// Integers are reported as integers.
    const INTEGER: bool;
}

macro_rules! range_value {
    ($integer:expr => $($t:ty),*) => {$(
        impl RangeValue for $t {
            fn range_value(&self) -> Option<f64> {
                Some(*self as f64)
            }
            const INTEGER: bool = $integer;
        }
    )*};
}
range_value!(false => f64, f32);
range_value!(true => u8, u16, u32, u64, usize, i32, i64);

impl<T: RangeValue> RangeValue for Option<T> {
    fn range_value(&self) -> Option<f64> {
        self.as_ref().and_then(RangeValue::range_value)
    }
    const INTEGER: bool = T::INTEGER;
}

/// Checks a `#[param(positive)]` number: finite and > 0, adding an issue otherwise.
pub fn check_positive<T: RangeValue>(issues: &mut Vec<ParamIssue>, name: &str, value: &T) {
    if let Some(v) = value.range_value() {
        require_positive(issues, name, v);
    }
}

/// Checks a `#[param(min, max)]` number: finite and in `[lo, hi]`, adding an issue otherwise.
pub fn check_range<T: RangeValue>(issues: &mut Vec<ParamIssue>, name: &str, value: &T, lo: f64, hi: f64) {
    match value.range_value() {
        Some(v) if T::INTEGER && !(lo..=hi).contains(&v) => {
            issues.push(ParamIssue::new(name, format!("must be an integer in [{lo}, {hi}], got {v}")));
        }
        Some(v) => require_in_range(issues, name, v, lo, hi),
        None => {}
    }
}

/// A parameter value that parses but is not acceptable (NaN, negative, out of range, ...).
#[derive(Clone, Debug, PartialEq)]
pub struct ParamIssue {
    /// The offending parameter.
    pub param: String,
    /// Why, and what would be accepted.
    pub message: String,
}

impl ParamIssue {
    /// An issue with `param`.
    pub fn new(param: &str, message: impl Into<String>) -> Self {
        Self { param: param.into(), message: message.into() }
    }
}

/// Checks that a float parameter is finite and positive, adding an issue otherwise.
pub fn require_positive(issues: &mut Vec<ParamIssue>, name: &str, value: f64) {
    if !value.is_finite() || value <= 0.0 {
        issues.push(ParamIssue::new(name, format!("must be a finite number > 0, got {value}")));
    }
}

/// The issues of a sink's `name` parameter: none when it names a file, else one (`what`: the kind
/// of file, as in "must name the PNG file to write").
pub fn path_issues(name: &str, path: &str, what: &str) -> Vec<ParamIssue> {
    if path.trim().is_empty() {
        vec![ParamIssue::new(name, format!("must name the {what} file to write"))]
    } else {
        Vec::new()
    }
}

/// What a sink's `run` does with the file it rendered: resolves `path` against the graph folder
/// and writes `bytes` there through `ctx`, or fails naming the file; a sink has no outputs.
pub fn write_sink(
    ctx: &Context,
    path: &str,
    bytes: impl FnOnce() -> Result<Vec<u8>, String>,
) -> Result<Outputs, StageError> {
    let path = ctx.resolve(path);
    let bytes = bytes().map_err(|e| StageError::file(&path, e))?;
    ctx.write_file(&path, &bytes)?;
    Ok(Outputs::new())
}

/// Whether `value` is finite and in `[lo, hi]`.
pub fn in_range(value: f64, lo: f64, hi: f64) -> bool {
    value.is_finite() && value >= lo && value <= hi
}

/// Checks that a float parameter is finite and in `[lo, hi]`, adding an issue otherwise.
pub fn require_in_range(issues: &mut Vec<ParamIssue>, name: &str, value: f64, lo: f64, hi: f64) {
    if !in_range(value, lo, hi) {
        issues.push(ParamIssue::new(name, format!("must be a finite number in [{lo}, {hi}], got {value}")));
    }
}

/// Checks that a float parameter is finite, adding an issue otherwise.
pub fn require_finite(issues: &mut Vec<ParamIssue>, name: &str, value: f64) {
    if !value.is_finite() {
        issues.push(ParamIssue::new(name, format!("must be a finite number, got {value}")));
    }
}

/// What a node would do to the world besides producing its outputs, known from its parameters
/// before it runs: the files it writes and the program it starts. Validation shows these to the
/// user and refuses those the user has not allowed (a graph file is a document people share:
/// opening one must not run programs or write outside its folder).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Effects {
    /// Files written: the parameter that names each and the path as written (relative paths
    /// resolve against the graph folder).
    pub writes: Vec<WrittenFile>,
    /// The command line of the external program the node runs, as written.
    pub runs: Option<String>,
}

/// A file a node writes, named by one of its parameters.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WrittenFile {
    /// The parameter holding the path.
    pub param: &'static str,
    /// The path as the stage resolves it (relative to the graph folder unless absolute).
    pub path: String,
}

impl Effects {
    /// Writes to the paths of these parameters (each exactly as the stage resolves it),
    /// skipping blank ones, which mean "write nothing".
    pub fn writes(files: &[(&'static str, &str)]) -> Self {
        let writes = files
            .iter()
            .filter(|(_, path)| !path.trim().is_empty())
            .map(|&(param, path)| WrittenFile { param, path: path.to_string() })
            .collect();
        Self { writes, runs: None }
    }
}

/// A pipeline stage.
pub trait Stage: Send + Sync + 'static {
    /// The parameter struct (`#[serde(default, deny_unknown_fields)]`).
    type Params: Serialize + DeserializeOwned + Default + ParamTable + Send + Sync + 'static;

    /// The stage name used in graph files, e.g. `load_mesh`.
    fn name(&self) -> &'static str;
    /// Bump when the stage's output for the same inputs and parameters changes: it is part of
    /// every cache key.
    fn version(&self) -> u32;
    /// One paragraph on what the stage does.
    fn doc(&self) -> &'static str;
    /// Semantic checks of parsed parameters beyond those their [`ParamTable`] declares (ranges,
    /// required paths), run before any work starts.
    fn validate(&self, _params: &Self::Params) -> Vec<ParamIssue> {
        Vec::new()
    }
    /// Input ports (may depend on the parameters, as for `exec`); none by default (a source).
    fn inputs(&self, _params: &Self::Params) -> Vec<PortSpec> {
        Vec::new()
    }
    /// Output ports; a stage with none (the default) is a sink, evaluated by default.
    fn outputs(&self, _params: &Self::Params) -> Vec<PortSpec> {
        Vec::new()
    }
    /// Every file the node writes and the program it runs; by default the files its
    /// `#[param(writes)]` fields name. A write it did not declare that leaves the graph folder
    /// is refused at run time.
    fn effects(&self, params: &Self::Params) -> Effects {
        params.written_files()
    }
    /// Whether, with these parameters, the stage reads the frame's time from its context (it
    /// samples an animation): the time then enters its cache key.
    fn reads_time(&self, _params: &Self::Params) -> bool {
        false
    }
    /// The other frames of the shot whose inputs and outputs of this node the stage reads when it
    /// runs at `frame` (keyframes it stays coherent with); none by default. Over a sequence the
    /// engine evaluates the node at each of them first (they may ask for keyframes of their own,
    /// as long as no frame's chain leads back to itself) and hands them to `run` through
    /// [`Context::keyframes`]; their keys enter this frame's key.
    fn keyframes(&self, _params: &Self::Params, _frame: i64) -> Vec<i64> {
        Vec::new()
    }
    /// Whether the stage is a sink that writes one file for a whole frame range (an animation):
    /// over a range the engine then calls [`Stage::gather_frame`] at each frame and
    /// [`Stage::write_gathered`] once at the end, instead of [`Stage::run`] at each frame. Its
    /// `run` is the one-frame case.
    fn gathers_frames(&self, _params: &Self::Params) -> bool {
        false
    }
    /// What a gathering stage keeps of one frame's inputs (compact: what it will write).
    fn gather_frame(&self, _ctx: &Context, _inputs: &Inputs, _params: &Self::Params) -> Result<Vec<u8>, StageError> {
        Err(StageError::new(format!("stage `{}` does not gather frames", self.name())))
    }
    /// Writes what [`Stage::gather_frame`] kept of each frame, in frame order.
    fn write_gathered(&self, _ctx: &Context, _frames: &[Vec<u8>], _params: &Self::Params) -> Result<(), StageError> {
        Err(StageError::new(format!("stage `{}` does not gather frames", self.name())))
    }
    /// Does the work. Every input port that is required is present and of an accepted kind.
    fn run(&self, ctx: &Context, inputs: &Inputs, params: &Self::Params) -> Result<Outputs, StageError>;
}

/// Parameters parsed by a stage, type-erased, with their canonical text (used in cache keys).
#[derive(Clone)]
pub struct ParsedParams {
    value: Arc<dyn Any + Send + Sync>,
    canonical: String,
}

impl ParsedParams {
    /// The canonical RON text of the parsed parameters: equal parameters give equal text.
    pub fn canonical(&self) -> &str {
        &self.canonical
    }
}

impl std::fmt::Debug for ParsedParams {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.canonical)
    }
}

/// The object-safe form of [`Stage`], implemented for every `Stage`.
pub trait DynStage: Send + Sync {
    /// See [`Stage::name`].
    fn name(&self) -> &'static str;
    /// See [`Stage::version`].
    fn version(&self) -> u32;
    /// See [`Stage::doc`].
    fn doc(&self) -> &'static str;
    /// The parameters' docs ([`ParamTable::param_docs`]).
    fn param_docs(&self) -> Vec<ParamDoc>;
    /// The default parameters as RON text, e.g. `(path:"",up:Y)`.
    fn default_params_ron(&self) -> String;
    /// Parses a RON parameter struct.
    fn parse_params(&self, ron_text: &str) -> Result<ParsedParams, ron::error::SpannedError>;
    /// The declared checks ([`ParamTable::table_issues`]), then [`Stage::validate`].
    fn validate(&self, params: &ParsedParams) -> Vec<ParamIssue>;
    /// See [`Stage::inputs`].
    fn inputs(&self, params: &ParsedParams) -> Vec<PortSpec>;
    /// See [`Stage::outputs`].
    fn outputs(&self, params: &ParsedParams) -> Vec<PortSpec>;
    /// See [`Stage::effects`].
    fn effects(&self, params: &ParsedParams) -> Effects;
    /// See [`Stage::reads_time`].
    fn reads_time(&self, params: &ParsedParams) -> bool;
    /// See [`Stage::keyframes`].
    fn keyframes(&self, params: &ParsedParams, frame: i64) -> Vec<i64>;
    /// See [`Stage::gathers_frames`].
    fn gathers_frames(&self, params: &ParsedParams) -> bool;
    /// See [`Stage::gather_frame`].
    fn gather_frame(&self, ctx: &Context, inputs: &Inputs, params: &ParsedParams) -> Result<Vec<u8>, StageError>;
    /// See [`Stage::write_gathered`].
    fn write_gathered(&self, ctx: &Context, frames: &[Vec<u8>], params: &ParsedParams) -> Result<(), StageError>;
    /// See [`Stage::run`].
    fn run(&self, ctx: &Context, inputs: &Inputs, params: &ParsedParams) -> Result<Outputs, StageError>;
}

fn typed<P: 'static>(params: &ParsedParams) -> &P {
    params.value.downcast_ref::<P>().expect("the engine passes a stage only the parameters that stage parsed")
}

impl<S: Stage> DynStage for S {
    fn name(&self) -> &'static str {
        Stage::name(self)
    }
    fn version(&self) -> u32 {
        Stage::version(self)
    }
    fn doc(&self) -> &'static str {
        Stage::doc(self)
    }
    fn param_docs(&self) -> Vec<ParamDoc> {
        S::Params::param_docs()
    }
    fn default_params_ron(&self) -> String {
        ron::to_string(&S::Params::default()).unwrap_or_else(|_| "()".into())
    }
    fn parse_params(&self, ron_text: &str) -> Result<ParsedParams, ron::error::SpannedError> {
        let options = ron::Options::default().with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME);
        let value: S::Params = options.from_str(ron_text)?;
        let canonical = ron::to_string(&value).unwrap_or_default();
        Ok(ParsedParams { value: Arc::new(value), canonical })
    }
    fn validate(&self, params: &ParsedParams) -> Vec<ParamIssue> {
        param_issues(self, typed::<S::Params>(params))
    }
    fn inputs(&self, params: &ParsedParams) -> Vec<PortSpec> {
        Stage::inputs(self, typed::<S::Params>(params))
    }
    fn outputs(&self, params: &ParsedParams) -> Vec<PortSpec> {
        Stage::outputs(self, typed::<S::Params>(params))
    }
    fn effects(&self, params: &ParsedParams) -> Effects {
        Stage::effects(self, typed::<S::Params>(params))
    }
    fn reads_time(&self, params: &ParsedParams) -> bool {
        Stage::reads_time(self, typed::<S::Params>(params))
    }
    fn keyframes(&self, params: &ParsedParams, frame: i64) -> Vec<i64> {
        Stage::keyframes(self, typed::<S::Params>(params), frame)
    }
    fn gathers_frames(&self, params: &ParsedParams) -> bool {
        Stage::gathers_frames(self, typed::<S::Params>(params))
    }
    fn gather_frame(&self, ctx: &Context, inputs: &Inputs, params: &ParsedParams) -> Result<Vec<u8>, StageError> {
        Stage::gather_frame(self, ctx, inputs, typed::<S::Params>(params))
    }
    fn write_gathered(&self, ctx: &Context, frames: &[Vec<u8>], params: &ParsedParams) -> Result<(), StageError> {
        Stage::write_gathered(self, ctx, frames, typed::<S::Params>(params))
    }
    fn run(&self, ctx: &Context, inputs: &Inputs, params: &ParsedParams) -> Result<Outputs, StageError> {
        Stage::run(self, ctx, inputs, typed::<S::Params>(params))
    }
}

/// Everything validation finds wrong with a stage's parameters: the checks their
/// [`ParamTable`] declares, then the stage's own [`Stage::validate`].
pub fn param_issues<S: Stage>(stage: &S, params: &S::Params) -> Vec<ParamIssue> {
    let mut issues = params.table_issues();
    issues.extend(stage.validate(params));
    issues
}

/// Fetches a required input of a given kind; the engine guarantees presence and kind, so a
/// failure here is a stage bug reported as an error rather than a panic.
pub fn input<'a>(inputs: &'a Inputs, port: &str) -> Result<&'a Value, StageError> {
    inputs.get(port).ok_or_else(|| StageError::new(format!("input `{port}` is not connected")))
}

/// Fetches a required input carrying a `T`; the engine guarantees presence and kind, so a
/// failure here is a stage bug reported as an error rather than a panic.
pub fn typed_input<'a, T: crate::value::Carried>(inputs: &'a Inputs, port: &str) -> Result<&'a Arc<T>, StageError> {
    T::carried(input(inputs, port)?)
        .ok_or_else(|| StageError::new(format!("input `{port}` is not a {}", T::KIND.name())))
}

/// Builds an [`Outputs`] map from `(port, value)` pairs.
pub fn outputs<const N: usize>(pairs: [(&str, Value); N]) -> Outputs {
    pairs.into_iter().map(|(k, v)| (k.to_string(), v)).collect()
}
