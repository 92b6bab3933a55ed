//! Validation: a [`RawGraph`] checked against a [`Registry`] becomes a [`Graph`].
//!
//! Every check runs before any work starts and every problem is reported at once: unknown
//! stages (with the nearest name), unknown, missing, ill-typed or out-of-range parameters (with
//! the stage's parameters and defaults), inputs naming a missing node or port, port kind
//! mismatches, duplicate node names and cycles (found with petgraph, naming the nodes on them),
//! and what the user has not allowed ([`crate::trust`]): a node that runs a program, a file
//! written outside the graph's folder by a path from the file.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use petgraph::graph::{DiGraph, NodeIndex};
use regionink_core::stage::ParsedParams;
use regionink_core::{DynStage, Effects, PortSpec, Registry, WriteScope};

use super::file::{self, ParamOrigin, RawGraph, RawNode, RawParam};
use crate::diagnostics::{Diagnostic, Diagnostics, Location, SourceFile, nearest};
use crate::trust::{ExecAllowed, Permissions};

/// A `--set NODE.PARAM=VALUE` override.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Override {
    /// Node name.
    pub node: String,
    /// Parameter name.
    pub param: String,
    /// Value as given (RON, or a bare string).
    pub value: String,
    /// The whole argument, for messages.
    pub arg: String,
}

impl Override {
    /// Parses `NODE.PARAM=VALUE`.
    pub fn parse(arg: &str) -> Result<Self, Diagnostic> {
        let bad = || {
            Diagnostic::new(format!("`--set {arg}` is not of the form NODE.PARAM=VALUE"))
                .at(Some(Location::CommandLine(format!("--set {arg}"))))
                .help("e.g. `--set camera.azimuth=45` or `--set model.path=models/duck.glb`")
        };
        let (lhs, value) = arg.split_once('=').ok_or_else(bad)?;
        let (node, param) = lhs.split_once('.').ok_or_else(bad)?;
        if node.is_empty() || param.is_empty() {
            return Err(bad());
        }
        Ok(Self { node: node.into(), param: param.into(), value: value.into(), arg: format!("--set {arg}") })
    }
}

/// A connection into one of a node's input ports.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NodeInput {
    /// This node's input port.
    pub port: String,
    /// Index of the source node in [`Graph::nodes`].
    pub source: usize,
    /// The source node's output port.
    pub source_port: String,
}

/// A validated node.
#[derive(Clone)]
pub struct Node {
    /// Unique name.
    pub name: String,
    /// Its stage.
    pub stage: Arc<dyn DynStage>,
    /// Its parsed parameters.
    pub params: ParsedParams,
    /// The parameters as written (after overrides), name to RON text, for display.
    pub param_text: BTreeMap<String, String>,
    /// Connected inputs, sorted by port.
    pub inputs: Vec<NodeInput>,
    /// The stage's input ports for these parameters.
    pub input_ports: Vec<PortSpec>,
    /// The stage's output ports for these parameters.
    pub output_ports: Vec<PortSpec>,
    /// The files it writes and the program it runs (all of them allowed).
    pub effects: Effects,
    /// Where it may write: the graph's folder and the paths the user gave on the command line
    /// (anywhere with `--allow-outside`).
    pub write_scope: WriteScope,
}

impl Node {
    /// A sink has no outputs; sinks are what `run` evaluates by default.
    pub fn is_sink(&self) -> bool {
        self.output_ports.is_empty()
    }
}

/// A validated, acyclic graph, nodes in topological order.
#[derive(Clone)]
pub struct Graph {
    /// The graph file.
    pub path: PathBuf,
    /// The folder relative paths resolve against.
    pub base_dir: PathBuf,
    /// Nodes, every node after all of its sources.
    pub nodes: Vec<Node>,
    /// Why its programs may run, when it has any.
    pub exec_allowed: Option<ExecAllowed>,
}

impl Graph {
    /// The index of the node called `name`.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.nodes.iter().position(|n| n.name == name)
    }

    /// Indices of the nodes `run` evaluates by default: the sinks, and every node whose outputs
    /// no other node reads (a `composite` that writes its PNG, a picture left for `--target`).
    pub fn sinks(&self) -> Vec<usize> {
        let mut read = vec![false; self.nodes.len()];
        for n in &self.nodes {
            for inp in &n.inputs {
                read[inp.source] = true;
            }
        }
        (0..self.nodes.len()).filter(|&i| self.nodes[i].is_sink() || !read[i]).collect()
    }

    /// `targets` and all their ancestors, in topological order.
    pub fn ancestors(&self, targets: &[usize]) -> Vec<usize> {
        let mut needed = vec![false; self.nodes.len()];
        let mut stack: Vec<usize> = targets.to_vec();
        while let Some(i) = stack.pop() {
            if !std::mem::replace(&mut needed[i], true) {
                stack.extend(self.nodes[i].inputs.iter().map(|inp| inp.source));
            }
        }
        (0..self.nodes.len()).filter(|&i| needed[i]).collect()
    }

    /// The programs the graph would run: (node, command line).
    pub fn programs(&self) -> Vec<(&str, &str)> {
        self.nodes.iter().filter_map(|n| Some((n.name.as_str(), n.effects.runs.as_deref()?))).collect()
    }

    /// The DAG in Graphviz DOT.
    pub fn to_dot(&self) -> String {
        let mut out = String::from("digraph regionink {\n  rankdir=LR;\n  node [shape=box, fontname=\"Helvetica\"];\n");
        for n in &self.nodes {
            let shape = if n.is_sink() { ", style=rounded" } else { "" };
            out.push_str(&format!("  \"{}\" [label=\"{}\\n{}\"{shape}];\n", n.name, n.name, n.stage.name()));
        }
        for n in &self.nodes {
            for inp in &n.inputs {
                out.push_str(&format!(
                    "  \"{}\" -> \"{}\" [label=\"{} → {}\"];\n",
                    self.nodes[inp.source].name, n.name, inp.source_port, inp.port
                ));
            }
        }
        out.push_str("}\n");
        out
    }
}

/// Reads, parses and validates a graph file, applying `overrides`; `permissions` says what the
/// user allowed it beyond drawing inside its folder.
pub fn load(
    path: &Path,
    registry: &Registry,
    overrides: &[Override],
    permissions: &Permissions,
) -> Result<Graph, Diagnostics> {
    let source = SourceFile::read(path).map_err(|e| {
        let what = if path.is_dir() { "is a directory, expected a graph file".to_string() } else { e.to_string() };
        Diagnostics(vec![Diagnostic::new(format!("cannot read graph {}: {what}", path.display()))])
    })?;
    let base_dir =
        path.parent().map(|p| if p.as_os_str().is_empty() { Path::new(".") } else { p }).unwrap_or(Path::new("."));
    let base_dir = std::path::absolute(base_dir).unwrap_or_else(|_| base_dir.to_path_buf());
    load_text(source, &base_dir, registry, overrides, permissions)
}

/// Parses and validates graph text whose relative paths resolve against `base_dir`.
pub fn load_text(
    source: SourceFile,
    base_dir: &Path,
    registry: &Registry,
    overrides: &[Override],
    permissions: &Permissions,
) -> Result<Graph, Diagnostics> {
    let path = source.path.clone();
    let (raw, mut problems) = file::parse(source).map_err(Diagnostics)?;
    match validate(raw, base_dir, registry, overrides, permissions) {
        Ok(nodes) if problems.is_empty() => {
            let exec_allowed =
                if nodes.iter().any(|n| n.effects.runs.is_some()) { permissions.exec_allowed(base_dir) } else { None };
            Ok(Graph { path, base_dir: base_dir.to_path_buf(), nodes, exec_allowed })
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

struct Checked {
    name: String,
    stage: Arc<dyn DynStage>,
    params: ParsedParams,
    param_text: BTreeMap<String, String>,
    input_ports: Vec<PortSpec>,
    output_ports: Vec<PortSpec>,
    effects: Effects,
    write_scope: WriteScope,
}

/// What a node is checked against besides its stage.
struct Checks<'a> {
    registry: &'a Registry,
    overrides: &'a [Override],
    base_dir: &'a Path,
    permissions: &'a Permissions,
}

/// Checks a parsed graph; returns its nodes in topological order.
pub fn validate(
    raw: RawGraph,
    base_dir: &Path,
    registry: &Registry,
    overrides: &[Override],
    permissions: &Permissions,
) -> Result<Vec<Node>, Diagnostics> {
    let checks = Checks { registry, overrides, base_dir, permissions };
    let mut problems = Vec::new();
    let mut first_seen: HashMap<&str, usize> = HashMap::new();
    for (i, node) in raw.nodes.iter().enumerate() {
        let name = node.name.value.as_str();
        if name.is_empty() || name.contains(['.', '"']) || name.chars().any(char::is_whitespace) {
            problems.push(
                Diagnostic::new(format!("node name `{name}` is not allowed"))
                    .at(Some(raw.locate(node.name.offset, node.name.len)))
                    .help("use letters, digits, `_` and `-` (a `.` separates node and port in inputs)"),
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

    // Per node: stage, parameters, ports.
    let mut checked: Vec<Option<Checked>> = Vec::new();
    for node in &raw.nodes {
        checked.push(check_node(&raw, node, &checks, &mut problems));
    }

    // Connections, checked for every node whose stage is known: a node whose parameters are
    // wrong is checked with the ports of its default parameters, so its wiring problems show
    // now rather than after the parameters are fixed.
    let views: Vec<Option<PortView>> = raw
        .nodes
        .iter()
        .zip(&checked)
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
        .collect();
    let index: HashMap<&str, usize> = first_seen.clone();
    let mut inputs: Vec<Vec<super::NodeInput>> = vec![Vec::new(); raw.nodes.len()];
    for (i, node) in raw.nodes.iter().enumerate() {
        let Some(c) = &views[i] else { continue };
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
                let mut d = Diagnostic::new(format!(
                    "input `{}` names a node `{src_name}` that does not exist",
                    inp.port.value
                ))
                .at(src_loc);
                if let Some(near) = nearest(src_name, raw.nodes.iter().map(|n| n.name.value.as_str())) {
                    d = d.help(format!("did you mean `{near}`?"));
                }
                problems.push(d);
                continue;
            };
            let Some(src) = &views[j] else { continue };
            let out_names: Vec<_> =
                src.output_ports.iter().map(|p| format!("{} ({})", p.name, p.kinds_text())).collect();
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
            inputs[i].push(super::NodeInput { port: spec.name.clone(), source: j, source_port: src_spec.name.clone() });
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
        inputs[i].sort_by(|a, b| a.port.cmp(&b.port));
    }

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
    // Topological order, file order where dependencies allow (Kahn's algorithm, smallest first).
    let n = raw.nodes.len();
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
    let mut checked = checked;
    let nodes = topo
        .iter()
        .map(|&old| {
            let c = checked[old].take().expect("every node passed its checks");
            let mut ins: Vec<_> = inputs[old]
                .iter()
                .map(|inp| super::NodeInput {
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
                inputs: ins,
                input_ports: c.input_ports,
                output_ports: c.output_ports,
                effects: c.effects,
                write_scope: c.write_scope,
            }
        })
        .collect();
    Ok(nodes)
}

/// The stage's parameters with their default RON text, in declaration order.
pub fn default_params(stage: &dyn DynStage) -> Vec<(String, String)> {
    let text = stage.default_params_ron();
    let src = SourceFile { path: PathBuf::from("<defaults>"), text };
    file::parse_entries(&src.text).unwrap_or_default()
}

/// A listing of a stage's parameters for help text: `name = default  (doc)`.
pub fn params_listing(stage: &dyn DynStage) -> String {
    let docs = stage.param_docs();
    let lines: Vec<String> = default_params(stage)
        .iter()
        .map(|(name, default)| {
            let doc = docs.iter().find(|d| d.name == name);
            let req = if doc.is_some_and(|d| d.required) { " (required)" } else { "" };
            let text = doc.map_or("", |d| d.doc);
            format!("{name} = {default}{req}  {text}")
        })
        .collect();
    if lines.is_empty() {
        "it has no parameters".into()
    } else {
        format!("parameters of `{}`:\n  {}", stage.name(), lines.join("\n  "))
    }
}

fn compose(params: &[(&str, &str)]) -> String {
    let fields: Vec<String> = params.iter().map(|(k, v)| format!("{k}: {v}")).collect();
    format!("({})", fields.join(", "))
}

fn param_location(raw: &RawGraph, p: &RawParam) -> Location {
    match &p.origin {
        ParamOrigin::File(off) => {
            let first_line = p.text.lines().next().unwrap_or("").len();
            raw.locate(*off, first_line.max(1))
        }
        ParamOrigin::CommandLine(arg) => Location::CommandLine(arg.clone()),
    }
}

fn check_node(raw: &RawGraph, node: &RawNode, checks: &Checks, problems: &mut Vec<Diagnostic>) -> Option<Checked> {
    let Checks { registry, overrides, .. } = *checks;
    let name = &node.name.value;
    let stage_name = node.stage.as_ref()?;
    let Some(stage) = registry.get(&stage_name.value) else {
        let mut d = Diagnostic::new(format!("node `{name}`: unknown stage `{}`", stage_name.value))
            .at(Some(raw.locate(stage_name.offset, stage_name.len)));
        if let Some(near) = nearest(&stage_name.value, registry.names()) {
            d = d.help(format!("did you mean `{near}`?"));
        }
        problems.push(d.note(format!("known stages: {}", registry.names().join(", "))));
        return None;
    };
    let stage = stage.clone();
    let defaults = default_params(stage.as_ref());
    let docs = stage.param_docs();
    let before = problems.len();

    // The node's parameters after overrides.
    let mut params: Vec<RawParam> = Vec::new();
    for p in &node.params {
        if params.iter().any(|q| q.name == p.name) {
            problems.push(
                Diagnostic::new(format!("node `{name}`: parameter `{}` is set twice", p.name))
                    .at(Some(param_location(raw, p))),
            );
            continue;
        }
        params.push(p.clone());
    }
    for o in overrides.iter().filter(|o| &o.node == name) {
        let text = o.value.clone();
        let over = RawParam {
            name: o.param.clone(),
            name_offset: None,
            text,
            origin: ParamOrigin::CommandLine(o.arg.clone()),
        };
        match params.iter_mut().find(|q| q.name == o.param) {
            Some(q) => *q = over,
            None => params.push(over),
        }
    }

    let listing = params_listing(stage.as_ref());
    let known: Vec<&str> = defaults.iter().map(|(k, _)| k.as_str()).collect();
    let mut accepted: Vec<(String, String)> = Vec::new();
    for p in &mut params {
        let loc = match (&p.origin, p.name_offset) {
            (ParamOrigin::File(_), Some(off)) => raw.locate(off, p.name.len()),
            _ => param_location(raw, p),
        };
        if !known.contains(&p.name.as_str()) {
            let mut d =
                Diagnostic::new(format!("node `{name}`: stage `{}` has no parameter `{}`", stage.name(), p.name))
                    .at(Some(loc));
            if let Some(near) = nearest(&p.name, known.iter().copied()) {
                d = d.help(format!("did you mean `{near}`?"));
            }
            problems.push(d.note(listing.clone()));
            continue;
        }
        // Parse the field alone (the others keep their defaults) so each bad value is named.
        let alone = compose(&[(p.name.as_str(), p.text.as_str())]);
        let mut result = stage.parse_params(&alone);
        if result.is_err() && matches!(p.origin, ParamOrigin::CommandLine(_)) {
            // A bare `--set model.path=dir/file.obj` means a string.
            let quoted = ron::to_string(&p.text).unwrap_or_default();
            if stage.parse_params(&compose(&[(p.name.as_str(), quoted.as_str())])).is_ok() {
                p.text = quoted;
                result = Ok(stage.parse_params(&compose(&[(p.name.as_str(), p.text.as_str())])).expect("just parsed"));
            }
        }
        if let Err(e) = result {
            let prefix = 1 + p.name.len() + 2;
            let local = SourceFile { path: PathBuf::new(), text: alone.clone() };
            let at = local
                .offset_of_line_col(e.span.start.line, e.span.start.col)
                .saturating_sub(prefix)
                .min(p.text.len().saturating_sub(1));
            let location = match &p.origin {
                ParamOrigin::File(off) => {
                    raw.locate(off + at, (p.text.len() - at).min(p.text.lines().next().unwrap_or("").len().max(1)))
                }
                ParamOrigin::CommandLine(arg) => Location::CommandLine(arg.clone()),
            };
            let default = defaults.iter().find(|(k, _)| k == &p.name).map(|(_, v)| v.as_str()).unwrap_or("?");
            let doc = docs.iter().find(|d| d.name == p.name).map_or("", |d| d.doc);
            problems.push(
                Diagnostic::new(format!("node `{name}`: parameter `{}` has a bad value: {}", p.name, e.code))
                    .at(Some(location))
                    .note(format!("`{}` defaults to `{default}`: {doc}", p.name)),
            );
            continue;
        }
        accepted.push((p.name.clone(), p.text.clone()));
    }
    for d in docs.iter().filter(|d| d.required) {
        if !params.iter().any(|p| p.name == d.name) {
            problems.push(
                Diagnostic::new(format!("node `{name}`: missing required parameter `{}` ({})", d.name, d.doc))
                    .at(Some(raw.locate(node.name.offset, node.name.len)))
                    .note(listing.clone()),
            );
        }
    }
    // The values that parsed are checked further even when others did not, so that every
    // problem shows at once.
    let fields: Vec<(&str, &str)> = accepted.iter().map(|(k, v)| (k.as_str(), v.as_str())).collect();
    let parsed = match stage.parse_params(&compose(&fields)) {
        Ok(p) => p,
        Err(e) => {
            problems.push(
                Diagnostic::new(format!("node `{name}`: parameters do not fit together: {}", e.code))
                    .at(Some(raw.locate(node.name.offset, node.name.len))),
            );
            return None;
        }
    };
    let missing = docs.iter().filter(|d| d.required && !params.iter().any(|p| p.name == d.name)).map(|d| d.name);
    let rejected: Vec<&str> = params
        .iter()
        .filter(|p| !accepted.iter().any(|(k, _)| k == &p.name))
        .map(|p| p.name.as_str())
        .chain(missing)
        .collect();
    for issue in stage.validate(&parsed).into_iter().filter(|i| !rejected.contains(&i.param.as_str())) {
        let loc = params
            .iter()
            .find(|p| p.name == issue.param)
            .map(|p| param_location(raw, p))
            .unwrap_or_else(|| raw.locate(node.name.offset, node.name.len));
        problems.push(
            Diagnostic::new(format!("node `{name}`: parameter `{}` {}", issue.param, issue.message)).at(Some(loc)),
        );
    }
    if problems.len() > before {
        return None;
    }
    // A node the user has not allowed is still a well-formed node: its ports stay checked.
    let effects = stage.effects(&parsed);
    let write_scope = check_effects(raw, node, &params, &effects, checks, problems);
    let mut param_text: BTreeMap<String, String> = defaults.into_iter().collect();
    for (k, v) in accepted {
        param_text.insert(k, v);
    }
    Some(Checked {
        name: name.clone(),
        input_ports: stage.inputs(&parsed),
        output_ports: stage.outputs(&parsed),
        stage,
        params: parsed,
        param_text,
        effects,
        write_scope,
    })
}

/// Refuses what the user has not allowed of a node's effects (see [`crate::trust`]): a program
/// it runs, a file a path from the graph file writes outside the graph's folder. Returns where
/// the node may write.
fn check_effects(
    raw: &RawGraph,
    node: &RawNode,
    params: &[RawParam],
    effects: &Effects,
    checks: &Checks,
    problems: &mut Vec<Diagnostic>,
) -> WriteScope {
    let name = &node.name.value;
    if let Some(command) = &effects.runs
        && checks.permissions.exec_allowed(checks.base_dir).is_none()
    {
        let folder = std::fs::canonicalize(checks.base_dir).unwrap_or_else(|_| checks.base_dir.to_path_buf());
        let file = crate::trust::trust_file().map_or_else(|| "the trust file".to_string(), |f| f.display().to_string());
        problems.push(
            Diagnostic::new(format!("node `{name}` would run a program, and running programs was not allowed"))
                .at(Some(raw.locate(node.name.offset, node.name.len)))
                .note(format!("it runs: {command}"))
                .help(format!(
                    "if you trust this graph, pass --allow-exec, or trust its folder: `regionink trust {}` \
                     (adds it to {file}) or {}={}",
                    folder.display(),
                    crate::trust::TRUSTED_ENV,
                    folder.display()
                )),
        );
    }
    if checks.permissions.allow_outside {
        return WriteScope::Anywhere;
    }
    let home = WriteScope::within(checks.base_dir, &[]);
    let mut own = Vec::new();
    for file in &effects.writes {
        let path = if Path::new(&file.path).is_absolute() {
            PathBuf::from(&file.path)
        } else {
            checks.base_dir.join(&file.path)
        };
        let given = params.iter().find(|p| p.name == file.param);
        if given.is_some_and(|p| matches!(p.origin, ParamOrigin::CommandLine(_))) {
            own.push(path);
            continue;
        }
        if let Err(why) = home.check(&path) {
            let location =
                given.map_or_else(|| raw.locate(node.name.offset, node.name.len), |p| param_location(raw, p));
            problems.push(
                Diagnostic::new(format!(
                    "node `{name}`: parameter `{}` would write `{}`: it {why}",
                    file.param, file.path
                ))
                .at(Some(location))
                .help(format!(
                    "a graph file writes only inside its own folder unless you allow it: pass --allow-outside, \
                     or give the path yourself: --set {name}.{}={}",
                    file.param, file.path
                )),
            );
        }
    }
    WriteScope::within(checks.base_dir, &own)
}

#[cfg(test)]
mod tests {
    use super::*;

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
