//! Running one node's stage: its [`Context`], a panic caught and reported, its outputs checked
//! against its declared ports, and what it produced (key, values, entry) stored in the cache.

use std::panic::AssertUnwindSafe;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use regionink_core::{Context, FileRecord, Hash, Inputs, Keyframe, Outputs, RunInputs};

use super::store::Store;
use super::{RunOptions, keys, report};
use crate::cache::{EntryMeta, Manifest};
use crate::graph::Node;

/// Why a node produced nothing.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Failure {
    /// The run was cancelled while the node ran.
    Cancelled,
    /// The stage failed (or broke its contract), with this message; `param` names the parameter
    /// whose value caused it, when the stage said so.
    Error { message: String, param: Option<String> },
}

impl Failure {
    /// A failure not caused by one parameter.
    pub fn error(message: impl Into<String>) -> Self {
        Failure::Error { message: message.into(), param: None }
    }
}

/// What a stage run left: its result, and what the run learned either way.
pub struct Ran {
    pub result: Result<Produced, Failure>,
    pub cache_warnings: Vec<String>,
    pub warnings: Vec<String>,
    /// Every file the stage tried to read (watch mode watches them).
    pub attempted: Vec<PathBuf>,
}

impl Ran {
    /// A failure before or around the stage, with nothing learned.
    pub fn failed(message: String) -> Self {
        Self {
            result: Err(Failure::error(message)),
            cache_warnings: Vec::new(),
            warnings: Vec::new(),
            attempted: Vec::new(),
        }
    }
}

/// What a successful run produced.
pub struct Produced {
    pub key: Hash,
    pub values: Arc<Outputs>,
    pub meta: EntryMeta,
    pub reads: Vec<FileRecord>,
    /// Another process sharing the disk cache computed it first: this run loaded it.
    pub from_cache: bool,
}

/// The text of a panic payload.
pub fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    panic
        .downcast_ref::<String>()
        .cloned()
        .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_else(|| "unknown panic".into())
}

/// How outputs fail to fit a node's declared ports.
pub enum PortMismatch {
    /// A port holds a value of an undeclared kind: (port, kind held, kinds declared).
    WrongKind(String, String, String),
    /// A declared port is missing.
    Missing(String),
}

/// Checks that outputs have every declared port, of its kind.
pub fn check_ports(outputs: &Outputs, node: &Node) -> Result<(), PortMismatch> {
    for spec in &node.output_ports {
        match outputs.get(&spec.name) {
            Some(v) if spec.accepts(v.kind()) => {}
            Some(v) => {
                return Err(PortMismatch::WrongKind(spec.name.clone(), v.kind().to_string(), spec.kinds_text()));
            }
            None => return Err(PortMismatch::Missing(spec.name.clone())),
        }
    }
    Ok(())
}

/// The node's run in one place: where it may read and write, and where its entry goes.
pub struct Job<'a> {
    pub store: &'a Store,
    pub generation: u64,
    pub base_dir: &'a std::path::Path,
    pub frame: regionink_core::FrameTime,
    pub options: &'a RunOptions,
    pub node: &'a Node,
    pub prekey: Hash,
    pub inputs: Inputs,
    pub keyframes: Vec<Arc<Keyframe>>,
    pub run_inputs: Arc<RunInputs>,
}

/// Runs the node's stage and stores what it produced.
pub fn run(job: Job) -> Ran {
    let node = job.node;
    // Among processes sharing the disk cache, one computes a node and the others wait for it.
    let _claim = job.store.claim(&job.prekey, &job.options.cancel);
    if _claim.is_some()
        && let Some((key, meta, values, reads)) = job.store.computed_elsewhere(&job.prekey, job.generation)
    {
        return Ran {
            result: Ok(Produced { key, values, meta, reads, from_cache: true }),
            cache_warnings: Vec::new(),
            warnings: Vec::new(),
            attempted: Vec::new(),
        };
    }
    let progress = job.options.progress.start(&node.name, node.stage.name());
    let ctx = Context::new(&node.name, job.base_dir, progress, job.options.cancel.clone())
        .with_run_inputs(job.run_inputs)
        .with_write_scope(node.write_scope.clone())
        .with_frame(job.frame)
        .with_keyframes(job.keyframes);
    let started = Instant::now();
    let result = std::panic::catch_unwind(AssertUnwindSafe(|| node.stage.run(&ctx, &job.inputs, &node.params)));
    let seconds = started.elapsed().as_secs_f64();
    let records = ctx.records();
    let mut ran = Ran {
        result: Err(Failure::Cancelled),
        cache_warnings: Vec::new(),
        warnings: records.warnings.clone(),
        attempted: records.attempted.clone(),
    };
    let outputs = match result {
        Ok(Ok(outputs)) => outputs,
        Ok(Err(e)) if e.cancelled => return ran,
        Ok(Err(e)) => {
            let message = match &e.param {
                Some(p) => format!("parameter `{p}`: {}", e.message),
                None => e.message,
            };
            ran.result = Err(Failure::Error { message, param: e.param });
            return ran;
        }
        Err(panic) => {
            let msg = panic_message(&*panic);
            let stage = node.stage.name();
            ran.result = Err(Failure::error(format!(
                "stage `{stage}` panicked: {msg} (this is a bug in the stage; please report it)"
            )));
            return ran;
        }
    };
    if let Err(mismatch) = check_ports(&outputs, node) {
        let stage = node.stage.name();
        ran.result = Err(Failure::error(match mismatch {
            PortMismatch::WrongKind(port, kind, declared) => {
                format!("stage `{stage}` returned a {kind} on output `{port}`, declared {declared}")
            }
            PortMismatch::Missing(port) => format!("stage `{stage}` did not return its output `{port}`"),
        }));
        return ran;
    }
    let port_hashes = match keys::port_hashes(&outputs) {
        Ok(h) => h,
        Err(e) => {
            ran.result = Err(Failure::error(e));
            return ran;
        }
    };
    let key = keys::full_key(&job.prekey, &records.reads);
    let meta = EntryMeta {
        summary: report::summarize(&outputs, &records.writes),
        warnings: records.warnings.clone(),
        writes: records.writes.clone(),
        has_values: !outputs.is_empty(),
        seconds,
        port_hashes,
    };
    let values = Arc::new(outputs);
    let manifest = Manifest { reads: records.reads.clone() };
    if let Err(warning) = job.store.put(job.prekey, manifest, key, meta.clone(), values.clone(), job.generation) {
        ran.cache_warnings.push(warning);
    }
    ran.result = Ok(Produced { key, values, meta, reads: records.reads, from_cache: false });
    ran
}
