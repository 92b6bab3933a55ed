//! What a run tells the user: each node's [`Status`] and [`NodeReport`], the whole
//! [`RunReport`], as a terminal table and as the `--report` JSON.

use std::path::PathBuf;

use crate::diagnostics::Location;
use regionink_core::{FileRecord, Hash, Outputs, hex};
use serde_json::{Map, Value as Json, json};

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

impl Status {
    /// The word the report and the table use.
    pub fn word(&self) -> &'static str {
        match self {
            Status::Ran => "ran",
            Status::Cached => "cached",
            Status::Failed(_) => "failed",
            Status::Skipped(_) => "skipped",
            Status::Cancelled => "cancelled",
        }
    }
}

/// One node's line in the report.
#[derive(Clone, Debug)]
pub struct NodeReport {
    /// Node name.
    pub name: String,
    /// The frame it was evaluated for.
    pub frame: i64,
    /// Stage name.
    pub stage: String,
    /// The node's cache key, when known.
    pub key: Option<Hash>,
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
    /// Where in the graph its failure points (the parameter the stage blamed), when it failed
    /// and the stage named one.
    pub location: Option<Location>,
    /// The files it wrote (a sink), when it ran or was cached, with their content hashes.
    pub writes: Vec<FileRecord>,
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
    /// during the run no longer matches ([`super::Engine::changed_reads`]).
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

    /// The frames its nodes were evaluated for, in order, each once.
    pub fn frames(&self) -> Vec<i64> {
        let mut frames: Vec<i64> = self.nodes.iter().map(|n| n.frame).collect();
        frames.sort_unstable();
        frames.dedup();
        frames
    }

    /// The runs of a frame range as one report: their nodes in frame order, the seconds of
    /// them all, the files any of them read.
    pub fn merge(runs: Vec<RunReport>) -> RunReport {
        let mut all = RunReport::default();
        for run in runs {
            all.nodes.extend(run.nodes);
            all.seconds += run.seconds;
            all.watched.extend(run.watched);
            all.reads.extend(run.reads);
            all.cache_warnings.extend(run.cache_warnings);
        }
        all.watched.sort();
        all.watched.dedup();
        all.reads.sort_by(|a, b| a.path.cmp(&b.path));
        all.reads.dedup();
        all
    }

    /// The `--report` JSON: `{"nodes": [{name, frame, stage, key, cached, seconds, summary, ...}]}`.
    pub fn to_json(&self) -> Json {
        let nodes: Vec<Json> = self
            .nodes
            .iter()
            .map(|n| {
                let error = match &n.status {
                    Status::Failed(e) => Some(e.clone()),
                    Status::Skipped(by) => Some(format!("input `{by}` failed")),
                    _ => None,
                };
                let mut o = json!({
                    "name": n.name,
                    "frame": n.frame,
                    "stage": n.stage,
                    "key": n.key.as_ref().map(hex),
                    "cached": n.cached,
                    "seconds": (n.seconds * 1e6).round() / 1e6,
                    "summary": n.summary,
                    "status": n.status.word(),
                    "warnings": n.warnings,
                });
                if let Some(e) = error {
                    o["error"] = json!(e);
                }
                if !n.writes.is_empty() {
                    let writes: Vec<Json> = n
                        .writes
                        .iter()
                        .map(|w| json!({ "path": w.path.display().to_string(), "hash": hex(&w.hash) }))
                        .collect();
                    o["writes"] = json!(writes);
                }
                o
            })
            .collect();
        json!({ "frames": self.frames(), "nodes": nodes, "seconds": (self.seconds * 1e6).round() / 1e6 })
    }

    /// A compact table for the terminal: one line per node, or for a frame range one line per
    /// node with how many frames it ran in and its seconds over them all.
    pub fn table(&self) -> String {
        let frames = self.frames();
        if frames.len() > 1 {
            return self.frames_table(frames.len());
        }
        let w_name = self.nodes.iter().map(|n| n.name.len()).max().unwrap_or(4).max(4);
        let w_stage = self.nodes.iter().map(|n| n.stage.len()).max().unwrap_or(5).max(5);
        let mut out = format!("{:w_name$}  {:w_stage$}  {:>9}  {:>8}  summary\n", "node", "stage", "status", "seconds");
        for n in &self.nodes {
            let status = if matches!(n.status, Status::Failed(_)) { "FAILED" } else { n.status.word() };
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

impl RunReport {
    fn frames_table(&self, frames: usize) -> String {
        let mut order: Vec<(&str, &str)> = Vec::new();
        for n in &self.nodes {
            if !order.contains(&(n.name.as_str(), n.stage.as_str())) {
                order.push((n.name.as_str(), n.stage.as_str()));
            }
        }
        let w_name = order.iter().map(|(n, _)| n.len()).max().unwrap_or(4).max(4);
        let w_stage = order.iter().map(|(_, s)| s.len()).max().unwrap_or(5).max(5);
        let mut out = format!(
            "{:w_name$}  {:w_stage$}  {:>6}  {:>6}  {:>6}  {:>8}\n",
            "node", "stage", "ran", "cached", "failed", "seconds"
        );
        for (name, stage) in &order {
            let of: Vec<&NodeReport> = self.nodes.iter().filter(|n| n.name == *name).collect();
            let count = |f: &dyn Fn(&Status) -> bool| of.iter().filter(|n| f(&n.status)).count();
            let ran = count(&|s| *s == Status::Ran);
            let cached = count(&|s| *s == Status::Cached);
            let failed = count(&|s| matches!(s, Status::Failed(_) | Status::Skipped(_) | Status::Cancelled));
            let seconds: f64 = of.iter().map(|n| n.seconds).sum();
            out.push_str(&format!(
                "{name:w_name$}  {stage:w_stage$}  {ran:>6}  {cached:>6}  {failed:>6}  {seconds:>8.3}\n"
            ));
        }
        let ran = self.recomputed().len();
        out.push_str(&format!("{frames} frames, {} node runs, {ran} ran, {:.3} s", self.nodes.len(), self.seconds));
        out
    }
}

/// The counts a node's outputs expose (a port's counts prefixed by its name when two ports
/// share one), and how many files it wrote.
pub fn summarize(outputs: &Outputs, writes: &[FileRecord]) -> Map<String, Json> {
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
