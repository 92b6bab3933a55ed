//! The validated graph: [`Graph`], its [`Node`]s and their [`NodeInput`]s, and the `--set`
//! [`Override`]s applied while validating.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use regionink_core::stage::ParsedParams;
use regionink_core::{DynStage, Effects, PortSpec, WriteScope};

use super::frames::{FrameRange, FrameTime};
use crate::diagnostics::{Diagnostic, Location};
use crate::trust::ExecAllowed;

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
    /// Whether it came from a jobs file's `set` (its paths are then held to the graph's folder
    /// like the file's own) rather than from the user's command line.
    pub from_jobs_file: bool,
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
        Ok(Self {
            node: node.into(),
            param: param.into(),
            value: value.into(),
            arg: format!("--set {arg}"),
            from_jobs_file: false,
        })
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
    /// Where each parameter set in the file or on the command line was written, for errors
    /// the stage finds while running.
    pub param_locations: BTreeMap<String, Location>,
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
    /// Whether one of its own parameters reads the frame (an `Expr` of `frame` or `time`, a
    /// `{frame}` in a string); [`Graph::varies_with_frame`] adds its inputs.
    pub depends_on_frame: bool,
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
    /// The frame its parameters were filled in for.
    pub frame: FrameTime,
    /// The frames the file asks for (`frames: "0..12"`), when it does.
    pub frames: Option<FrameRange>,
    /// The group files its nodes come from besides the graph file (watch mode watches them).
    pub group_files: Vec<PathBuf>,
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

    /// For each node, whether its parameters or stage (or those of a node it reads from) read the frame:
    /// what it computes may differ from frame to frame.
    pub fn varies_with_frame(&self) -> Vec<bool> {
        let mut varies = vec![false; self.nodes.len()];
        for (i, n) in self.nodes.iter().enumerate() {
            varies[i] =
                n.depends_on_frame || n.stage.reads_time(&n.params) || n.inputs.iter().any(|inp| varies[inp.source]);
        }
        varies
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
