//! The live preview of watch mode (`regionink watch GRAPH --serve`): what the page shows, kept
//! up to date by the watch loop, and the loopback HTTP server that shows it ([`server`]).
//!
//! The watch loop tells a [`Preview`] what happens (a graph loaded or refused, a run started, a
//! node started computing, a run finished); the preview keeps one [`State`] behind a mutex,
//! bumps its version on every change and wakes the page's event streams. Pictures are the
//! outputs `write_png` can draw (`Image`, `Buffers`, `Lines`) of the nodes the run evaluated,
//! PNG-encoded once per cache key exactly as `write_png` would, and served from memory: the
//! server never opens a file.

pub mod server;
pub mod tune;

use std::collections::{BTreeMap, HashMap};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::Duration;

use regionink_core::{Hash, Value, ValueKind, hex};
use serde::Serialize;

use crate::engine::{Engine, RunReport, Status};
use crate::graph::Graph;

/// What a node is doing, as the page colours it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum NodeState {
    /// The run has not reached it yet.
    Waiting,
    /// Its stage is running.
    Computing,
    /// Its stage ran in the last run.
    Computed,
    /// Its outputs came from the cache.
    Cached,
    /// Its stage failed.
    Failed,
    /// Not run because an input failed.
    Skipped,
    /// The run was cancelled.
    Cancelled,
    /// Not needed by the run's targets.
    Unused,
}

/// One picture a node produced.
#[derive(Clone, Debug, Serialize)]
pub struct ImageView {
    /// The output port.
    pub port: String,
    /// Where the page fetches it; the query changes with the content.
    pub url: String,
    /// Pixels.
    pub width: u32,
    /// Pixels.
    pub height: u32,
    /// Its picture at each frame of the range drawn so far (a range of one frame: none).
    pub frames: Vec<FrameImageView>,
}

/// A picture at one frame of a range.
#[derive(Clone, Debug, Serialize)]
pub struct FrameImageView {
    /// The frame.
    pub frame: i64,
    /// Where the page fetches it.
    pub url: String,
}

/// One input edge.
#[derive(Clone, Debug, Serialize)]
pub struct EdgeView {
    /// This node's input port.
    pub port: String,
    /// The node it reads.
    pub source: String,
    /// That node's output port.
    pub source_port: String,
}

/// One node as the page shows it.
#[derive(Clone, Debug, Serialize)]
pub struct NodeView {
    /// Node name.
    pub name: String,
    /// Stage name.
    pub stage: String,
    /// Inputs, by port.
    pub inputs: Vec<EdgeView>,
    /// Parameters as written (RON text), by name.
    pub params: BTreeMap<String, String>,
    /// What it is doing.
    pub state: NodeState,
    /// Its error, when it failed or was skipped.
    pub error: Option<String>,
    /// Seconds spent on it in the last run (running, or loading from the cache).
    pub seconds: f64,
    /// Seconds its stage took when it last ran with its current key, if this preview saw it.
    pub computed_seconds: Option<f64>,
    /// Warnings it gave.
    pub warnings: Vec<String>,
    /// Its pictures (outputs `write_png` can draw).
    pub images: Vec<ImageView>,
    /// Its parameters as the page's controls.
    pub controls: Vec<tune::ParamControl>,
}

/// Where watch mode is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Phase {
    /// Before the first run.
    Starting,
    /// A run is going on.
    Running,
    /// The last run succeeded.
    Ok,
    /// A node failed in the last run.
    Failed,
    /// The graph file does not load; the last good outputs stay.
    Invalid,
    /// The graph loaded but the run could not start (an unknown `--target`, say).
    Refused,
}

/// Everything the page shows.
#[derive(Clone, Debug, Serialize)]
pub struct State {
    /// Bumped on every change.
    pub version: u64,
    /// Watch mode's run counter.
    pub run: u64,
    /// The graph file.
    pub graph: String,
    /// Where watch mode is.
    pub phase: Phase,
    /// The graph's located errors, or why a run could not start.
    pub error: Option<String>,
    /// Wall-clock seconds of the last finished run.
    pub seconds: f64,
    /// Nodes of the last graph that loaded, in topological order.
    pub nodes: Vec<NodeView>,
    /// The frames of the range drawn so far whose pictures the page can scrub through (empty
    /// for a still).
    pub frames: Vec<i64>,
    /// The page's pending overrides (in memory, like `--set`, until Save or Revert).
    pub overrides: Vec<tune::PageOverride>,
    /// Why the page's last change was refused (the loader's diagnostics, or the rule it broke).
    pub override_error: Option<String>,
    /// The graph file changed on disk while overrides were pending (the page asks: Save anyway,
    /// or Revert).
    pub file_changed_while_pending: bool,
}

/// A PNG ready to serve.
#[derive(Clone)]
pub struct Png {
    /// The encoded file.
    pub bytes: Arc<Vec<u8>>,
    width: u32,
    height: u32,
}

struct Inner {
    state: State,
    /// Current pictures by (node, port).
    images: HashMap<(String, String), Png>,
    /// Pictures of the range's frames by (node, port, frame).
    frame_images: HashMap<(String, String, i64), Png>,
    /// Encoded pictures by (key, port), so an unchanged output is not encoded again.
    encoded: HashMap<(Hash, String), Png>,
    /// Stage seconds by key, from runs this preview saw.
    computed: HashMap<Hash, f64>,
    closed: bool,
    /// What validating the page's overrides needs (`None`: no tuning).
    tuner: Option<tune::Tuner>,
    /// Wakes the watch loop after a change of the page's overrides.
    wake: Option<Arc<dyn Fn() + Send + Sync>>,
    /// The graph file's hash when the first pending override was made.
    pending_base: Option<[u8; 32]>,
}

struct Shared {
    inner: Mutex<Inner>,
    changed: Condvar,
}

/// The preview's state, shared by the watch loop and the server's threads.
#[derive(Clone)]
pub struct Preview {
    shared: Arc<Shared>,
    /// `false`: watch mode runs without `--serve`, and what the loop tells is dropped.
    on: bool,
}

impl Preview {
    /// A preview that keeps nothing (watch mode without `--serve`).
    pub fn off(graph_file: &std::path::Path) -> Self {
        Self { on: false, ..Self::new(graph_file) }
    }

    /// An empty preview of `graph_file`.
    pub fn new(graph_file: &std::path::Path) -> Self {
        let state = State {
            version: 0,
            run: 0,
            graph: graph_file.display().to_string(),
            phase: Phase::Starting,
            error: None,
            seconds: 0.0,
            nodes: Vec::new(),
            frames: Vec::new(),
            overrides: Vec::new(),
            override_error: None,
            file_changed_while_pending: false,
        };
        let inner = Inner {
            state,
            images: HashMap::new(),
            frame_images: HashMap::new(),
            encoded: HashMap::new(),
            computed: HashMap::new(),
            closed: false,
            tuner: None,
            wake: None,
            pending_base: None,
        };
        Self { shared: Arc::new(Shared { inner: Mutex::new(inner), changed: Condvar::new() }), on: true }
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        self.shared.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn update(&self, f: impl FnOnce(&mut Inner)) {
        if !self.on {
            return;
        }
        let mut inner = self.lock();
        f(&mut inner);
        inner.state.version += 1;
        drop(inner);
        self.shared.changed.notify_all();
    }

    /// A copy of the current state.
    pub fn snapshot(&self) -> State {
        self.lock().state.clone()
    }

    /// The state once its version passes `seen`, or `None` after `timeout` (or once closed).
    pub fn wait_newer(&self, seen: u64, timeout: Duration) -> Option<State> {
        let inner = self.lock();
        let (inner, _) = self
            .shared
            .changed
            .wait_timeout_while(inner, timeout, |i| i.state.version <= seen && !i.closed)
            .unwrap_or_else(|e| e.into_inner());
        (inner.state.version > seen && !inner.closed).then(|| inner.state.clone())
    }

    /// Ends every event stream (the server is shutting down).
    pub fn close(&self) {
        self.update(|i| i.closed = true);
    }

    /// Whether [`Preview::close`] was called.
    pub fn is_closed(&self) -> bool {
        self.lock().closed
    }

    /// The current picture of `node`'s output `port`.
    pub fn image(&self, node: &str, port: &str) -> Option<Png> {
        self.lock().images.get(&(node.to_string(), port.to_string())).cloned()
    }

    /// The picture of `node`'s output `port` at `frame` of the range last drawn.
    pub fn frame_image(&self, node: &str, port: &str, frame: i64) -> Option<Png> {
        self.lock().frame_images.get(&(node.to_string(), port.to_string(), frame)).cloned()
    }

    /// Frame `frame` of a range finished with `report`: its pictures join the scrubber's.
    pub fn frame_finished(&self, report: &RunReport, engine: &Engine, frame: i64) {
        if !self.on {
            return;
        }
        let mut encoded = self.lock().encoded.clone();
        let mut pictures = Vec::new();
        for r in report.nodes.iter().filter(|r| r.frame == frame) {
            let Some(key) = r.key else { continue };
            if matches!(r.status, Status::Failed(_) | Status::Skipped(_)) {
                continue;
            }
            let Some(outputs) = engine.cached_outputs(&key) else { continue };
            for (port, value) in outputs.iter().filter(|(_, v)| is_picture(v.kind())) {
                let Some(png) = encode_once(&mut encoded, key, port, value) else { continue };
                let url = format!(
                    "/image/{}/{}?v={}&frame={frame}",
                    url_segment(&r.name),
                    url_segment(port),
                    &hex(&key)[..16]
                );
                pictures.push((r.name.clone(), port.clone(), url, png));
            }
        }
        self.update(|inner| {
            if !inner.state.frames.contains(&frame) {
                inner.state.frames.push(frame);
            }
            // The nodes the frame ran are done with it (they showed as computing while it ran).
            for n in &mut inner.state.nodes {
                if let Some(r) = report.nodes.iter().find(|r| r.frame == frame && r.name == n.name) {
                    (n.state, n.error) = state_of(&r.status);
                }
            }
            for (name, port, url, png) in pictures {
                if let Some(view) = inner
                    .state
                    .nodes
                    .iter_mut()
                    .find(|n| n.name == name)
                    .and_then(|n| n.images.iter_mut().find(|v| v.port == port))
                {
                    view.frames.retain(|f| f.frame != frame);
                    view.frames.push(FrameImageView { frame, url });
                }
                inner.frame_images.insert((name, port, frame), png);
            }
        });
    }

    /// A run is starting on `graph`, which loaded: the node list follows it.
    pub fn run_started(&self, run: u64, graph: &Graph) {
        self.update(|inner| {
            let overrides = inner.state.overrides.clone();
            let old: HashMap<String, NodeView> = inner.state.nodes.drain(..).map(|n| (n.name.clone(), n)).collect();
            inner.state.nodes = graph
                .nodes
                .iter()
                .map(|n| {
                    let previous = old.get(&n.name);
                    NodeView {
                        name: n.name.clone(),
                        stage: n.stage.name().to_string(),
                        inputs: n
                            .inputs
                            .iter()
                            .map(|inp| EdgeView {
                                port: inp.port.clone(),
                                source: graph.nodes[inp.source].name.clone(),
                                source_port: inp.source_port.clone(),
                            })
                            .collect(),
                        params: n.param_text.clone(),
                        state: NodeState::Waiting,
                        error: None,
                        seconds: previous.map_or(0.0, |p| p.seconds),
                        computed_seconds: previous.and_then(|p| p.computed_seconds),
                        warnings: Vec::new(),
                        images: previous.map(|p| p.images.clone()).unwrap_or_default(),
                        controls: tune::controls(n, &overrides),
                    }
                })
                .collect();
            let names: std::collections::HashSet<&str> = graph.nodes.iter().map(|n| n.name.as_str()).collect();
            inner.images.retain(|(node, _), _| names.contains(node.as_str()));
            inner.frame_images.clear();
            inner.state.frames.clear();
            for n in &mut inner.state.nodes {
                for v in &mut n.images {
                    v.frames.clear();
                }
            }
            inner.state.run = run;
            inner.state.phase = Phase::Running;
            inner.state.error = None;
        });
    }

    /// `node`'s stage started.
    pub fn node_started(&self, node: &str) {
        self.update(|inner| {
            if let Some(n) = inner.state.nodes.iter_mut().find(|n| n.name == node) {
                n.state = NodeState::Computing;
            }
        });
    }

    /// The run finished with `report`; pictures are read from `engine`'s cache.
    pub fn run_finished(&self, report: &RunReport, engine: &Engine) {
        if !self.on {
            return;
        }
        // Encoding happens outside the lock: the page keeps being served meanwhile.
        let mut encoded = self.lock().encoded.clone();
        let wanted: Vec<(String, Hash)> = report.nodes.iter().filter_map(|r| Some((r.name.clone(), r.key?))).collect();
        let mut pictures: HashMap<String, Vec<(ImageView, Png)>> = HashMap::new();
        for (name, key) in &wanted {
            let report_node = report.nodes.iter().find(|n| &n.name == name);
            if matches!(report_node.map(|n| &n.status), Some(Status::Failed(_) | Status::Skipped(_))) {
                continue;
            }
            let Some(outputs) = engine.cached_outputs(key) else { continue };
            let mut list = Vec::new();
            for (port, value) in outputs.iter() {
                if !is_picture(value.kind()) {
                    continue;
                }
                let Some(png) = encode_once(&mut encoded, *key, port, value) else { continue };
                let view = ImageView {
                    port: port.clone(),
                    url: format!("/image/{}/{}?v={}", url_segment(name), url_segment(port), &hex(key)[..16]),
                    width: png.width,
                    height: png.height,
                    frames: Vec::new(),
                };
                list.push((view, png));
            }
            pictures.insert(name.clone(), list);
        }
        self.update(|inner| {
            let live: std::collections::HashSet<&Hash> = wanted.iter().map(|(_, k)| k).collect();
            encoded.retain(|(k, _), _| live.contains(k));
            inner.encoded = encoded;
            for r in &report.nodes {
                if r.status == Status::Ran
                    && let Some(k) = &r.key
                {
                    inner.computed.insert(*k, r.seconds);
                }
            }
            let computed = inner.computed.clone();
            let mut images = HashMap::new();
            for n in &mut inner.state.nodes {
                let Some(r) = report.nodes.iter().find(|r| r.name == n.name) else {
                    // Not part of this run (not needed by its targets): nothing current to show.
                    n.state = NodeState::Unused;
                    n.error = None;
                    n.images.clear();
                    continue;
                };
                let (state, error) = state_of(&r.status);
                n.state = state;
                n.error = error;
                n.seconds = r.seconds;
                n.computed_seconds = r.key.as_ref().and_then(|k| computed.get(k).copied());
                n.warnings = r.warnings.clone();
                match pictures.remove(&n.name) {
                    Some(list) => {
                        n.images = list.iter().map(|(v, _)| v.clone()).collect();
                        for (v, png) in list {
                            images.insert((n.name.clone(), v.port), png);
                        }
                    }
                    // A failed node keeps showing its last picture, marked failed.
                    None if matches!(state, NodeState::Failed | NodeState::Skipped) => {
                        for v in &n.images {
                            if let Some(png) = inner.images.get(&(n.name.clone(), v.port.clone())) {
                                images.insert((n.name.clone(), v.port.clone()), png.clone());
                            }
                        }
                    }
                    None => n.images.clear(),
                }
            }
            inner.images = images;
            inner.state.seconds = report.seconds;
            inner.state.phase = if report.failed() { Phase::Failed } else { Phase::Ok };
        });
    }

    /// The graph file did not load (`error`: its located diagnostics); the last outputs stay.
    pub fn graph_invalid(&self, run: u64, error: String) {
        self.update(|inner| {
            inner.state.run = run;
            inner.state.phase = Phase::Invalid;
            inner.state.error = Some(error);
        });
    }

    /// A run could not start (an unknown target, say); the last outputs stay.
    pub fn run_refused(&self, run: u64, error: String) {
        self.update(|inner| {
            inner.state.run = run;
            inner.state.phase = Phase::Refused;
            inner.state.error = Some(error);
        });
    }
}

/// Whether the preview shows outputs of this kind: what `write_png` can draw.
fn is_picture(kind: ValueKind) -> bool {
    matches!(kind, ValueKind::Image | ValueKind::Buffers | ValueKind::Lines)
}

/// A picture as `write_png` would write it, or `None` when it cannot be drawn (an empty image).
fn encode(value: &Value) -> Option<Png> {
    let bytes = regionink_io::write_png::render_png(value, &regionink_io::WritePngParams::default()).ok()?;
    // The size from the PNG's header (IHDR: width and height, big-endian, at bytes 16 and 20).
    let be = |at: usize| Some(u32::from_be_bytes(bytes.get(at..at + 4)?.try_into().ok()?));
    let (width, height) = (be(16)?, be(20)?);
    Some(Png { bytes: Arc::new(bytes), width, height })
}

/// The picture of output `port` under cache key `key`, encoded unless `encoded` has it already.
/// How a node's status in a run shows on the page, and its message.
fn state_of(status: &Status) -> (NodeState, Option<String>) {
    match status {
        Status::Ran => (NodeState::Computed, None),
        Status::Cached => (NodeState::Cached, None),
        Status::Failed(e) => (NodeState::Failed, Some(e.clone())),
        Status::Skipped(by) => (NodeState::Skipped, Some(format!("not run: input `{by}` failed"))),
        Status::Cancelled => (NodeState::Cancelled, None),
    }
}

fn encode_once(encoded: &mut HashMap<(Hash, String), Png>, key: Hash, port: &str, value: &Value) -> Option<Png> {
    let id = (key, port.to_string());
    if let Some(png) = encoded.get(&id) {
        return Some(png.clone());
    }
    let png = encode(value)?;
    encoded.insert(id, png.clone());
    Some(png)
}

/// `text` as one URL path segment.
fn url_segment(text: &str) -> String {
    percent_encoding::utf8_percent_encode(text, percent_encoding::NON_ALPHANUMERIC).to_string()
}
