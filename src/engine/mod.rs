//! The engine: evaluates a validated graph lazily (only the targets and their ancestors),
//! content-keyed (a node whose inputs, parameters and files are unchanged is not run again),
//! in parallel.
//!
//! By job:
//! - [`keys`]: pre-keys and keys, and the content hashes of outputs they are made of (so an
//!   edit that leaves a node's outputs as they were re-runs nothing after it);
//! - [`store`]: the cache front, owning the in-memory level and the disk cache;
//! - [`schedule`]: one run's plan and its worker pool;
//! - [`invoke`]: one stage's run, from its context to its stored entry;
//! - [`report`]: what the run tells the user;
//! - `frames`: a frame range, run frame by frame on the same caches, and the sinks that gather
//!   every frame into one file.
//!
//! **Invariant:** the engine reads or writes no file itself except cache records and the
//! hashing of files stages recorded; stages do their I/O through their `Context`.

pub mod keys;
pub mod report;

mod frames;
mod invoke;
mod schedule;
mod store;

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use regionink_core::{FileRecord, Hash, Keyframe, Outputs, Registry, hash_bytes};

pub use report::{NodeReport, RunReport, Status};

use crate::cache::DiskCache;
use crate::graph::Graph;
use crate::progress::Progress;

/// Problems that stop a run before it starts.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// `--target` named a node that is not in the graph.
    #[error("there is no node `{0}` to target{1}")]
    UnknownTarget(String, String),
}

/// For each node that reads keyframes (by index), its results there, or why they are missing.
pub(crate) type KeyframeResults = std::collections::HashMap<usize, Result<Vec<Arc<Keyframe>>, String>>;

/// A hook called with a node's name when its stage starts.
pub type OnStart = Arc<dyn Fn(&str) + Send + Sync>;

/// Options of one run.
#[derive(Clone)]
pub struct RunOptions {
    /// Nodes to evaluate; empty means every sink.
    pub targets: Vec<String>,
    /// Worker threads.
    pub jobs: usize,
    /// Progress display.
    pub progress: Progress,
    /// Set to cancel the run.
    pub cancel: Arc<AtomicBool>,
    /// Called with a node's name when its stage starts (the live preview shows it computing).
    pub on_start: Option<OnStart>,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            targets: Vec::new(),
            jobs: std::thread::available_parallelism().map_or(2, |n| n.get()).min(8),
            progress: Progress::Hidden,
            cancel: Arc::new(AtomicBool::new(false)),
            on_start: None,
        }
    }
}

/// The most worker threads a run starts, whatever `--jobs` says.
pub const MAX_JOBS: usize = 64;

/// The engine: a registry of stages and the caches that outlive a single run.
pub struct Engine {
    registry: Registry,
    store: store::Store,
    /// Runs so far (the in-memory cache forgets what recent runs did not use).
    generation: u64,
}

impl Engine {
    /// An engine with the given stages and an optional disk cache.
    pub fn new(registry: Registry, disk: Option<DiskCache>) -> Self {
        Self { registry, store: store::Store::new(disk), generation: 0 }
    }

    /// The stages this engine knows.
    pub fn registry(&self) -> &Registry {
        &self.registry
    }

    /// The outputs cached under `key` (a [`NodeReport::key`]), from memory or disk; `None`
    /// when the entry is gone or unreadable.
    pub fn cached_outputs(&self, key: &Hash) -> Option<Arc<Outputs>> {
        self.store.values(key).ok()
    }

    /// The files among a run's reads whose content is no longer what the run used (changed
    /// while it ran, or since): the run's results are stale.
    pub fn changed_reads(report: &RunReport) -> Vec<PathBuf> {
        let current = |r: &FileRecord| regionink_core::context::read_regular_file(&r.path).ok().map(|b| hash_bytes(&b));
        report.reads.iter().filter(|r| current(r) != Some(r.hash)).map(|r| r.path.clone()).collect()
    }

    /// Evaluates `graph`'s targets. A node that reads keyframes (coherence across frames) needs
    /// the other frames of its sequence: [`Engine::run_frames`] gives them, here it fails.
    pub fn run(&mut self, graph: &Graph, options: &RunOptions) -> Result<RunReport, EvalError> {
        let targets = target_indices(graph, options)?;
        let needed = graph.ancestors(&targets);
        let keyframes = keyframe_readers(graph, &needed)
            .map(|(i, _)| {
                (i, Err(format!("node `{}` reads keyframes, which only a sequence run gives", graph.nodes[i].name)))
            })
            .collect();
        Ok(self.run_with_keyframes(graph, options, &targets, &needed, &keyframes))
    }

    fn run_with_keyframes(
        &mut self,
        graph: &Graph,
        options: &RunOptions,
        targets: &[usize],
        needed: &[usize],
        keyframes: &KeyframeResults,
    ) -> RunReport {
        self.generation += 1;
        let started = Instant::now();
        let mut report = schedule::RunState::new(self, graph, options, keyframes).run(targets, needed);
        report.seconds = started.elapsed().as_secs_f64();
        self.store.finish_run(self.generation);
        report
    }
}

/// The nodes among `needed` that read keyframes at `graph`'s frame, with those keyframes.
fn keyframe_readers<'a>(graph: &'a Graph, needed: &'a [usize]) -> impl Iterator<Item = (usize, Vec<i64>)> + 'a {
    needed.iter().filter_map(|&i| {
        let node = &graph.nodes[i];
        let frames = node.stage.keyframes(&node.params, graph.frame.frame);
        (!frames.is_empty()).then_some((i, frames))
    })
}

/// The nodes a run evaluates: `--target` nodes, else the sinks.
fn target_indices(graph: &Graph, options: &RunOptions) -> Result<Vec<usize>, EvalError> {
    {
        if options.targets.is_empty() {
            return Ok(graph.sinks());
        }
        let mut targets = Vec::new();
        for t in &options.targets {
            if let Some(i) = graph.index_of(t) {
                targets.push(i);
                continue;
            }
            // A node that uses a group: its sinks (else all its nodes).
            let inside = format!("{t}/");
            let mut sinks: Vec<usize> =
                graph.sinks().into_iter().filter(|&i| graph.nodes[i].name.starts_with(&inside)).collect();
            if sinks.is_empty() {
                sinks = (0..graph.nodes.len()).filter(|&i| graph.nodes[i].name.starts_with(&inside)).collect();
            }
            if sinks.is_empty() {
                let hint = crate::diagnostics::nearest(t, graph.nodes.iter().map(|n| n.name.as_str()))
                    .map(|n| format!("; did you mean `{n}`?"))
                    .unwrap_or_default();
                return Err(EvalError::UnknownTarget(t.clone(), hint));
            }
            targets.extend(sinks);
        }
        Ok(targets)
    }
}
