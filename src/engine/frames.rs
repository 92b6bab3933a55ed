//! A frame range: one run per frame on the same caches, the keyframes a node reads to stay
//! coherent across frames, and the sinks that gather every frame into one file
//! (`write_animation`).
//!
//! A node that reads keyframes ([`regionink_core::Stage::keyframes`]) is first evaluated at each
//! of them (a run of that frame's graph targeting it), and its inputs and outputs there go to its
//! run at this frame. Keyframes are frames of the shot, whatever range this process draws: a
//! keyframe outside the range is computed (or found in the cache) all the same, so the bytes of
//! a frame do not depend on how a shot was split.
//!
//! A node whose key is the same at every frame (nothing it reads depends on the frame) runs at
//! the first and is cached at the others. A gathering sink ([`regionink_core::Stage::gathers_frames`])
//! is not run per frame: its inputs' nodes are, and after each frame the stage keeps what it needs
//! of them (`gather_frame`); after the last frame it writes its file once (`write_gathered`).

use std::collections::HashMap;
use std::panic::AssertUnwindSafe;
use std::sync::Arc;
use std::time::Instant;

use regionink_core::{Context, Hash, Inputs, Keyframe};
use serde_json::json;

use super::{Engine, EvalError, KeyframeResults, NodeReport, RunOptions, RunReport, Status, store, target_indices};
use crate::graph::{Graph, Sequence};

/// Keyframe results already fetched in this sequence run, by node and frame, and the keyframes
/// being evaluated (a chain that leads back to one of them is a cycle).
#[derive(Default)]
struct KeyframeMemo {
    done: HashMap<(usize, i64), Arc<Keyframe>>,
    visiting: Vec<(usize, i64)>,
    /// Per keyframe run, its frame and the cache keys of what it computed: held in memory until
    /// the range has passed that frame (its nodes are the frame's own when the range reaches it).
    pinned: Vec<(i64, Vec<Hash>)>,
}

/// A gathering sink and what it has kept so far.
struct Gathering {
    node: usize,
    frames: Vec<Vec<u8>>,
    seconds: f64,
    failure: Option<String>,
}

impl Engine {
    /// Evaluates the targets at every frame of `sequence`, in order. Stops after a frame in which
    /// a node failed, when the run is cancelled, or when `go_on` (asked after each frame with its
    /// report and the engine, whose cache holds its outputs) says no; gathering sinks then write what they gathered only when every frame ran.
    /// Returns the frames' reports merged (the gathering sinks' entries at the first frame).
    pub fn run_frames(
        &mut self,
        sequence: &Sequence,
        options: &RunOptions,
        mut go_on: impl FnMut(&RunReport, &Engine) -> bool,
    ) -> Result<RunReport, EvalError> {
        let Some(first) = sequence.graphs.first() else { return Ok(RunReport::default()) };
        let targets = target_indices(first, options)?;
        let mut gathering: Vec<Gathering> = targets
            .iter()
            .filter(|&&i| first.nodes[i].stage.gathers_frames(&first.nodes[i].params))
            .map(|&node| Gathering { node, frames: Vec::new(), seconds: 0.0, failure: None })
            .collect();
        let per_frame = RunOptions { targets: per_frame_targets(first, &targets, &gathering), ..options.clone() };
        let bar = options.progress.frames(sequence.graphs.len());
        let mut runs = Vec::with_capacity(sequence.graphs.len());
        // What one frame made and the next does not use is left to the disk cache: memory holds
        // the shot's common nodes and the last frame, not every frame.
        if sequence.graphs.len() > 1 {
            self.store.set_keep_generations(1);
        }
        let mut complete = true;
        let mut memo = KeyframeMemo::default();
        // What the frame before made stays in memory while this frame fetches its keyframes: the
        // frame before is often one of them (frame 1 reads frame 0), and one keyframe's run must
        // not age the results another node reads there out of memory.
        let mut last_frame: Vec<Hash> = Vec::new();
        for graph in &sequence.graphs {
            bar.start(graph.frame.frame);
            let held = self.store.pin_new(&last_frame);
            let report = self.run_frame_with(sequence, graph, &per_frame, &mut memo);
            self.store.unpin(&held);
            let report = match report {
                Ok(r) => r,
                Err(e) => {
                    self.unpin_all(&mut memo);
                    self.store.set_keep_generations(store::Store::default_keep_generations());
                    return Err(e);
                }
            };
            bar.done();
            last_frame = report.nodes.iter().filter(|e| e.frame == graph.frame.frame).filter_map(|e| e.key).collect();
            let mut stop = report.failed() || report.cancelled() || !go_on(&report, self);
            if !stop {
                for g in &mut gathering {
                    self.gather(graph, &report, g, options);
                    stop |= g.failure.is_some();
                }
            }
            runs.push(report);
            if stop || options.cancel.load(std::sync::atomic::Ordering::SeqCst) {
                complete = runs.len() == sequence.graphs.len() && !stop;
                break;
            }
        }
        self.unpin_all(&mut memo);
        self.store.set_keep_generations(store::Store::default_keep_generations());
        let mut report = RunReport::merge(runs);
        for g in &mut gathering {
            report.nodes.push(self.write_gathered(first, g, complete, options));
        }
        Ok(report)
    }

    /// Evaluates the targets of one frame's graph of `sequence` (`graph`), after the keyframes its
    /// nodes read. The report holds the keyframes' node runs too, at their frames.
    pub fn run_frame(
        &mut self,
        sequence: &Sequence,
        graph: &Graph,
        options: &RunOptions,
    ) -> Result<RunReport, EvalError> {
        let mut memo = KeyframeMemo::default();
        let report = self.run_frame_with(sequence, graph, options, &mut memo);
        self.unpin_all(&mut memo);
        report
    }

    /// Lets every keyframe result `memo` held age again (the range is over).
    fn unpin_all(&mut self, memo: &mut KeyframeMemo) {
        for (_, keys) in memo.pinned.drain(..) {
            self.store.unpin(&keys);
        }
    }

    fn run_frame_with(
        &mut self,
        sequence: &Sequence,
        graph: &Graph,
        options: &RunOptions,
        memo: &mut KeyframeMemo,
    ) -> Result<RunReport, EvalError> {
        let targets = target_indices(graph, options)?;
        let needed = graph.ancestors(&targets);
        let mut nested = Vec::new();
        let mut keyframes = KeyframeResults::new();
        for (i, frames) in super::keyframe_readers(graph, &needed) {
            // Frames run in order: a keyframe before the first this frame reads is not read again.
            if memo.visiting.is_empty() {
                memo.done.retain(|&(n, f), _| n != i || f >= frames[0]);
            }
            let got: Result<Vec<_>, String> =
                frames.iter().map(|&f| self.keyframe(sequence, i, f, options, memo, &mut nested)).collect();
            keyframes.insert(i, got);
        }
        let mut report = self.run_with_keyframes(graph, options, &targets, &needed, &keyframes);
        if memo.visiting.is_empty() {
            let frame = graph.frame.frame;
            let (passed, ahead): (Vec<_>, Vec<_>) = memo.pinned.drain(..).partition(|(f, _)| *f <= frame);
            memo.pinned = ahead;
            for (_, keys) in passed {
                self.store.unpin(&keys);
            }
        }
        for run in nested {
            // The keyframes ran before this frame's own nodes: their time is this frame's too.
            report.seconds += run.seconds;
            report.nodes.extend(run.nodes.into_iter().filter(|n| !n.cached));
            report.reads.extend(run.reads);
            report.watched.extend(run.watched);
        }
        Ok(report)
    }

    /// Node `node`'s inputs and outputs at keyframe `frame`, evaluated there (or found cached).
    fn keyframe(
        &mut self,
        sequence: &Sequence,
        node: usize,
        frame: i64,
        options: &RunOptions,
        memo: &mut KeyframeMemo,
        nested: &mut Vec<RunReport>,
    ) -> Result<Arc<Keyframe>, String> {
        if let Some(k) = memo.done.get(&(node, frame)) {
            return Ok(k.clone());
        }
        let graph = sequence.graph_at(frame).ok_or_else(|| format!("keyframe {frame} is not in the sequence"))?;
        let n = &graph.nodes[node];
        if memo.visiting.contains(&(node, frame)) {
            return Err(format!("the keyframes of node `{}` lead back to frame {frame}", n.name));
        }
        // The node and what it reads, so that their values are at hand afterwards.
        let mut targets = vec![n.name.clone()];
        for inp in &n.inputs {
            let source = &graph.nodes[inp.source].name;
            if !targets.contains(source) {
                targets.push(source.clone());
            }
        }
        let run_options = RunOptions { targets, ..options.clone() };
        memo.visiting.push((node, frame));
        let report = self.run_frame_with(sequence, graph, &run_options, memo);
        memo.visiting.pop();
        let report = report.map_err(|e| e.to_string())?;
        // The report also lists the keyframes that keyframe read, at their own frames.
        let entry = |name: &str| report.nodes.iter().find(|e| e.name == name && e.frame == frame);
        let key_of = |name: &str| entry(name).and_then(|e| e.key);
        if let Some(e) = entry(&n.name) {
            match &e.status {
                Status::Ran | Status::Cached => {}
                Status::Failed(why) => return Err(format!("at its keyframe {frame}: {why}")),
                Status::Skipped(source) => {
                    return Err(format!("at its keyframe {frame}: skipped, because `{source}` failed"));
                }
                Status::Cancelled => return Err(format!("cancelled at its keyframe {frame}")),
            }
        }
        let values_of = |name: &str| {
            key_of(name)
                .and_then(|k| self.cached_outputs(&k))
                .ok_or_else(|| format!("the results of `{name}` at keyframe {frame} are gone"))
        };
        let key = key_of(&n.name).ok_or_else(|| format!("`{}` at keyframe {frame} has no key", n.name))?;
        let outputs = (*values_of(&n.name)?).clone();
        let mut inputs = Inputs::new();
        for inp in &n.inputs {
            let source = values_of(&graph.nodes[inp.source].name)?;
            if let Some(v) = source.get(&inp.source_port) {
                inputs.insert(inp.port.clone(), v.clone());
            }
        }
        let computed: Vec<Hash> = report.nodes.iter().filter_map(|e| e.key).collect();
        self.store.pin(&computed);
        memo.pinned.push((frame, computed));
        nested.push(report);
        let k = Arc::new(Keyframe { frame, inputs, outputs, key });
        memo.done.insert((node, frame), k.clone());
        Ok(k)
    }

    /// Keeps what gathering sink `g` needs of this frame's outputs.
    fn gather(&self, graph: &Graph, report: &RunReport, g: &mut Gathering, options: &RunOptions) {
        let node = &graph.nodes[g.node];
        let mut inputs = Inputs::new();
        for inp in &node.inputs {
            let source = &graph.nodes[inp.source].name;
            let value = report
                .nodes
                .iter()
                .find(|n| &n.name == source)
                .and_then(|n| n.key)
                .and_then(|key| self.cached_outputs(&key))
                .and_then(|outputs| outputs.get(&inp.source_port).cloned());
            match value {
                Some(v) => {
                    inputs.insert(inp.port.clone(), v);
                }
                None => {
                    g.failure = Some(format!("the output of `{source}` at frame {} is gone", graph.frame.frame));
                    return;
                }
            }
        }
        let ctx = context(graph, g.node, options);
        let started = Instant::now();
        let kept = std::panic::catch_unwind(AssertUnwindSafe(|| node.stage.gather_frame(&ctx, &inputs, &node.params)));
        g.seconds += started.elapsed().as_secs_f64();
        match kept {
            Ok(Ok(bytes)) => g.frames.push(bytes),
            Ok(Err(e)) => g.failure = Some(format!("at frame {}: {}", graph.frame.frame, e.message)),
            Err(_) => g.failure = Some(format!("stage `{}` panicked (this is a bug in the stage)", node.stage.name())),
        }
    }

    /// Writes what gathering sink `g` kept, when every frame ran; its report entry.
    fn write_gathered(&self, first: &Graph, g: &mut Gathering, complete: bool, options: &RunOptions) -> NodeReport {
        let node = &first.nodes[g.node];
        let mut entry = NodeReport {
            name: node.name.clone(),
            frame: first.frame.frame,
            stage: node.stage.name().to_string(),
            key: None,
            cached: false,
            seconds: g.seconds,
            summary: serde_json::Map::new(),
            status: Status::Ran,
            warnings: Vec::new(),
            location: None,
            writes: Vec::new(),
        };
        if let Some(why) = g.failure.take() {
            entry.status = Status::Failed(why);
            return entry;
        }
        if !complete {
            entry.status = if options.cancel.load(std::sync::atomic::Ordering::SeqCst) {
                Status::Cancelled
            } else {
                Status::Skipped("a frame".into())
            };
            return entry;
        }
        let ctx = context(first, g.node, options);
        let started = Instant::now();
        let written =
            std::panic::catch_unwind(AssertUnwindSafe(|| node.stage.write_gathered(&ctx, &g.frames, &node.params)));
        entry.seconds += started.elapsed().as_secs_f64();
        let records = ctx.records();
        entry.warnings = records.warnings;
        match written {
            Ok(Ok(())) => {
                entry.summary.insert("frames".into(), json!(g.frames.len()));
                entry.summary.insert("files".into(), json!(records.writes.len()));
                entry.writes = records.writes;
            }
            Ok(Err(e)) => entry.status = Status::Failed(e.message),
            Err(_) => {
                entry.status =
                    Status::Failed(format!("stage `{}` panicked (this is a bug in the stage)", node.stage.name()))
            }
        }
        entry
    }
}

/// The nodes each frame's run evaluates: the targets, with each gathering sink replaced by the
/// nodes it reads.
fn per_frame_targets(graph: &Graph, targets: &[usize], gathering: &[Gathering]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for &i in targets {
        let node = &graph.nodes[i];
        let names: Vec<&str> = if gathering.iter().any(|g| g.node == i) {
            node.inputs.iter().map(|inp| graph.nodes[inp.source].name.as_str()).collect()
        } else {
            vec![node.name.as_str()]
        };
        for name in names {
            if !out.iter().any(|n| n == name) {
                out.push(name.to_string());
            }
        }
    }
    out
}

/// A gathering sink's context at `graph`'s frame.
fn context(graph: &Graph, node: usize, options: &RunOptions) -> Context {
    let n = &graph.nodes[node];
    Context::new(&n.name, &graph.base_dir, options.progress.start(&n.name, n.stage.name()), options.cancel.clone())
        .with_write_scope(n.write_scope.clone())
        .with_frame(graph.frame)
}
