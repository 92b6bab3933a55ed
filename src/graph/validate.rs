//! Validation: a [`RawGraph`] checked against a [`Registry`] becomes a [`Graph`].
//!
//! Every check runs before any work starts and every problem is reported at once: unknown
//! stages (with the nearest name), unknown, missing, ill-typed or out-of-range parameters (with
//! the stage's parameters and defaults), inputs naming a missing node or port, port kind
//! mismatches, duplicate node names and cycles (found with petgraph, naming the nodes on them),
//! and what the user has not allowed ([`crate::trust`]): a node that runs a program, a file
//! written outside the graph's folder by a path from the file.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::sync::Arc;

use petgraph::graph::{DiGraph, NodeIndex};
use regionink_core::stage::ParsedParams;
use regionink_core::{DynStage, Effects, PortSpec, Registry, WriteScope};

use super::file::{self, RawGraph, RawNode};
use super::frames::{DEFAULT_FPS, FrameRange, FrameTime};
use super::model::{Graph, Node, NodeInput, Override};
use super::node_check::check_node;
use crate::diagnostics::{Diagnostic, Diagnostics, Location, SourceFile, nearest};
use crate::trust::Permissions;

/// Reads, parses and validates a graph file, applying `overrides`; `permissions` says what the
/// user allowed it beyond drawing inside its folder.
pub fn load(
    path: &Path,
    registry: &Registry,
    overrides: &[Override],
    permissions: &Permissions,
) -> Result<Graph, Diagnostics> {
    let (source, base_dir) = read_graph_file(path)?;
    load_text(source, &base_dir, registry, overrides, permissions)
}

/// A graph file's text and the folder its relative paths resolve against.
pub(super) fn read_graph_file(path: &Path) -> Result<(SourceFile, std::path::PathBuf), Diagnostics> {
    let source = SourceFile::read(path).map_err(|e| {
        let what = if path.is_dir() { "is a directory, expected a graph file".to_string() } else { e.to_string() };
        Diagnostics(vec![Diagnostic::new(format!("cannot read graph {}: {what}", path.display()))])
    })?;
    let base_dir =
        path.parent().map(|p| if p.as_os_str().is_empty() { Path::new(".") } else { p }).unwrap_or(Path::new("."));
    let base_dir = std::path::absolute(base_dir).unwrap_or_else(|_| base_dir.to_path_buf());
    Ok((source, base_dir))
}

/// Parses and validates graph text whose relative paths resolve against `base_dir`, at the
/// first frame of its range (frame 0 when it gives none).
pub fn load_text(
    source: SourceFile,
    base_dir: &Path,
    registry: &Registry,
    overrides: &[Override],
    permissions: &Permissions,
) -> Result<Graph, Diagnostics> {
    let (mut raw, mut problems) = file::parse(source).map_err(Diagnostics)?;
    let mut overrides = overrides.to_vec();
    super::groups::expand(&mut raw, &registry.names(), &mut overrides, &mut problems);
    let overrides = overrides.as_slice();
    let frame = raw.frames.as_ref().and_then(|f| FrameRange::parse(&f.value).ok()).map_or(0, |r| r.start);
    graph_at(&raw, problems, base_dir, registry, overrides, permissions, frame)
}

/// The graph of a parsed file at `frame`: `problems` are what parsing found (no graph when there
/// are any).
pub(super) fn graph_at(
    raw: &RawGraph,
    mut problems: Vec<Diagnostic>,
    base_dir: &Path,
    registry: &Registry,
    overrides: &[Override],
    permissions: &Permissions,
    frame: i64,
) -> Result<Graph, Diagnostics> {
    let at = FrameTime::new(frame, raw.fps.as_ref().map_or(DEFAULT_FPS, |f| f.value));
    match validate(raw, base_dir, registry, overrides, permissions, at) {
        Ok(nodes) if problems.is_empty() => {
            let exec_allowed =
                if nodes.iter().any(|n| n.effects.runs.is_some()) { permissions.exec_allowed(base_dir) } else { None };
            Ok(Graph {
                path: raw.source.path.clone(),
                base_dir: base_dir.to_path_buf(),
                nodes,
                exec_allowed,
                group_files: raw.loaded.clone(),
                frame: at,
                frames: raw.frames.as_ref().and_then(|f| FrameRange::parse(&f.value).ok()),
            })
        }
        Ok(_) => Err(Diagnostics(problems)),
        Err(Diagnostics(more)) => {
            problems.extend(more);
            Err(Diagnostics(problems))
        }
    }
}

/// A node's stage and ports, enough to check its connections.
struct PortView {
    stage: Arc<dyn DynStage>,
    input_ports: Vec<PortSpec>,
    output_ports: Vec<PortSpec>,
}

pub(super) struct Checked {
    pub(super) name: String,
    pub(super) stage: Arc<dyn DynStage>,
    pub(super) params: ParsedParams,
    pub(super) param_text: BTreeMap<String, String>,
    pub(super) param_locations: BTreeMap<String, Location>,
    pub(super) input_ports: Vec<PortSpec>,
    pub(super) output_ports: Vec<PortSpec>,
    pub(super) effects: Effects,
    pub(super) write_scope: WriteScope,
    pub(super) depends_on_frame: bool,
}

/// What a node is checked against besides its stage.
pub(super) struct Checks<'a> {
    pub(super) registry: &'a Registry,
    pub(super) overrides: &'a [Override],
    pub(super) base_dir: &'a Path,
    pub(super) permissions: &'a Permissions,
    pub(super) frame: FrameTime,
}

/// Checks a parsed graph at frame `frame` (its parameters' expressions and `{frame}` patterns
/// filled in for it); returns its nodes in topological order.
pub fn validate(
    raw: &RawGraph,
    base_dir: &Path,
    registry: &Registry,
    overrides: &[Override],
    permissions: &Permissions,
    frame: FrameTime,
) -> Result<Vec<Node>, Diagnostics> {
    let checks = Checks { registry, overrides, base_dir, permissions, frame };
    let mut problems = Vec::new();
    let index = check_names(raw, &mut problems);
    check_overrides(raw, overrides, &mut problems);
    let checked: Vec<Option<Checked>> =
        raw.nodes.iter().map(|node| check_node(raw, node, &checks, &mut problems)).collect();
    // Connections, checked for every node whose stage is known: a node whose parameters are
    // wrong is checked with the ports of its default parameters, so its wiring problems show
    // now rather than after the parameters are fixed.
    let views = port_views(raw, &checked, registry);
    let inputs: Vec<Vec<NodeInput>> = raw
        .nodes
        .iter()
        .zip(&views)
        .map(|(node, view)| {
            view.as_ref().map_or_else(Vec::new, |v| connect(raw, node, v, &views, &index, &mut problems))
        })
        .collect();
    check_cycles(raw, &inputs, &mut problems);
    // A node without a stage (its declaration could not be read: `file::parse` reported why)
    // was not checked, so there is no graph even when nothing else is wrong.
    if problems.is_empty() {
        for (node, _) in raw.nodes.iter().zip(&checked).filter(|(_, c)| c.is_none()) {
            problems.push(
                Diagnostic::new(format!("node `{}` was not checked: it has no usable `stage`", node.name.value))
                    .at(Some(raw.locate(node.name.offset, node.name.len))),
            );
        }
    }
    if !problems.is_empty() {
        return Err(Diagnostics(problems));
    }
    Ok(in_topological_order(checked, &inputs))
}

/// Node names: allowed characters, no two alike. Returns each name's first node.
fn check_names<'r>(raw: &'r RawGraph, problems: &mut Vec<Diagnostic>) -> HashMap<&'r str, usize> {
    let mut first_seen: HashMap<&str, usize> = HashMap::new();
    for (i, node) in raw.nodes.iter().enumerate() {
        let name = node.name.value.as_str();
        let reserved = node.group.is_none() && name.contains('/');
        if name.is_empty() || name.contains(['.', '"']) || name.chars().any(char::is_whitespace) || reserved {
            problems.push(
                Diagnostic::new(format!("node name `{name}` is not allowed"))
                    .at(Some(raw.locate(node.name.offset, node.name.len)))
                    .help(
                        "use letters, digits, `_` and `-` (a `.` separates node and port in inputs, a `/` a group's \
                         node from its nodes)",
                    ),
            );
        }
        if let Some(&j) = first_seen.get(name) {
            let first = raw.locate(raw.nodes[j].name.offset, 1);
            let line = if let Location::File { line, .. } = first { line } else { 0 };
            problems.push(
                Diagnostic::new(format!("duplicate node name `{name}`"))
                    .at(Some(raw.locate(node.name.offset, node.name.len)))
                    .note(format!("first defined on line {line}")),
            );
        } else {
            first_seen.insert(name, i);
        }
    }

    first_seen
}

/// `--set` arguments naming a node that does not exist.
fn check_overrides(raw: &RawGraph, overrides: &[Override], problems: &mut Vec<Diagnostic>) {
    // Overrides naming a node that does not exist.
    for o in overrides {
        if !raw.nodes.iter().any(|n| n.name.value == o.node) {
            let mut d = Diagnostic::new(format!("`{}`: there is no node `{}`", o.arg, o.node))
                .at(Some(Location::CommandLine(o.arg.clone())));
            if let Some(near) = nearest(&o.node, raw.nodes.iter().map(|n| n.name.value.as_str())) {
                d = d.help(format!("did you mean `{near}`?"));
            }
            problems.push(d);
        }
    }
}

/// Each node's stage and ports: its own when its parameters passed, its stage's defaults'
/// otherwise; none without a known stage.
fn port_views(raw: &RawGraph, checked: &[Option<Checked>], registry: &Registry) -> Vec<Option<PortView>> {
    raw.nodes
        .iter()
        .zip(checked)
        .map(|(node, c)| match c {
            Some(c) => Some(PortView {
                stage: c.stage.clone(),
                input_ports: c.input_ports.clone(),
                output_ports: c.output_ports.clone(),
            }),
            None => {
                let stage = registry.get(&node.stage.as_ref()?.value)?.clone();
                let defaults = stage.parse_params("()").ok()?;
                Some(PortView { input_ports: stage.inputs(&defaults), output_ports: stage.outputs(&defaults), stage })
            }
        })
        .collect()
}

/// A node's connections, each checked: its port exists and is connected once, the source node
/// and port exist, the kinds fit; every required input is connected. Sorted by port.
fn connect(
    raw: &RawGraph,
    node: &RawNode,
    c: &PortView,
    views: &[Option<PortView>],
    index: &HashMap<&str, usize>,
    problems: &mut Vec<Diagnostic>,
) -> Vec<NodeInput> {
    let mut inputs = Vec::new();
    let mut connected = Vec::new();
    for inp in &node.inputs {
        let port_loc = Some(raw.locate(inp.port.offset, inp.port.len));
        let src_loc = Some(raw.locate(inp.source.offset, inp.source.len));
        let Some(spec) = c.input_ports.iter().find(|p| p.name == inp.port.value) else {
            let ports: Vec<_> = c.input_ports.iter().map(|p| format!("{} ({})", p.name, p.kinds_text())).collect();
            problems.push(
                Diagnostic::new(format!("stage `{}` has no input port `{}`", c.stage.name(), inp.port.value))
                    .at(port_loc)
                    .note(if ports.is_empty() {
                        "it has no inputs".into()
                    } else {
                        format!("its inputs: {}", ports.join(", "))
                    }),
            );
            continue;
        };
        if connected.contains(&inp.port.value) {
            problems.push(Diagnostic::new(format!("input `{}` is connected twice", inp.port.value)).at(port_loc));
            continue;
        }
        connected.push(inp.port.value.clone());
        let (src_name, src_port) = match inp.source.value.split_once('.') {
            Some((n, p)) => (n, Some(p)),
            None => (inp.source.value.as_str(), None),
        };
        let Some(&j) = index.get(src_name) else {
            let mut d =
                Diagnostic::new(format!("input `{}` names a node `{src_name}` that does not exist", inp.port.value))
                    .at(src_loc);
            if let Some(near) = nearest(src_name, raw.nodes.iter().map(|n| n.name.value.as_str())) {
                d = d.help(format!("did you mean `{near}`?"));
            }
            problems.push(d);
            continue;
        };
        let Some(src) = &views[j] else { continue };
        let out_names: Vec<_> = src.output_ports.iter().map(|p| format!("{} ({})", p.name, p.kinds_text())).collect();
        let src_spec = match src_port {
            Some(p) => src.output_ports.iter().find(|o| o.name == p),
            None if src.output_ports.len() == 1 => src.output_ports.first(),
            None => None,
        };
        let Some(src_spec) = src_spec else {
            let msg = match src_port {
                Some(p) => format!("node `{src_name}` ({}) has no output port `{p}`", src.stage.name()),
                None if src.output_ports.is_empty() => {
                    format!("node `{src_name}` ({}) is a sink and has no outputs", src.stage.name())
                }
                None => format!("node `{src_name}` has several outputs: name one as \"{src_name}.PORT\""),
            };
            problems.push(Diagnostic::new(msg).at(src_loc).note(format!("its outputs: {}", out_names.join(", "))));
            continue;
        };
        let mismatch: Vec<_> = src_spec.kinds.iter().filter(|k| !spec.accepts(**k)).collect();
        if !mismatch.is_empty() || (src_spec.kinds.is_empty() && !spec.kinds.is_empty()) {
            problems.push(
                Diagnostic::new(format!(
                    "type mismatch: `{src_name}.{}` gives {}, but input `{}` of `{}` takes {}",
                    src_spec.name,
                    src_spec.kinds_text(),
                    spec.name,
                    c.stage.name(),
                    spec.kinds_text()
                ))
                .at(src_loc),
            );
            continue;
        }
        inputs.push(NodeInput { port: spec.name.clone(), source: j, source_port: src_spec.name.clone() });
    }
    for spec in &c.input_ports {
        if !spec.optional && !connected.contains(&spec.name) {
            problems.push(
                Diagnostic::new(format!(
                    "node `{}`: required input `{}` ({}) is not connected",
                    node.name.value,
                    spec.name,
                    spec.kinds_text()
                ))
                .at(Some(raw.locate(node.name.offset, node.name.len)))
                .help(format!("add `inputs: ({}: \"NODE.PORT\")`", spec.name)),
            );
        }
    }
    inputs.sort_by(|a, b| a.port.cmp(&b.port));
    inputs
}

/// Cycles (petgraph's strongly connected components), every node on one marked.
fn check_cycles(raw: &RawGraph, inputs: &[Vec<NodeInput>], problems: &mut Vec<Diagnostic>) {
    // Cycles.
    let mut dag = DiGraph::<usize, ()>::new();
    let ids: Vec<NodeIndex> = (0..raw.nodes.len()).map(|i| dag.add_node(i)).collect();
    for (i, list) in inputs.iter().enumerate() {
        for inp in list {
            dag.add_edge(ids[inp.source], ids[i], ());
        }
    }
    for scc in petgraph::algo::tarjan_scc(&dag) {
        let is_cycle = scc.len() > 1 || dag.contains_edge(scc[0], scc[0]);
        if is_cycle {
            let mut members: Vec<usize> = scc.iter().map(|&n| dag[n]).collect();
            members.sort_unstable();
            let names: Vec<_> = members.iter().map(|&m| format!("`{}`", raw.nodes[m].name.value)).collect();
            let first = &raw.nodes[members[0]];
            let msg = if scc.len() == 1 {
                format!("node `{}` takes its own output as input", first.name.value)
            } else {
                format!("cycle between nodes {}", names.join(", "))
            };
            // Every node on the cycle is marked, with the node on it whose output it reads.
            let reads_on_cycle = |m: usize| {
                inputs[m]
                    .iter()
                    .find(|inp| members.contains(&inp.source))
                    .map(|inp| raw.nodes[inp.source].name.value.clone())
            };
            let mut d = Diagnostic::new(msg).at(Some(raw.locate(first.name.offset, first.name.len)));
            if scc.len() > 1 {
                for &m in &members {
                    let node = &raw.nodes[m];
                    let label = reads_on_cycle(m).map_or_else(String::new, |from| format!("reads `{from}`"));
                    if m == members[0] {
                        d = d.label(label);
                    } else {
                        d = d.also_at(raw.locate(node.name.offset, node.name.len), label);
                    }
                }
            }
            problems.push(d.help("a graph must be acyclic: remove one of the connections"));
        }
    }
}

/// The checked nodes in topological order, file order where dependencies allow (Kahn's
/// algorithm, smallest index first), their inputs renumbered.
fn in_topological_order(mut checked: Vec<Option<Checked>>, inputs: &[Vec<NodeInput>]) -> Vec<Node> {
    let n = checked.len();
    let mut indegree: Vec<usize> = inputs.iter().map(Vec::len).collect();
    let mut ready: std::collections::BinaryHeap<std::cmp::Reverse<usize>> =
        (0..n).filter(|&i| indegree[i] == 0).map(std::cmp::Reverse).collect();
    let mut topo = Vec::with_capacity(n);
    while let Some(std::cmp::Reverse(i)) = ready.pop() {
        topo.push(i);
        for (j, list) in inputs.iter().enumerate() {
            for _ in list.iter().filter(|inp| inp.source == i) {
                indegree[j] -= 1;
                if indegree[j] == 0 {
                    ready.push(std::cmp::Reverse(j));
                }
            }
        }
    }
    let mut new_index = vec![0usize; n];
    for (pos, &old) in topo.iter().enumerate() {
        new_index[old] = pos;
    }
    topo.iter()
        .map(|&old| {
            let c = checked[old].take().expect("every node passed its checks");
            let mut ins: Vec<_> = inputs[old]
                .iter()
                .map(|inp| NodeInput {
                    port: inp.port.clone(),
                    source: new_index[inp.source],
                    source_port: inp.source_port.clone(),
                })
                .collect();
            ins.sort_by(|a, b| a.port.cmp(&b.port));
            Node {
                name: c.name,
                stage: c.stage,
                params: c.params,
                param_text: c.param_text,
                param_locations: c.param_locations,
                inputs: ins,
                input_ports: c.input_ports,
                output_ports: c.output_ports,
                effects: c.effects,
                write_scope: c.write_scope,
                depends_on_frame: c.depends_on_frame,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn load(text: &str) -> Result<Graph, Diagnostics> {
        let source = SourceFile { path: PathBuf::from("g.ron"), text: text.into() };
        load_text(source, Path::new("."), &crate::builtin_registry(), &[], &Permissions::none())
    }

    /// Found by `tests/fuzz_graph.rs`: a node whose declaration has no usable stage was left
    /// unchecked, and when nothing else was wrong the topological order panicked on it.
    #[test]
    fn a_node_without_a_usable_stage_is_an_error_not_a_panic() {
        for text in [
            r#"(version: 1, nodes: { "a": () })"#,
            r#"(version: 1, nodes: { "a": (stage: 3) })"#,
            r#"(version: 1, nodes: { "s": (stage: "procedural"), "a": (stagex: "camera", inputs: (scene: "s")) })"#,
        ] {
            let e = load(text).err().unwrap_or_else(|| panic!("{text} should not load"));
            let all = e.to_string();
            assert!(all.contains("node `a`") && all.contains("g.ron:1:"), "{text}: {all}");
        }
    }
}
