//! Evaluation: lazy, pull-based, content-keyed, parallel.
//!
//! `run` evaluates the targets (the sinks by default) and only their ancestors:
//! 1. **Keys.** In topological order, each node's *pre-key* hashes its stage name and version,
//!    canonical parameters and its inputs' keys. The manifest stored under the pre-key lists
//!    the files the node read last time; hashing their current content gives the full key.
//! 2. **Plan.** A target whose key has a cache entry (and, for a sink, whose written files are
//!    unchanged) is done. Otherwise it must run, which demands its inputs' values: a cached
//!    input is loaded, any other runs, recursively.
//! 3. **Execute.** Ready tasks run on worker threads, independent branches in parallel. A task
//!    whose key was unknown at planning time is checked against the cache again once its
//!    inputs are known (an output that came out unchanged keeps everything downstream cached).
//!    A corrupt cache record is discarded with a warning and its node recomputed. A failing
//!    node stops only what depends on it; a panicking stage is caught and reported.
//!
//! **Invariant:** the evaluator never reads or writes files itself except cache records and
//! the hashing of files that stages recorded; stages do their I/O through their `Context`.

use std::collections::HashMap;
use std::panic::AssertUnwindSafe;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use regionink_core::{Context, FileRecord, Hash, Inputs, Outputs, Registry, hash_bytes, hex};
use serde_json::{Map, Value as Json, json};

use crate::cache::{DiskCache, EntryMeta, Manifest, MemEntry, MemoryCache};
use crate::graph::Graph;
use crate::progress::Progress;

/// How a node fared in a run.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Status {
    /// Its stage ran.
    Ran,
    /// Its outputs came from the cache (or were not needed because everything after it was cached).
    Cached,
    /// Its stage failed, with this message.
    Failed(String),
    /// Not run because the named input node failed.
    Skipped(String),
    /// The run was cancelled before or while it ran.
    Cancelled,
}

/// One node's line in the report.
#[derive(Clone, Debug)]
pub struct NodeReport {
    /// Node name.
    pub name: String,
    /// Stage name.
    pub stage: String,
    /// The node's cache key (hex), when known.
    pub key: Option<String>,
    /// Whether its outputs came from the cache.
    pub cached: bool,
    /// Seconds spent on it in this run (running or loading).
    pub seconds: f64,
    /// The counts its outputs expose.
    pub summary: Map<String, Json>,
    /// How it fared.
    pub status: Status,
    /// Warnings it gave (when it ran, or when it ran last, if cached).
    pub warnings: Vec<String>,
}

/// The result of one run.
#[derive(Clone, Debug, Default)]
pub struct RunReport {
    /// Evaluated nodes in topological order.
    pub nodes: Vec<NodeReport>,
    /// Wall-clock seconds of the whole run.
    pub seconds: f64,
    /// Every file a node read or tried to read: what watch mode watches.
    pub watched: Vec<PathBuf>,
    /// The files the run's keys depend on, with the content hashes it used: a file that changed
    /// during the run no longer matches (watch mode then runs again).
    pub reads: Vec<FileRecord>,
    /// Problems with the cache itself (corrupt records discarded, failed writes).
    pub cache_warnings: Vec<String>,
}

impl RunReport {
    /// Whether any node failed.
    pub fn failed(&self) -> bool {
        self.nodes.iter().any(|n| matches!(n.status, Status::Failed(_)))
    }

    /// Whether the run was cancelled.
    pub fn cancelled(&self) -> bool {
        self.nodes.iter().any(|n| n.status == Status::Cancelled)
    }

    /// Names of the nodes whose stage ran.
    pub fn recomputed(&self) -> Vec<&str> {
        self.nodes.iter().filter(|n| n.status == Status::Ran).map(|n| n.name.as_str()).collect()
    }

    /// The `--report` JSON: `{"nodes": [{name, stage, key, cached, seconds, summary, ...}]}`.
    pub fn to_json(&self) -> Json {
        let nodes: Vec<Json> = self
            .nodes
            .iter()
            .map(|n| {
                let (status, error) = match &n.status {
                    Status::Ran => ("ran", None),
                    Status::Cached => ("cached", None),
                    Status::Failed(e) => ("failed", Some(e.clone())),
                    Status::Skipped(by) => ("skipped", Some(format!("input `{by}` failed"))),
                    Status::Cancelled => ("cancelled", None),
                };
                let mut o = json!({
                    "name": n.name,
                    "stage": n.stage,
                    "key": n.key,
                    "cached": n.cached,
                    "seconds": (n.seconds * 1e6).round() / 1e6,
                    "summary": n.summary,
                    "status": status,
                    "warnings": n.warnings,
                });
                if let Some(e) = error {
                    o["error"] = json!(e);
                }
                o
            })
            .collect();
        json!({ "nodes": nodes, "seconds": (self.seconds * 1e6).round() / 1e6 })
    }

    /// A compact table for the terminal.
    pub fn table(&self) -> String {
        let w_name = self.nodes.iter().map(|n| n.name.len()).max().unwrap_or(4).max(4);
        let w_stage = self.nodes.iter().map(|n| n.stage.len()).max().unwrap_or(5).max(5);
        let mut out = format!("{:w_name$}  {:w_stage$}  {:>9}  {:>8}  summary\n", "node", "stage", "status", "seconds");
        for n in &self.nodes {
            let status = match &n.status {
                Status::Ran => "ran",
                Status::Cached => "cached",
                Status::Failed(_) => "FAILED",
                Status::Skipped(_) => "skipped",
                Status::Cancelled => "cancelled",
            };
            let summary: Vec<String> = n.summary.iter().map(|(k, v)| format!("{k}={v}")).collect();
            out.push_str(&format!(
                "{:w_name$}  {:w_stage$}  {status:>9}  {:>8.3}  {}\n",
                n.name,
                n.stage,
                n.seconds,
                summary.join(" ")
            ));
        }
        let ran = self.recomputed().len();
        out.push_str(&format!("{} nodes, {ran} ran, {:.3} s", self.nodes.len(), self.seconds));
        out
    }
}

/// Problems that stop a run before it starts.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// `--target` named a node that is not in the graph.
    #[error("there is no node `{0}` to target{1}")]
    UnknownTarget(String, String),
}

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
    pub on_start: Option<Arc<dyn Fn(&str) + Send + Sync>>,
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
    memory: Mutex<MemoryCache>,
    disk: Option<DiskCache>,
    generation: u64,
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Task {
    Load,
    Run,
}

enum Outcome {
    Loaded(Result<Arc<Outputs>, String>),
    Ran(Ran),
}

/// What a stage run left: its result, and what the run learned either way.
struct Ran {
    result: Result<RanNode, String>,
    cache_warnings: Vec<String>,
    warnings: Vec<String>,
    attempted: Vec<PathBuf>,
}

struct RanNode {
    key: Hash,
    values: Arc<Outputs>,
    meta: EntryMeta,
    reads: Vec<FileRecord>,
}

impl Engine {
    /// An engine with the given stages and an optional disk cache.
    pub fn new(registry: Registry, disk: Option<DiskCache>) -> Self {
        Self { registry, memory: Mutex::default(), disk, generation: 0 }
    }

    /// The stages this engine knows.
    pub fn registry(&self) -> &Registry {
        &self.registry
    }

    fn memory(&self) -> std::sync::MutexGuard<'_, MemoryCache> {
        self.memory.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The outputs cached under `key` (hex, as in [`NodeReport::key`]), from memory or disk;
    /// `None` when the entry is gone or unreadable.
    pub fn cached_outputs(&self, key: &str) -> Option<Arc<Outputs>> {
        let key = parse_hex_key(key)?;
        load_raw_values(self, &key).ok()
    }

    /// Evaluates `graph`'s targets.
    pub fn run(&mut self, graph: &Graph, options: &RunOptions) -> Result<RunReport, EvalError> {
        self.generation += 1;
        let started = Instant::now();
        let targets: Vec<usize> = if options.targets.is_empty() {
            graph.sinks()
        } else {
            options
                .targets
                .iter()
                .map(|t| {
                    graph.index_of(t).ok_or_else(|| {
                        let hint = crate::diagnostics::nearest(t, graph.nodes.iter().map(|n| n.name.as_str()))
                            .map(|n| format!("; did you mean `{n}`?"))
                            .unwrap_or_default();
                        EvalError::UnknownTarget(t.clone(), hint)
                    })
                })
                .collect::<Result<_, _>>()?
        };
        let mut run = RunState::new(self, graph, options);
        run.predict_keys(&graph.ancestors(&targets));
        for &t in &targets {
            if run.hit[t].is_none() {
                run.demand_run(t);
            }
        }
        run.execute();
        let mut report = run.into_report(&graph.ancestors(&targets));
        report.seconds = started.elapsed().as_secs_f64();
        let generation = self.generation;
        self.memory().evict(generation, 10);
        if let Some(disk) = &self.disk {
            disk.enforce_limit();
        }
        Ok(report)
    }
}

/// The per-run bookkeeping.
struct RunState<'a> {
    engine: &'a Engine,
    graph: &'a Graph,
    options: &'a RunOptions,
    prekey: Vec<Option<Hash>>,
    key: Vec<Option<Hash>>,
    hit: Vec<Option<EntryMeta>>,
    task: Vec<Option<Task>>,
    values: Vec<Option<Arc<Outputs>>>,
    status: Vec<Option<Status>>,
    seconds: Vec<f64>,
    meta: Vec<Option<EntryMeta>>,
    failure_warnings: Vec<Vec<String>>,
    file_hashes: HashMap<PathBuf, Option<Hash>>,
    bad_keys: std::collections::HashSet<Hash>,
    written_by: HashMap<PathBuf, usize>,
    reads: Vec<FileRecord>,
    watched: Vec<PathBuf>,
    cache_warnings: Vec<String>,
    /// What no node may write over.
    run_inputs: Arc<regionink_core::RunInputs>,
}

impl<'a> RunState<'a> {
    fn new(engine: &'a Engine, graph: &'a Graph, options: &'a RunOptions) -> Self {
        let n = graph.nodes.len();
        Self {
            engine,
            graph,
            options,
            prekey: vec![None; n],
            key: vec![None; n],
            hit: vec![None; n],
            task: vec![None; n],
            values: vec![None; n],
            status: vec![None; n],
            seconds: vec![0.0; n],
            meta: vec![None; n],
            failure_warnings: vec![Vec::new(); n],
            file_hashes: HashMap::new(),
            bad_keys: Default::default(),
            written_by: HashMap::new(),
            reads: Vec::new(),
            watched: Vec::new(),
            cache_warnings: Vec::new(),
            run_inputs: {
                let inputs = Arc::new(regionink_core::RunInputs::default());
                inputs.protect(&graph.path);
                inputs
            },
        }
    }

    fn hash_file(&mut self, path: &Path) -> Option<Hash> {
        if let Some(h) = self.file_hashes.get(path) {
            return *h;
        }
        let h = regionink_core::context::read_regular_file(path).ok().map(|b| hash_bytes(&b));
        self.file_hashes.insert(path.to_path_buf(), h);
        h
    }

    fn compute_prekey(&self, i: usize) -> Option<Hash> {
        let node = &self.graph.nodes[i];
        let mut h = blake3::Hasher::new();
        h.update(b"regionink-prekey-v1\0");
        h.update(&regionink_core::VALUE_SCHEMA.to_le_bytes());
        // Relative paths in parameters resolve against the graph's folder: the same parameters
        // in another folder name other files.
        h.update(self.graph.base_dir.to_string_lossy().as_bytes());
        h.update(&[0]);
        h.update(node.stage.name().as_bytes());
        h.update(&[0]);
        h.update(&node.stage.version().to_le_bytes());
        h.update(node.params.canonical().as_bytes());
        h.update(&[0]);
        for inp in &node.inputs {
            let k = self.key[inp.source]?;
            h.update(inp.port.as_bytes());
            h.update(&[0]);
            h.update(&k);
            h.update(inp.source_port.as_bytes());
            h.update(&[0]);
        }
        Some(*h.finalize().as_bytes())
    }

    fn full_key(prekey: &Hash, reads: &[FileRecord]) -> Hash {
        let mut h = blake3::Hasher::new();
        h.update(b"regionink-key-v1\0");
        h.update(prekey);
        for r in reads {
            h.update(r.path.to_string_lossy().as_bytes());
            h.update(&[0]);
            h.update(&r.hash);
        }
        *h.finalize().as_bytes()
    }

    fn lookup_manifest(&mut self, prekey: &Hash) -> Option<Manifest> {
        if let Some(m) = self.engine.memory().manifests.get(prekey) {
            return Some(m.clone());
        }
        let disk = self.engine.disk.as_ref()?;
        let record = disk.manifest(prekey);
        self.keep_intact(record)
    }

    /// The record if it was intact; a corrupt one is deleted and reported, then treated as absent.
    fn keep_intact<T>(&mut self, record: Result<Option<T>, crate::cache::Corrupt>) -> Option<T> {
        match record {
            Ok(r) => r,
            Err(c) => {
                self.cache_warnings.push(format!(
                    "cache record {} is corrupt ({}); discarded",
                    c.path.display(),
                    c.reason
                ));
                if let Some(disk) = &self.engine.disk {
                    disk.discard(&c);
                }
                None
            }
        }
    }

    fn lookup_meta(&mut self, key: &Hash) -> Option<EntryMeta> {
        let generation = self.engine.generation;
        if let Some(e) = self.engine.memory().entries.get_mut(key) {
            e.last_used = generation;
            return Some(e.meta.clone());
        }
        let disk = self.engine.disk.as_ref()?;
        let record = disk.meta(key);
        self.keep_intact(record)
    }

    /// A node's key from its pre-key and the current content of the files it read last time.
    fn resolve_key(&mut self, i: usize) -> Option<Hash> {
        let prekey = self.compute_prekey(i)?;
        self.prekey[i] = Some(prekey);
        let manifest = self.lookup_manifest(&prekey)?;
        let mut current = Vec::with_capacity(manifest.reads.len());
        for r in &manifest.reads {
            self.run_inputs.protect(&r.path);
            self.watched.push(r.path.clone());
            let hash = self.hash_file(&r.path)?;
            current.push(FileRecord { path: r.path.clone(), hash });
        }
        let key = Self::full_key(&prekey, &current);
        self.reads.extend(current);
        Some(key)
    }

    /// The cache entry for a key, when it is usable: a sink's written files must be unchanged,
    /// and a node with outputs must have its values in memory or on disk.
    fn usable_hit(&mut self, key: &Hash) -> Option<EntryMeta> {
        if self.bad_keys.contains(key) {
            return None;
        }
        let meta = self.lookup_meta(key)?;
        for w in &meta.writes {
            if self.hash_file(&w.path) != Some(w.hash) {
                return None;
            }
        }
        if meta.has_values {
            let in_memory = self.engine.memory().entries.get(key).is_some_and(|e| e.values.is_some());
            let on_disk = self.engine.disk.as_ref().is_some_and(|d| d.has_values(key));
            if !in_memory && !on_disk {
                return None;
            }
        }
        Some(meta)
    }

    fn predict_keys(&mut self, needed: &[usize]) {
        for &i in needed {
            if let Some(k) = self.resolve_key(i) {
                self.key[i] = Some(k);
                self.hit[i] = self.usable_hit(&k);
            }
        }
    }

    fn demand_run(&mut self, i: usize) {
        if self.task[i] == Some(Task::Run) {
            return;
        }
        self.task[i] = Some(Task::Run);
        let sources: Vec<usize> = self.graph.nodes[i].inputs.iter().map(|inp| inp.source).collect();
        for s in sources {
            self.demand_value(s);
        }
    }

    fn demand_value(&mut self, i: usize) {
        if self.task[i].is_some() || self.values[i].is_some() {
            return;
        }
        if self.hit[i].is_some() {
            self.task[i] = Some(Task::Load);
        } else {
            self.demand_run(i);
        }
    }

    fn failed_input(&self, i: usize) -> Option<String> {
        self.graph.nodes[i].inputs.iter().find_map(|inp| match &self.status[inp.source] {
            Some(Status::Failed(_)) => Some(self.graph.nodes[inp.source].name.clone()),
            Some(Status::Skipped(by)) => Some(by.clone()),
            _ => None,
        })
    }

    fn execute(&mut self) {
        let engine = self.engine;
        let graph = self.graph;
        let options = self.options;
        let tasks = self.task.iter().filter(|t| t.is_some()).count();
        let jobs = options.jobs.clamp(1, MAX_JOBS).min(tasks.max(1));
        let (job_tx, job_rx) = crossbeam_channel::unbounded::<(usize, Box<dyn FnOnce() -> Outcome + Send + '_>)>();
        let (done_tx, done_rx) = crossbeam_channel::unbounded::<(usize, Outcome)>();
        std::thread::scope(|scope| {
            let mut workers = 0;
            for _ in 0..jobs {
                let job_rx = job_rx.clone();
                let done_tx = done_tx.clone();
                let spawned =
                    std::thread::Builder::new().name("regionink-worker".into()).spawn_scoped(scope, move || {
                        while let Ok((i, job)) = job_rx.recv() {
                            // Whatever happens in a job, the coordinator gets an outcome.
                            let outcome = std::panic::catch_unwind(AssertUnwindSafe(job)).unwrap_or_else(|panic| {
                                Outcome::Ran(Ran {
                                    result: Err(format!(
                                        "the engine panicked while handling this node: {}",
                                        panic_message(&*panic)
                                    )),
                                    cache_warnings: Vec::new(),
                                    warnings: Vec::new(),
                                    attempted: Vec::new(),
                                })
                            });
                            if done_tx.send((i, outcome)).is_err() {
                                break;
                            }
                        }
                    });
                match spawned {
                    Ok(_) => workers += 1,
                    Err(e) => {
                        self.cache_warnings.push(format!("could start only {workers} worker thread(s): {e}"));
                        break;
                    }
                }
            }
            drop(done_tx);
            if workers == 0 {
                for i in 0..graph.nodes.len() {
                    if self.task[i].is_some() && self.status[i].is_none() {
                        self.status[i] = Some(Status::Failed("no worker thread could be started".into()));
                    }
                }
                return;
            }
            let mut dispatched = vec![false; graph.nodes.len()];
            let mut started: Vec<Option<Instant>> = vec![None; graph.nodes.len()];
            let mut running = 0usize;
            loop {
                let cancelled = options.cancel.load(Ordering::Relaxed);
                // Dispatch every ready task.
                for i in 0..graph.nodes.len() {
                    let Some(task) = self.task[i] else { continue };
                    if dispatched[i] || self.status[i].is_some() {
                        continue;
                    }
                    if cancelled {
                        self.status[i] = Some(Status::Cancelled);
                        continue;
                    }
                    if task == Task::Run {
                        if let Some(by) = self.failed_input(i) {
                            self.status[i] = Some(Status::Skipped(by));
                            continue;
                        }
                        if graph.nodes[i].inputs.iter().any(|inp| self.status[inp.source] == Some(Status::Cancelled)) {
                            self.status[i] = Some(Status::Cancelled);
                            continue;
                        }
                        let ready = graph.nodes[i].inputs.iter().all(|inp| self.values[inp.source].is_some());
                        if !ready {
                            continue;
                        }
                        // Inputs are known now: the cache may have this node after all.
                        if self.key[i].is_none()
                            && let Some(k) = self.resolve_key(i)
                        {
                            self.key[i] = Some(k);
                            if let Some(meta) = self.usable_hit(&k) {
                                self.hit[i] = Some(meta.clone());
                                if !meta.has_values {
                                    self.values[i] = Some(Arc::new(Outputs::new()));
                                    self.status[i] = Some(Status::Cached);
                                    self.meta[i] = Some(meta);
                                    continue;
                                }
                                self.task[i] = Some(Task::Load);
                            }
                        }
                    }
                    dispatched[i] = true;
                    started[i] = Some(Instant::now());
                    running += 1;
                    let job: Box<dyn FnOnce() -> Outcome + Send> = match self.task[i] {
                        Some(Task::Load) => {
                            let key = self.key[i].expect("a load task has a key");
                            let node = &graph.nodes[i];
                            Box::new(move || Outcome::Loaded(load_values(engine, &key, node)))
                        }
                        _ => {
                            if let Some(on_start) = &options.on_start {
                                on_start(&graph.nodes[i].name);
                            }
                            let inputs: Inputs = graph.nodes[i]
                                .inputs
                                .iter()
                                .filter_map(|inp| {
                                    let v = self.values[inp.source].as_ref()?.get(&inp.source_port)?.clone();
                                    Some((inp.port.clone(), v))
                                })
                                .collect();
                            let prekey = self.compute_prekey(i).expect("inputs are done, so their keys are known");
                            self.prekey[i] = Some(prekey);
                            let run_inputs = self.run_inputs.clone();
                            Box::new(move || run_node(engine, graph, options, i, prekey, inputs, run_inputs))
                        }
                    };
                    if job_tx.send((i, job)).is_err() {
                        break;
                    }
                }
                if running == 0 {
                    break;
                }
                let Ok((i, outcome)) = done_rx.recv() else { break };
                running -= 1;
                self.seconds[i] = started[i].map_or(0.0, |s| s.elapsed().as_secs_f64());
                match outcome {
                    Outcome::Loaded(Ok(values)) => {
                        self.values[i] = Some(values);
                        self.status[i] = Some(Status::Cached);
                        self.meta[i] = self.hit[i].clone();
                    }
                    Outcome::Loaded(Err(warning)) => {
                        // Corrupt or vanished: recompute it, and never trust that key again
                        // in this run (the record may not even be deletable).
                        self.cache_warnings.push(warning);
                        if let Some(k) = self.key[i] {
                            self.bad_keys.insert(k);
                        }
                        dispatched[i] = false;
                        self.hit[i] = None;
                        self.key[i] = None;
                        self.demand_run_again(i);
                    }
                    Outcome::Ran(ran) => {
                        self.cache_warnings.extend(ran.cache_warnings);
                        self.watched.extend(ran.attempted);
                        if ran.result.is_err() {
                            self.failure_warnings[i] = ran.warnings;
                        }
                        match ran.result {
                            Ok(ran) => {
                                let clash = ran.meta.writes.iter().find_map(|w| {
                                    let j = *self.written_by.entry(w.path.clone()).or_insert(i);
                                    (j != i).then(|| (w.path.clone(), j))
                                });
                                self.reads.extend(ran.reads);
                                self.key[i] = Some(ran.key);
                                self.values[i] = Some(ran.values);
                                self.meta[i] = Some(ran.meta);
                                self.status[i] = Some(match clash {
                                    None => Status::Ran,
                                    Some((path, j)) => Status::Failed(format!(
                                        "writes {}, which node `{}` writes too: give each sink its own file",
                                        path.display(),
                                        graph.nodes[j].name
                                    )),
                                });
                            }
                            Err(e) if e == "cancelled" => self.status[i] = Some(Status::Cancelled),
                            Err(e) => self.status[i] = Some(Status::Failed(e)),
                        }
                    }
                }
            }
            drop(job_tx);
        });
    }

    fn demand_run_again(&mut self, i: usize) {
        self.task[i] = None;
        self.demand_run(i);
    }

    fn into_report(self, needed: &[usize]) -> RunReport {
        let mut watched = self.watched;
        let mut nodes = Vec::new();
        for &i in needed {
            let node = &self.graph.nodes[i];
            let status = match &self.status[i] {
                Some(s) => s.clone(),
                None if self.hit[i].is_some() => Status::Cached,
                None if self.options.cancel.load(Ordering::Relaxed) => Status::Cancelled,
                None => Status::Cached,
            };
            let meta = self.meta[i].clone().or_else(|| self.hit[i].clone());
            let summary = meta
                .as_ref()
                .and_then(|m| serde_json::from_str::<Map<String, Json>>(&m.summary_json).ok())
                .unwrap_or_default();
            let warnings = match &status {
                Status::Failed(_) => self.failure_warnings[i].clone(),
                _ => meta.map(|m| m.warnings).unwrap_or_default(),
            };
            nodes.push(NodeReport {
                name: node.name.clone(),
                stage: node.stage.name().to_string(),
                key: self.key[i].as_ref().map(hex),
                cached: status == Status::Cached,
                seconds: self.seconds[i],
                summary,
                status,
                warnings,
            });
        }
        watched.sort();
        watched.dedup();
        let mut reads = self.reads;
        reads.sort_by(|a, b| a.path.cmp(&b.path));
        reads.dedup();
        RunReport { nodes, seconds: 0.0, watched, reads, cache_warnings: self.cache_warnings }
    }
}

/// A key from its hex text.
fn parse_hex_key(text: &str) -> Option<Hash> {
    let bytes = text.as_bytes();
    let mut key = Hash::default();
    if bytes.len() != key.len() * 2 {
        return None;
    }
    for (k, pair) in key.iter_mut().zip(bytes.chunks(2)) {
        *k = u8::from_str_radix(std::str::from_utf8(pair).ok()?, 16).ok()?;
    }
    Some(key)
}

/// The text of a panic payload.
fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    panic
        .downcast_ref::<String>()
        .cloned()
        .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_else(|| "unknown panic".into())
}

/// Checks that cached outputs have every declared port, of its kind.
fn fits_ports(outputs: &Outputs, node: &crate::graph::Node) -> Result<(), String> {
    for spec in &node.output_ports {
        match outputs.get(&spec.name) {
            Some(v) if spec.accepts(v.kind()) => {}
            Some(v) => {
                return Err(format!("holds a {} on output `{}`, declared {}", v.kind(), spec.name, spec.kinds_text()));
            }
            None => return Err(format!("lacks the output `{}`", spec.name)),
        }
    }
    Ok(())
}

fn load_values(engine: &Engine, key: &Hash, node: &crate::graph::Node) -> Result<Arc<Outputs>, String> {
    let values = load_raw_values(engine, key)?;
    if let Err(why) = fits_ports(&values, node) {
        if let Some(disk) = &engine.disk {
            disk.discard_values(key);
        }
        if let Some(e) = engine.memory().entries.get_mut(key) {
            e.values = None;
        }
        return Err(format!("cache entry {} of node `{}` {why}; discarded and recomputed", hex(key), node.name));
    }
    Ok(values)
}

fn load_raw_values(engine: &Engine, key: &Hash) -> Result<Arc<Outputs>, String> {
    if let Some(v) = engine.memory().entries.get(key).and_then(|e| e.values.clone()) {
        return Ok(v);
    }
    let Some(disk) = engine.disk.as_ref() else {
        return Err(format!("cache entry {} vanished; recomputing", hex(key)));
    };
    match disk.values(key) {
        Ok(Some(v)) => {
            let v = Arc::new(v);
            if let Some(e) = engine.memory().entries.get_mut(key) {
                e.values = Some(v.clone());
            }
            Ok(v)
        }
        Ok(None) => Err(format!("cache entry {} vanished; recomputing", hex(key))),
        Err(c) => {
            disk.discard(&c);
            Err(format!("cache record {} is corrupt ({}); discarded and recomputed", c.path.display(), c.reason))
        }
    }
}

fn summarize(outputs: &Outputs, writes: &[FileRecord]) -> Map<String, Json> {
    let mut summary = Map::new();
    let single = outputs.len() == 1;
    for (port, value) in outputs {
        for (k, v) in value.summary() {
            let name = if single || !summary.contains_key(&k) { k } else { format!("{port}.{k}") };
            summary.insert(name, v);
        }
    }
    if !writes.is_empty() {
        summary.insert("files".into(), json!(writes.len()));
    }
    summary
}

fn run_node(
    engine: &Engine,
    graph: &Graph,
    options: &RunOptions,
    i: usize,
    prekey: Hash,
    inputs: Inputs,
    run_inputs: Arc<regionink_core::RunInputs>,
) -> Outcome {
    let node = &graph.nodes[i];
    let progress = options.progress.start(&node.name, node.stage.name());
    let ctx = Context::new(&node.name, &graph.base_dir, progress, options.cancel.clone())
        .with_run_inputs(run_inputs)
        .with_write_scope(node.write_scope.clone());
    let started = Instant::now();
    let result = std::panic::catch_unwind(AssertUnwindSafe(|| node.stage.run(&ctx, &inputs, &node.params)));
    let seconds = started.elapsed().as_secs_f64();
    let records = ctx.records();
    let fail = |e: String| {
        Outcome::Ran(Ran {
            result: Err(e),
            cache_warnings: Vec::new(),
            warnings: records.warnings.clone(),
            attempted: records.attempted.clone(),
        })
    };
    let result = match result {
        Ok(Ok(outputs)) => Ok(outputs),
        Ok(Err(e)) if e.cancelled => Err("cancelled".to_string()),
        Ok(Err(e)) => Err(match &e.param {
            Some(p) => format!("parameter `{p}`: {}", e.message),
            None => e.message,
        }),
        Err(panic) => {
            let msg = panic_message(&*panic);
            Err(format!("stage `{}` panicked: {msg} (this is a bug in the stage; please report it)", node.stage.name()))
        }
    };
    let outputs = match result {
        Ok(o) => o,
        Err(e) => return fail(e),
    };
    // Every declared output must be there, of its kind.
    for spec in &node.output_ports {
        match outputs.get(&spec.name) {
            Some(v) if spec.accepts(v.kind()) => {}
            Some(v) => {
                return fail(format!(
                    "stage `{}` returned a {} on output `{}`, declared {}",
                    node.stage.name(),
                    v.kind(),
                    spec.name,
                    spec.kinds_text()
                ));
            }
            None => {
                return fail(format!("stage `{}` did not return its output `{}`", node.stage.name(), spec.name));
            }
        }
    }
    let key = RunState::full_key(&prekey, &records.reads);
    let summary = summarize(&outputs, &records.writes);
    let meta = EntryMeta {
        summary_json: serde_json::to_string(&summary).unwrap_or_else(|_| "{}".into()),
        warnings: records.warnings.clone(),
        writes: records.writes.clone(),
        has_values: !outputs.is_empty(),
        seconds,
    };
    let values = Arc::new(outputs);
    let manifest = Manifest { reads: records.reads.clone() };
    let mut cache_warnings = Vec::new();
    {
        let mut memory = engine.memory();
        memory.manifests.insert(prekey, manifest.clone());
        memory
            .entries
            .insert(key, MemEntry { meta: meta.clone(), values: Some(values.clone()), last_used: engine.generation });
    }
    if let Some(disk) = &engine.disk
        && let Err(e) = disk.put_entry(&key, &meta, &values).and_then(|_| disk.put_manifest(&prekey, &manifest))
    {
        cache_warnings.push(format!("could not write the disk cache in {}: {e}", disk.root().display()));
    }
    Outcome::Ran(Ran {
        result: Ok(RanNode { key, values, meta, reads: records.reads.clone() }),
        cache_warnings,
        warnings: records.warnings,
        attempted: records.attempted,
    })
}
