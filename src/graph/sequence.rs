//! A graph over a frame range: one validated [`Graph`] per frame, from one reading of the file.
//!
//! Every frame is checked before anything runs, so a value that goes bad at frame 200 stops the
//! shot before frame 0 is drawn. A node whose output changes with the frame and writes a file
//! must name a different file at each frame (`{frame}` in its path): otherwise each frame would
//! overwrite the last and the shot would end as one picture.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use regionink_core::Registry;

use super::file::{self, RawGraph};
use super::frames::{self, FrameRange};
use super::model::{Graph, Override};
use super::validate::{graph_at, read_graph_file};
use crate::diagnostics::{Diagnostic, Diagnostics};
use crate::trust::Permissions;

/// A graph at each frame of a range, in order.
pub struct Sequence {
    /// The frames.
    pub range: FrameRange,
    /// One graph per frame, `graphs[k]` at frame `range.start + k`.
    pub graphs: Vec<Graph>,
    /// The graph at each keyframe outside the range that a node inside it reads
    /// ([`regionink_core::Stage::keyframes`]), validated with the others.
    pub keyframe_graphs: BTreeMap<i64, Graph>,
}

impl Sequence {
    /// The graph at `frame`: one of the range's, or a keyframe's outside it.
    pub fn graph_at(&self, frame: i64) -> Option<&Graph> {
        let offset = frame.checked_sub(self.range.start)?;
        usize::try_from(offset).ok().and_then(|k| self.graphs.get(k)).or_else(|| self.keyframe_graphs.get(&frame))
    }
}

/// Reads the graph file once and validates it at every frame of `range` (else the file's own
/// `frames`, else frame 0).
pub fn load_sequence(
    path: &Path,
    registry: &Registry,
    overrides: &[Override],
    permissions: &Permissions,
    range: Option<FrameRange>,
) -> Result<Sequence, Diagnostics> {
    load_job(path, registry, overrides, permissions, range, None)
}

/// [`load_sequence`] for one job of a batch: `{job}` in the file's strings becomes `job` (with
/// none, a `{job}` is an error). The overrides' own `{job}` are the caller's to fill.
pub fn load_job(
    path: &Path,
    registry: &Registry,
    overrides: &[Override],
    permissions: &Permissions,
    range: Option<FrameRange>,
    job: Option<&str>,
) -> Result<Sequence, Diagnostics> {
    let (source, base_dir) = read_graph_file(path)?;
    let (mut raw, mut problems) = file::parse(source).map_err(Diagnostics)?;
    let mut overrides = overrides.to_vec();
    super::groups::expand(&mut raw, &registry.names(), &mut overrides, &mut problems);
    let overrides = overrides.as_slice();
    fill_job(&mut raw, job, &mut problems);
    let range = range
        .or_else(|| raw.frames.as_ref().and_then(|f| FrameRange::parse(&f.value).ok()))
        .unwrap_or(FrameRange::single(0));
    let first = graph_at(&raw, problems, &base_dir, registry, overrides, permissions, range.start)?;
    let mut graphs = Vec::with_capacity(range.len());
    let same_at_every_frame = !mentions_frames(&raw, overrides);
    if same_at_every_frame {
        // Every frame is the same graph: only the frame it is drawn for differs.
        for frame in range.frames() {
            let mut g = first.clone();
            g.frame.frame = frame;
            graphs.push(g);
        }
    } else {
        graphs.push(first);
        for frame in range.frames().skip(1) {
            graphs.push(graph_at(&raw, Vec::new(), &base_dir, registry, overrides, permissions, frame)?);
        }
    }
    check_files_per_frame(&graphs)?;
    let mut keyframe_graphs = BTreeMap::new();
    for frame in keyframes_outside(&graphs, range) {
        let graph = if same_at_every_frame {
            let mut g = graphs[0].clone();
            g.frame.frame = frame;
            g
        } else {
            graph_at(&raw, Vec::new(), &base_dir, registry, overrides, permissions, frame)?
        };
        keyframe_graphs.insert(frame, graph);
    }
    Ok(Sequence { range, graphs, keyframe_graphs })
}

/// The keyframes the range's nodes read that lie outside it, and the keyframes those read, and
/// so on (a keyframe's parameters are the first frame's: only which frames it reads is asked).
fn keyframes_outside(graphs: &[Graph], range: FrameRange) -> std::collections::BTreeSet<i64> {
    let mut found = std::collections::BTreeSet::new();
    let mut todo: Vec<(usize, i64)> = Vec::new();
    for g in graphs {
        for (i, n) in g.nodes.iter().enumerate() {
            todo.extend(n.stage.keyframes(&n.params, g.frame.frame).into_iter().map(|f| (i, f)));
        }
    }
    let Some(first) = graphs.first() else { return found };
    while let Some((i, frame)) = todo.pop() {
        if range.contains(frame) || !found.insert(frame) {
            continue;
        }
        let n = &first.nodes[i];
        todo.extend(n.stage.keyframes(&n.params, frame).into_iter().map(|f| (i, f)));
    }
    found
}

/// `{job}` filled in for `job` in every parameter the file gives; with no job, each is a problem.
fn fill_job(raw: &mut RawGraph, job: Option<&str>, problems: &mut Vec<Diagnostic>) {
    let mut found = Vec::new();
    for node in &mut raw.nodes {
        for p in &mut node.params {
            match frames::fill_job(&p.text, job) {
                Ok(text) => p.text = text,
                Err(at) => found.push((node.name.value.clone(), p.name.clone(), p.origin.clone(), at)),
            }
        }
    }
    for (node, param, origin, at) in found {
        let location = match origin {
            file::ParamOrigin::File(offset) => Some(raw.locate(offset + at, frames::JOB_PATTERN.len())),
            _ => None,
        };
        problems.push(
            Diagnostic::new(format!("node `{node}`: parameter `{param}` holds `{{job}}`, and this run has no job"))
                .at(location)
                .help("`regionink batch JOBS.ron` fills it in with each job's name; to run one job by hand, give `--job NAME`"),
        );
    }
}

fn mentions_frames(raw: &RawGraph, overrides: &[Override]) -> bool {
    raw.nodes.iter().flat_map(|n| &n.params).any(|p| frames::mentions_frames(&p.text))
        || overrides.iter().any(|o| frames::mentions_frames(&o.value))
}

/// A node whose output varies with the frame writes a different file at each frame.
fn check_files_per_frame(graphs: &[Graph]) -> Result<(), Diagnostics> {
    let Some(first) = graphs.first() else { return Ok(()) };
    if graphs.len() < 2 {
        return Ok(());
    }
    let varies: Vec<Vec<bool>> = graphs.iter().map(Graph::varies_with_frame).collect();
    let mut problems = Vec::new();
    for (i, node) in first.nodes.iter().enumerate() {
        // A gathering sink (`write_animation`) writes one file for the whole range by design.
        if !varies.iter().any(|v| v[i]) || node.stage.gathers_frames(&node.params) {
            continue;
        }
        for (w, written) in node.effects.writes.iter().enumerate() {
            let mut seen: BTreeMap<PathBuf, i64> = BTreeMap::new();
            for g in graphs {
                let Some(file) = g.nodes[i].effects.writes.get(w) else { continue };
                let path = g.base_dir.join(&file.path);
                if let Some(&earlier) = seen.get(&path) {
                    problems.push(
                        Diagnostic::new(format!(
                            "node `{}` writes `{}` at frame {earlier} and again at frame {}, and what it writes \
                             changes with the frame: each frame would overwrite the last",
                            node.name, file.path, g.frame.frame
                        ))
                        .at(node.param_locations.get(written.param).cloned())
                        .help(format!(
                            "put the frame in its `{}`: `{{frame}}` or `{{frame:04}}` (e.g. \"out/frame_{{frame:04}}.png\")",
                            written.param
                        )),
                    );
                    break;
                }
                seen.insert(path, g.frame.frame);
            }
        }
    }
    if problems.is_empty() { Ok(()) } else { Err(Diagnostics(problems)) }
}
