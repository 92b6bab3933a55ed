//! One run: which nodes must run and which load from the cache, and a pool of worker threads
//! that does the work, independent branches in parallel.
//!
//! 1. **Plan.** In topological order each needed node's key is resolved ([`super::keys`]); a
//!    target whose key has a usable entry (a sink's written files unchanged, values at hand) is
//!    done. Any other runs, which demands its inputs' values: a cached input is loaded, any other
//!    runs, recursively.
//! 2. **Execute.** Ready tasks go to the workers. A node whose key was unknown while planning (an
//!    input had to run) is looked up again once its inputs are done: when they came out as they
//!    were, it is found, and so is everything after it. A damaged cache record is discarded
//!    with a warning and its node recomputed. A failing node stops only what depends on it; a
//!    panic anywhere is caught and reported.

use std::collections::{HashMap, HashSet};
use std::panic::AssertUnwindSafe;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Instant;

use regionink_core::{FileRecord, Hash, Inputs, Outputs, RunInputs, hash_bytes, hex};

use super::invoke::{self, Failure, Job, PortMismatch, Ran};
use super::report::{NodeReport, RunReport, Status};
use super::store::Store;
use super::{Engine, KeyframeResults, MAX_JOBS, RunOptions, keys};
use crate::cache::EntryMeta;
use crate::diagnostics::Location;
use crate::graph::{Graph, Node};

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Task {
    Load,
    Run,
}

enum Outcome {
    Loaded(Result<Arc<Outputs>, String>),
    Ran(Box<Ran>),
}

/// A node's work, sent to a worker.
type Work<'a> = (usize, Box<dyn FnOnce() -> Outcome + Send + 'a>);

/// Everything the run knows of one node.
#[derive(Default)]
struct NodeState {
    key: Option<Hash>,
    /// The cache entry that describes its outputs: a usable one found while planning, or the
    /// one its run produced. Its output hashes make the keys of the nodes that read it.
    entry: Option<EntryMeta>,
    task: Option<Task>,
    values: Option<Arc<Outputs>>,
    status: Option<Status>,
    seconds: f64,
    /// Warnings of a failed run (a successful one keeps them in its entry).
    failure_warnings: Vec<String>,
    /// Where in the graph a failure points: the parameter the stage blamed.
    failed_at: Option<Location>,
    dispatched: bool,
    started: Option<Instant>,
}

/// The per-run bookkeeping.
pub struct RunState<'a> {
    engine: &'a Engine,
    graph: &'a Graph,
    options: &'a RunOptions,
    nodes: Vec<NodeState>,
    file_hashes: HashMap<PathBuf, Option<Hash>>,
    /// Keys whose entries failed to load: not trusted again in this run.
    bad_keys: HashSet<Hash>,
    written_by: HashMap<PathBuf, usize>,
    reads: Vec<FileRecord>,
    watched: Vec<PathBuf>,
    cache_warnings: Vec<String>,
    /// What no node may write over.
    run_inputs: Arc<RunInputs>,
    /// The results at their keyframes of the nodes that read keyframes.
    keyframes: &'a KeyframeResults,
}

fn store(engine: &Engine) -> &Store {
    &engine.store
}

impl<'a> RunState<'a> {
    pub fn new(engine: &'a Engine, graph: &'a Graph, options: &'a RunOptions, keyframes: &'a KeyframeResults) -> Self {
        let run_inputs = Arc::new(RunInputs::default());
        run_inputs.protect(&graph.path);
        Self {
            engine,
            graph,
            options,
            nodes: graph.nodes.iter().map(|_| NodeState::default()).collect(),
            file_hashes: HashMap::new(),
            bad_keys: HashSet::new(),
            written_by: HashMap::new(),
            reads: Vec::new(),
            watched: Vec::new(),
            cache_warnings: Vec::new(),
            run_inputs,
            keyframes,
        }
    }

    /// Plans the targets, runs what must run, and reports on `needed` (the targets and their
    /// ancestors).
    pub fn run(mut self, targets: &[usize], needed: &[usize]) -> RunReport {
        for &i in needed {
            if let Some(k) = self.resolve_key(i) {
                self.nodes[i].key = Some(k);
                self.nodes[i].entry = self.usable_entry(&k);
            }
        }
        for &t in targets {
            if self.nodes[t].entry.is_none() {
                self.demand_run(t);
            }
        }
        self.execute();
        self.into_report(needed)
    }

    fn hash_file(&mut self, path: &Path) -> Option<Hash> {
        if let Some(h) = self.file_hashes.get(path) {
            return *h;
        }
        let h = regionink_core::context::read_regular_file(path).ok().map(|b| hash_bytes(&b));
        self.file_hashes.insert(path.to_path_buf(), h);
        h
    }

    fn prekey(&self, i: usize) -> Option<Hash> {
        let keyframes = self.keyframes.get(&i);
        keys::prekey(self.graph, &self.graph.nodes[i], keyframes, |source, port| {
            self.nodes[source].entry.as_ref()?.port_hashes.get(port).copied()
        })
    }

    fn warn<T>(&mut self, (record, warning): super::store::Lookup<T>) -> Option<T> {
        self.cache_warnings.extend(warning);
        record
    }

    /// A node's key from its pre-key and the current content of the files it read last time.
    fn resolve_key(&mut self, i: usize) -> Option<Hash> {
        let prekey = self.prekey(i)?;
        let lookup = store(self.engine).manifest(&prekey);
        let manifest = self.warn(lookup)?;
        let mut current = Vec::with_capacity(manifest.reads.len());
        for r in &manifest.reads {
            self.run_inputs.protect(&r.path);
            self.watched.push(r.path.clone());
            let hash = self.hash_file(&r.path)?;
            current.push(FileRecord { path: r.path.clone(), hash });
        }
        let key = keys::full_key(&prekey, &current);
        self.reads.extend(current);
        Some(key)
    }

    /// The cache entry for a key, when it is usable: a sink's written files must be unchanged,
    /// and a node with outputs must have its values in memory or on disk.
    fn usable_entry(&mut self, key: &Hash) -> Option<EntryMeta> {
        if self.bad_keys.contains(key) {
            return None;
        }
        let lookup = store(self.engine).meta(key, self.engine.generation);
        let meta = self.warn(lookup)?;
        for w in &meta.writes {
            if self.hash_file(&w.path) != Some(w.hash) {
                return None;
            }
        }
        if meta.has_values && !store(self.engine).has_values(key) {
            return None;
        }
        Some(meta)
    }

    fn demand_run(&mut self, i: usize) {
        if self.nodes[i].task == Some(Task::Run) {
            return;
        }
        self.nodes[i].task = Some(Task::Run);
        for inp in &self.graph.nodes[i].inputs {
            self.demand_value(inp.source);
        }
    }

    fn demand_value(&mut self, i: usize) {
        let node = &mut self.nodes[i];
        if node.task.is_some() || node.values.is_some() {
            return;
        }
        if node.entry.is_some() {
            node.task = Some(Task::Load);
        } else {
            self.demand_run(i);
        }
    }

    fn failed_input(&self, i: usize) -> Option<String> {
        self.graph.nodes[i].inputs.iter().find_map(|inp| match &self.nodes[inp.source].status {
            Some(Status::Failed(_)) => Some(self.graph.nodes[inp.source].name.clone()),
            Some(Status::Skipped(by)) => Some(by.clone()),
            _ => None,
        })
    }

    /// Whether node `i` is to be dispatched now; settles on the way what needs no work
    /// (cancelled, skipped, found in the cache after all).
    fn ready(&mut self, i: usize, cancelled: bool) -> bool {
        let graph = self.graph;
        let node = &self.nodes[i];
        if node.task.is_none() || node.dispatched || node.status.is_some() {
            return false;
        }
        if cancelled {
            self.nodes[i].status = Some(Status::Cancelled);
            return false;
        }
        if node.task != Some(Task::Run) {
            return true;
        }
        if let Some(by) = self.failed_input(i) {
            self.nodes[i].status = Some(Status::Skipped(by));
            return false;
        }
        let inputs = &graph.nodes[i].inputs;
        if inputs.iter().any(|inp| self.nodes[inp.source].status == Some(Status::Cancelled)) {
            self.nodes[i].status = Some(Status::Cancelled);
            return false;
        }
        if !inputs.iter().all(|inp| self.nodes[inp.source].values.is_some()) {
            return false;
        }
        // Its inputs are done, so its key is known now: the cache may have it after all.
        if self.nodes[i].key.is_none()
            && let Some(k) = self.resolve_key(i)
        {
            self.nodes[i].key = Some(k);
            if let Some(meta) = self.usable_entry(&k) {
                let has_values = meta.has_values;
                let node = &mut self.nodes[i];
                node.entry = Some(meta);
                if !has_values {
                    node.values = Some(Arc::new(Outputs::new()));
                    node.status = Some(Status::Cached);
                    return false;
                }
                node.task = Some(Task::Load);
            }
        }
        true
    }

    /// The work of node `i`, to run on a worker.
    fn job(&mut self, i: usize) -> Box<dyn FnOnce() -> Outcome + Send + 'a> {
        let (engine, graph, options) = (self.engine, self.graph, self.options);
        let node = &graph.nodes[i];
        if self.nodes[i].task == Some(Task::Load) {
            let key = self.nodes[i].key.expect("a load task has a key");
            return Box::new(move || Outcome::Loaded(load_values(store(engine), &key, node)));
        }
        if let Some(on_start) = &options.on_start {
            on_start(&node.name);
        }
        let inputs: Inputs = node
            .inputs
            .iter()
            .filter_map(|inp| {
                let v = self.nodes[inp.source].values.as_ref()?.get(&inp.source_port)?.clone();
                Some((inp.port.clone(), v))
            })
            .collect();
        let prekey = self.prekey(i).expect("inputs are done, so their output hashes are known");
        let keyframes = match self.keyframes.get(&i) {
            None => Vec::new(),
            Some(Ok(k)) => k.clone(),
            Some(Err(why)) => {
                let why = why.clone();
                return Box::new(move || Outcome::Ran(Box::new(Ran::failed(why))));
            }
        };
        let job = Job {
            store: store(engine),
            generation: engine.generation,
            base_dir: &graph.base_dir,
            frame: graph.frame,
            options,
            node,
            prekey,
            inputs,
            keyframes,
            run_inputs: self.run_inputs.clone(),
        };
        Box::new(move || Outcome::Ran(Box::new(invoke::run(job))))
    }

    fn execute(&mut self) {
        let tasks = self.nodes.iter().filter(|n| n.task.is_some()).count();
        let jobs = self.options.jobs.clamp(1, MAX_JOBS).min(tasks.max(1));
        let (job_tx, job_rx) = crossbeam_channel::unbounded::<Work<'a>>();
        let (done_tx, done_rx) = crossbeam_channel::unbounded::<(usize, Outcome)>();
        std::thread::scope(|scope| {
            let mut workers = 0;
            for _ in 0..jobs {
                let job_rx = job_rx.clone();
                let done_tx = done_tx.clone();
                let spawned = std::thread::Builder::new()
                    .name("regionink-worker".into())
                    .spawn_scoped(scope, move || work(&job_rx, &done_tx));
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
                for node in self.nodes.iter_mut().filter(|n| n.task.is_some() && n.status.is_none()) {
                    node.status = Some(Status::Failed("no worker thread could be started".into()));
                }
                return;
            }
            let mut running = 0usize;
            loop {
                let cancelled = self.options.cancel.load(Ordering::Relaxed);
                for i in 0..self.nodes.len() {
                    if !self.ready(i, cancelled) {
                        continue;
                    }
                    self.nodes[i].dispatched = true;
                    self.nodes[i].started = Some(Instant::now());
                    running += 1;
                    let job = self.job(i);
                    if job_tx.send((i, job)).is_err() {
                        break;
                    }
                }
                if running == 0 {
                    break;
                }
                let Ok((i, outcome)) = done_rx.recv() else { break };
                running -= 1;
                self.nodes[i].seconds = self.nodes[i].started.map_or(0.0, |s| s.elapsed().as_secs_f64());
                self.finish(i, outcome);
            }
            drop(job_tx);
        });
    }

    /// Takes in what a worker did for node `i`.
    fn finish(&mut self, i: usize, outcome: Outcome) {
        match outcome {
            Outcome::Loaded(Ok(values)) => {
                self.nodes[i].values = Some(values);
                self.nodes[i].status = Some(Status::Cached);
            }
            Outcome::Loaded(Err(warning)) => {
                // Damaged or vanished: recompute it, and never trust that key again in this run
                // (the record may not even be deletable).
                self.cache_warnings.push(warning);
                let node = &mut self.nodes[i];
                if let Some(k) = node.key.take() {
                    self.bad_keys.insert(k);
                }
                node.dispatched = false;
                node.entry = None;
                node.task = None;
                self.demand_run(i);
            }
            Outcome::Ran(ran) => {
                let ran = *ran;
                self.cache_warnings.extend(ran.cache_warnings);
                self.watched.extend(ran.attempted);
                match ran.result {
                    Ok(produced) => {
                        let clash = produced.meta.writes.iter().find_map(|w| {
                            let j = *self.written_by.entry(w.path.clone()).or_insert(i);
                            (j != i).then(|| (w.path.clone(), j))
                        });
                        self.reads.extend(produced.reads);
                        let node = &mut self.nodes[i];
                        node.key = Some(produced.key);
                        node.values = Some(produced.values);
                        node.entry = Some(produced.meta);
                        node.status = Some(match clash {
                            None if produced.from_cache => Status::Cached,
                            None => Status::Ran,
                            Some((path, j)) => Status::Failed(format!(
                                "writes {}, which node `{}` writes too: give each sink its own file",
                                path.display(),
                                self.graph.nodes[j].name
                            )),
                        });
                    }
                    Err(Failure::Cancelled) => self.nodes[i].status = Some(Status::Cancelled),
                    Err(Failure::Error { message, param }) => {
                        let at = param.and_then(|p| self.graph.nodes[i].param_locations.get(&p).cloned());
                        self.nodes[i].failure_warnings = ran.warnings;
                        self.nodes[i].failed_at = at;
                        self.nodes[i].status = Some(Status::Failed(message));
                    }
                }
            }
        }
    }

    fn into_report(self, needed: &[usize]) -> RunReport {
        let cancelled = self.options.cancel.load(Ordering::Relaxed);
        let mut nodes = Vec::new();
        for &i in needed {
            let node = &self.graph.nodes[i];
            let state = &self.nodes[i];
            let status = match &state.status {
                Some(s) => s.clone(),
                None if state.entry.is_none() && cancelled => Status::Cancelled,
                None => Status::Cached,
            };
            let warnings = match &status {
                Status::Failed(_) => state.failure_warnings.clone(),
                _ => state.entry.as_ref().map(|m| m.warnings.clone()).unwrap_or_default(),
            };
            nodes.push(NodeReport {
                name: node.name.clone(),
                frame: self.graph.frame.frame,
                stage: node.stage.name().to_string(),
                key: state.key,
                cached: status == Status::Cached,
                seconds: state.seconds,
                summary: state.entry.as_ref().map(|m| m.summary.clone()).unwrap_or_default(),
                location: state.failed_at.clone(),
                writes: match status {
                    Status::Ran | Status::Cached => state.entry.as_ref().map(|m| m.writes.clone()).unwrap_or_default(),
                    _ => Vec::new(),
                },
                status,
                warnings,
            });
        }
        let mut watched = self.watched;
        watched.sort();
        watched.dedup();
        let mut reads = self.reads;
        reads.sort_by(|a, b| a.path.cmp(&b.path));
        reads.dedup();
        RunReport { nodes, seconds: 0.0, watched, reads, cache_warnings: self.cache_warnings }
    }
}

/// A worker: runs jobs until the channel closes; whatever happens in a job, an outcome goes back.
fn work<'a>(jobs: &crossbeam_channel::Receiver<Work<'a>>, done: &crossbeam_channel::Sender<(usize, Outcome)>) {
    while let Ok((i, job)) = jobs.recv() {
        let outcome = std::panic::catch_unwind(AssertUnwindSafe(job)).unwrap_or_else(|panic| {
            Outcome::Ran(Box::new(Ran::failed(format!(
                "the engine panicked while handling this node: {}",
                invoke::panic_message(&*panic)
            ))))
        });
        if done.send((i, outcome)).is_err() {
            break;
        }
    }
}

/// The values of a cached entry, checked against the node's ports.
fn load_values(store: &Store, key: &Hash, node: &Node) -> Result<Arc<Outputs>, String> {
    let values = store.values(key)?;
    if let Err(mismatch) = invoke::check_ports(&values, node) {
        store.forget_values(key);
        let why = match mismatch {
            PortMismatch::WrongKind(port, kind, declared) => {
                format!("holds a {kind} on output `{port}`, declared {declared}")
            }
            PortMismatch::Missing(port) => format!("lacks the output `{port}`"),
        };
        return Err(format!("cache entry {} of node `{}` {why}; discarded and recomputed", hex(key), node.name));
    }
    Ok(values)
}
