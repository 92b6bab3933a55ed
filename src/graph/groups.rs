//! Node groups: a sub-graph with named inputs, outputs and exposed parameters (with defaults),
//! written once and used by many graphs as a node's stage — Blender's node groups, Houdini's
//! digital assets, Nuke's gizmos.
//!
//! ```ron
//! (
//!     version: 1,
//!     groups: ["looks/sketchy.ron"],          // files whose groups this graph uses
//!     define: {                               // groups defined here
//!         "outline": (
//!             doc: "dark strokes, no fill",
//!             inputs: ["drawing"],
//!             outputs: { "styled": "stylize.styled" },
//!             params: (width: 2.0),
//!             nodes: {
//!                 "stylize": (stage: "stylize", inputs: (drawing: "input.drawing"),
//!                             params: (strokes: [Width(Param("width"))], regions: White)),
//!             },
//!         ),
//!     },
//!     nodes: {
//!         "look": (stage: "outline", inputs: (drawing: "threshold"), params: (width: 3.0)),
//!         "png":  (stage: "write_png", inputs: (image: "look.styled")), ...
//!     },
//! )
//! ```
//!
//! Inside a group, `input.NAME` is the group's input `NAME` and `Param("NAME")` the value of its
//! exposed parameter `NAME` (the using node's, else the default). A group is expanded before
//! validation: the node `look` becomes the group's nodes, named `look/stylize`, ...; a reference
//! to `look.styled` becomes the inner output it names. So every check, every cache key and every
//! report line is about the inner nodes: editing a group re-runs exactly the nodes that use it,
//! and an error inside a group is located in the group's file, under the name of the node that
//! uses it (`look/stylize`). `--set look.width=3` sets an exposed parameter; `--set
//! look.stylize.strokes=[...]` reaches an inner node's own parameter (`look.inner.node.param`
//! through a group inside a group). A group that uses itself, directly or not, is a cycle error.
//!
//! Group files are read here (relative to the file that lists them); their text is appended to
//! the graph's located text ([`RawGraph::extra`]) so that every location points into them.

use std::collections::{BTreeMap, HashSet, VecDeque};
use std::path::{Path, PathBuf};

use super::Override;
use super::file::{self, Located, ParamOrigin, RawGraph, RawGroup, RawNode, RawParam};
use crate::diagnostics::{Diagnostic, SourceFile};

/// How deep groups may nest.
const MAX_DEPTH: usize = 32;

/// The name a group's nodes read its inputs by (`input.NAME`).
pub const INPUT: &str = "input";

/// Loads `raw`'s group files, then expands every node whose stage is a group (see the module
/// docs). Overrides that reach into a group are rewritten for its nodes; those that set an
/// exposed parameter are used up here. Problems go to `problems`.
pub fn expand(raw: &mut RawGraph, stages: &[&str], overrides: &mut Vec<Override>, problems: &mut Vec<Diagnostic>) {
    let defs = load(raw, problems);
    if defs.is_empty() && raw.definitions.is_empty() {
        return;
    }
    let mut groups: BTreeMap<String, RawGroup> = BTreeMap::new();
    for def in defs {
        if stages.contains(&def.name.value.as_str()) {
            problems.push(
                Diagnostic::new(format!("group `{}` has the name of a stage", def.name.value))
                    .at(Some(raw.locate(def.name.offset, def.name.len)))
                    .help("name it otherwise: a node's `stage` names either a stage or a group"),
            );
            continue;
        }
        if let Some(first) = groups.get(&def.name.value) {
            problems.push(
                Diagnostic::new(format!("group `{}` is defined twice", def.name.value))
                    .at(Some(raw.locate(def.name.offset, def.name.len)))
                    .also_at(raw.locate(first.name.offset, first.name.len), "first defined here"),
            );
            continue;
        }
        groups.insert(def.name.value.clone(), def);
    }
    expand_nodes(raw, &groups, overrides, problems);
}

/// Every group the file at `path` defines or loads (for `regionink nodes --groups`).
pub fn library(path: &Path) -> Result<Vec<RawGroup>, crate::diagnostics::Diagnostics> {
    use crate::diagnostics::Diagnostics;
    let source = SourceFile::read(path)
        .map_err(|e| Diagnostics(vec![Diagnostic::new(format!("cannot read {}: {e}", path.display()))]))?;
    let (mut raw, mut problems) = file::parse(source).map_err(Diagnostics)?;
    let defs = load(&mut raw, &mut problems);
    if problems.is_empty() { Ok(defs) } else { Err(Diagnostics(problems)) }
}

/// The group files `path` lists, and those they list, as far as they can be read: what watch
/// mode watches when the graph does not load (a group file may be what is broken).
pub fn listed_files(path: &Path) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = Vec::new();
    let mut todo = vec![path.to_path_buf()];
    while let Some(file) = todo.pop() {
        let Ok(source) = SourceFile::read(&file) else { continue };
        let Ok((raw, _)) = file::parse(source) else { continue };
        for g in &raw.group_files {
            let listed = folder_of(&file).join(&g.value);
            if !out.contains(&listed) && listed != path {
                out.push(listed.clone());
                todo.push(listed);
            }
        }
    }
    out
}

/// A group as `regionink nodes --groups` prints it.
pub fn describe(g: &RawGroup) -> String {
    let mut out = format!("{} (group, {})\n", g.name.value, g.file.display());
    if !g.doc.is_empty() {
        out.push_str(&format!("  {}\n", g.doc));
    }
    let inputs: Vec<&str> = g.inputs.iter().map(|i| i.value.as_str()).collect();
    out.push_str(&format!("  inputs: {}\n", if inputs.is_empty() { "none".into() } else { inputs.join(", ") }));
    let outputs: Vec<String> = g.outputs.iter().map(|(n, t)| format!("{} ({})", n.value, t.value)).collect();
    out.push_str(&format!("  outputs: {}\n", if outputs.is_empty() { "none".into() } else { outputs.join(", ") }));
    if g.params.is_empty() {
        out.push_str("  parameters: none\n");
    } else {
        out.push_str("  parameters:\n");
        for p in &g.params {
            out.push_str(&format!("    {} = {}\n", p.name, p.text));
        }
    }
    let nodes: Vec<String> = g
        .nodes
        .iter()
        .map(|n| format!("{} ({})", n.name.value, n.stage.as_ref().map_or("?", |s| s.value.as_str())))
        .collect();
    out.push_str(&format!("  nodes: {}\n\n", nodes.join(", ")));
    out
}

/// A group as `regionink nodes --groups --json` gives it.
pub fn to_json(g: &RawGroup) -> serde_json::Value {
    serde_json::json!({
        "name": g.name.value,
        "group": true,
        "file": g.file.display().to_string(),
        "doc": g.doc,
        "inputs": g.inputs.iter().map(|i| i.value.clone()).collect::<Vec<_>>(),
        "outputs": g.outputs.iter().map(|(n, t)| serde_json::json!({ "name": n.value, "from": t.value })).collect::<Vec<_>>(),
        "parameters": g.params.iter().map(|p| serde_json::json!({ "name": p.name, "default": p.text })).collect::<Vec<_>>(),
        "nodes": g.nodes.iter().map(|n| serde_json::json!({
            "name": n.name.value,
            "stage": n.stage.as_ref().map(|s| s.value.clone()),
        })).collect::<Vec<_>>(),
    })
}

/// The groups `raw` defines and those of the files it loads (and they load), offsets shifted
/// into `raw`'s located text.
fn load(raw: &mut RawGraph, problems: &mut Vec<Diagnostic>) -> Vec<RawGroup> {
    let mut defs = std::mem::take(&mut raw.definitions);
    let main = raw.source.path.clone();
    let mut seen: HashSet<PathBuf> = HashSet::from([std::fs::canonicalize(&main).unwrap_or(main.clone())]);
    let mut todo: VecDeque<(PathBuf, Located<String>)> =
        raw.group_files.iter().map(|g| (folder_of(&main), g.clone())).collect();
    while let Some((dir, listed)) = todo.pop_front() {
        let path = dir.join(&listed.value);
        let source = match SourceFile::read(&path) {
            Ok(s) => s,
            Err(e) => {
                problems.push(
                    Diagnostic::new(format!("cannot read group file {}: {e}", path.display()))
                        .at(Some(raw.locate(listed.offset, listed.len)))
                        .help("`groups` paths are relative to the file that lists them"),
                );
                continue;
            }
        };
        if !seen.insert(std::fs::canonicalize(&path).unwrap_or(path.clone())) {
            continue;
        }
        let (sub, found) = match file::parse(source) {
            Ok(parsed) => parsed,
            Err(found) => {
                problems.extend(found);
                continue;
            }
        };
        problems.extend(found);
        let base = raw.located_end();
        for mut def in sub.definitions {
            shift_group(&mut def, base);
            defs.push(def);
        }
        let sub_dir = folder_of(&path);
        for g in sub.group_files {
            todo.push_back((sub_dir.clone(), Located { offset: g.offset + base, ..g }));
        }
        raw.extra.push((base, sub.source));
        raw.loaded.push(path);
    }
    defs
}

fn folder_of(path: &Path) -> PathBuf {
    path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new(".")).to_path_buf()
}

fn shift_located<T>(l: &mut Located<T>, by: usize) {
    l.offset += by;
}

fn shift_param(p: &mut RawParam, by: usize) {
    p.name_offset = p.name_offset.map(|o| o + by);
    if let ParamOrigin::File(off) = &mut p.origin {
        *off += by;
    }
}

fn shift_node(n: &mut RawNode, by: usize) {
    shift_located(&mut n.name, by);
    if let Some(s) = &mut n.stage {
        shift_located(s, by);
    }
    for i in &mut n.inputs {
        shift_located(&mut i.port, by);
        shift_located(&mut i.source, by);
    }
    n.params.iter_mut().for_each(|p| shift_param(p, by));
    n.decl_offset += by;
}

fn shift_group(g: &mut RawGroup, by: usize) {
    shift_located(&mut g.name, by);
    g.inputs.iter_mut().for_each(|i| shift_located(i, by));
    for (name, target) in &mut g.outputs {
        shift_located(name, by);
        shift_located(target, by);
    }
    g.params.iter_mut().for_each(|p| shift_param(p, by));
    g.nodes.iter_mut().for_each(|n| shift_node(n, by));
}

/// Where a parameter is written, for messages.
fn param_at(raw: &RawGraph, p: &RawParam) -> Option<crate::diagnostics::Location> {
    match &p.origin {
        ParamOrigin::File(off) => Some(raw.locate(p.name_offset.unwrap_or(*off), p.name.len().max(1))),
        ParamOrigin::CommandLine(arg) | ParamOrigin::Jobs(arg) => {
            Some(crate::diagnostics::Location::CommandLine(arg.clone()))
        }
    }
}

/// One use of a group, expanded: its outputs as the inner `node.port` each one is.
struct Use {
    group: String,
    outputs: Vec<(String, String)>,
}

fn expand_nodes(
    raw: &mut RawGraph,
    groups: &BTreeMap<String, RawGroup>,
    overrides: &mut Vec<Override>,
    problems: &mut Vec<Diagnostic>,
) {
    let mut uses: BTreeMap<String, Use> = BTreeMap::new();
    let mut used_overrides = vec![false; overrides.len()];
    let mut out = Vec::with_capacity(raw.nodes.len());
    let mut work: VecDeque<(RawNode, Vec<String>)> = raw.nodes.drain(..).map(|n| (n, Vec::new())).collect();
    while let Some((mut node, chain)) = work.pop_front() {
        let Some(group) = node.stage.as_ref().and_then(|s| groups.get(&s.value)) else {
            out.push(node);
            continue;
        };
        let stage = node.stage.clone().expect("a group use has a stage");
        if chain.contains(&group.name.value) || chain.len() >= MAX_DEPTH {
            let path: Vec<&str> = chain.iter().map(String::as_str).chain([group.name.value.as_str()]).collect();
            problems.push(
                Diagnostic::new(format!("group `{}` uses itself: {}", group.name.value, path.join(" -> ")))
                    .at(Some(raw.locate(stage.offset, stage.len)))
                    .help("a group cannot contain a node that uses it, directly or through another group"),
            );
            node.stage = None;
            out.push(node);
            continue;
        }
        let prefix = node.name.value.clone();
        // The exposed parameters: the defaults, then the node's own, then `--set NODE.PARAM`.
        let mut values: Vec<RawParam> = group.params.clone();
        let mut set = |p: RawParam, problems: &mut Vec<Diagnostic>| match values.iter_mut().find(|v| v.name == p.name) {
            Some(v) => *v = p,
            None => {
                let known: Vec<&str> = group.params.iter().map(|v| v.name.as_str()).collect();
                let known = if known.is_empty() {
                    "it exposes none".to_string()
                } else {
                    format!("it exposes: {}", known.join(", "))
                };
                problems.push(
                    Diagnostic::new(format!(
                        "node `{prefix}`: group `{}` has no parameter `{}`",
                        group.name.value, p.name
                    ))
                    .at(param_at(raw, &p))
                    .help(format!(
                        "{known}; an inner node's own parameter is set with --set {prefix}.NODE.PARAM=VALUE"
                    )),
                );
            }
        };
        for p in std::mem::take(&mut node.params) {
            set(p, problems);
        }
        for (k, o) in overrides.iter().enumerate() {
            if o.node == prefix && !o.param.contains('.') {
                used_overrides[k] = true;
                let origin = if o.from_jobs_file {
                    ParamOrigin::Jobs(o.arg.clone())
                } else {
                    ParamOrigin::CommandLine(o.arg.clone())
                };
                // A bare path (`--set look.png=out/a.png`) is a string; a RON value is itself.
                let text = if ron::from_str::<ron::Value>(&o.value).is_ok() {
                    o.value.clone()
                } else {
                    ron::to_string(&o.value).unwrap_or_else(|_| o.value.clone())
                };
                set(RawParam { name: o.param.clone(), name_offset: None, text, origin }, problems);
            }
        }
        for i in &node.inputs {
            if !group.inputs.iter().any(|g| g.value == i.port.value) {
                let known: Vec<&str> = group.inputs.iter().map(|g| g.value.as_str()).collect();
                problems.push(
                    Diagnostic::new(format!(
                        "node `{prefix}`: group `{}` has no input `{}`",
                        group.name.value, i.port.value
                    ))
                    .at(Some(raw.locate(i.port.offset, i.port.len)))
                    .help(format!("its inputs: {}", if known.is_empty() { "none".into() } else { known.join(", ") })),
                );
            }
        }
        let inner: HashSet<&str> = group.nodes.iter().map(|n| n.name.value.as_str()).collect();
        let mut chain = chain;
        chain.push(group.name.value.clone());
        for member in &group.nodes {
            let mut n = member.clone();
            n.name.value = format!("{prefix}/{}", member.name.value);
            n.group = Some(prefix.clone());
            for inp in &mut n.inputs {
                let (src, port) = match inp.source.value.split_once('.') {
                    Some((s, p)) => (s.to_string(), Some(p.to_string())),
                    None => (inp.source.value.clone(), None),
                };
                if src == INPUT {
                    let want = port.unwrap_or_default();
                    match node.inputs.iter().find(|i| i.port.value == want) {
                        Some(outer) => inp.source = outer.source.clone(),
                        None => problems.push(
                            Diagnostic::new(format!(
                                "node `{prefix}` uses group `{}`, which needs its input `{want}`",
                                group.name.value
                            ))
                            .at(Some(raw.locate(node.name.offset, node.name.len)))
                            .also_at(raw.locate(inp.source.offset, inp.source.len), "read here in the group"),
                        ),
                    }
                } else if inner.contains(src.as_str()) {
                    inp.source.value = format!("{prefix}/{}", inp.source.value);
                } else {
                    problems.push(
                        Diagnostic::new(format!(
                            "group `{}`: node `{}` reads `{}`, which is not one of the group's nodes",
                            group.name.value, member.name.value, inp.source.value
                        ))
                        .at(Some(raw.locate(inp.source.offset, inp.source.len)))
                        .help("inside a group, nodes read each other, or the group's inputs as `input.NAME`"),
                    );
                }
            }
            for p in &mut n.params {
                match fill_params(&p.text, &values) {
                    Ok(text) => p.text = text,
                    Err((at, name)) => {
                        let location = match p.origin {
                            ParamOrigin::File(off) => Some(raw.locate(off + at, name.len() + 9)),
                            _ => None,
                        };
                        let known: Vec<&str> = values.iter().map(|v| v.name.as_str()).collect();
                        problems.push(
                            Diagnostic::new(format!(
                                "group `{}`: `Param(\"{name}\")` names no parameter of the group",
                                group.name.value
                            ))
                            .at(location)
                            .help(format!("its parameters: {}; declare it in the group's `params`", known.join(", "))),
                        );
                    }
                }
            }
            work.push_back((n, chain.clone()));
        }
        let outputs = group
            .outputs
            .iter()
            .map(|(name, target)| (name.value.clone(), format!("{prefix}/{}", target.value)))
            .collect();
        uses.insert(prefix, Use { group: group.name.value.clone(), outputs });
    }
    // References to a group's node read the inner output they name.
    for n in &mut out {
        for inp in &mut n.inputs {
            for _ in 0..MAX_DEPTH {
                let (src, port) = match inp.source.value.split_once('.') {
                    Some((s, p)) => (s, Some(p)),
                    None => (inp.source.value.as_str(), None),
                };
                let Some(used) = uses.get(src) else { break };
                let names: Vec<&str> = used.outputs.iter().map(|(n, _)| n.as_str()).collect();
                let target = match port {
                    Some(p) => used.outputs.iter().find(|(name, _)| name == p).map(|(_, t)| t.clone()),
                    None if used.outputs.len() == 1 => Some(used.outputs[0].1.clone()),
                    None => None,
                };
                match target {
                    Some(t) => inp.source.value = t,
                    None => {
                        let what = match port {
                            Some(p) => format!("has no output `{p}`"),
                            None => "has several outputs".to_string(),
                        };
                        problems.push(
                            Diagnostic::new(format!(
                                "node `{}` reads `{}`: group `{}` {what}",
                                n.name.value, inp.source.value, used.group
                            ))
                            .at(Some(raw.locate(inp.source.offset, inp.source.len)))
                            .help(format!(
                                "its outputs: {}",
                                if names.is_empty() { "none".into() } else { names.join(", ") }
                            )),
                        );
                        break;
                    }
                }
            }
        }
    }
    // `--set USE.NODE.PARAM` reaches an inner node's own parameter.
    for o in overrides.iter_mut() {
        if uses.contains_key(&o.node)
            && let Some((path, param)) = o.param.rsplit_once('.')
        {
            o.node = format!("{}/{}", o.node, path.replace('.', "/"));
            o.param = param.to_string();
        }
    }
    let mut k = 0;
    overrides.retain(|_| {
        k += 1;
        !used_overrides[k - 1]
    });
    raw.nodes = out;
}

/// `text` with every `Param("NAME")` outside string literals replaced by the value of `NAME` in
/// `values`; `Err((offset, NAME))` for a name there is not.
fn fill_params(text: &str, values: &[RawParam]) -> Result<String, (usize, String)> {
    const OPEN: &str = "Param(\"";
    if !text.contains(OPEN) {
        return Ok(text.to_string());
    }
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    while let Some(k) = text[i..].find(OPEN) {
        let at = i + k;
        let preceded = at > 0 && (text.as_bytes()[at - 1].is_ascii_alphanumeric() || text.as_bytes()[at - 1] == b'_');
        let rest = &text[at + OPEN.len()..];
        let close = rest.find("\")");
        match close {
            Some(c) if !preceded => {
                let name = &rest[..c];
                let value = values.iter().find(|v| v.name == name).ok_or((at, name.to_string()))?;
                out.push_str(&text[i..at]);
                out.push_str(&value.text);
                i = at + OPEN.len() + c + 2;
            }
            _ => {
                out.push_str(&text[i..at + OPEN.len()]);
                i = at + OPEN.len();
            }
        }
    }
    out.push_str(&text[i..]);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn param(name: &str, text: &str) -> RawParam {
        RawParam { name: name.into(), name_offset: None, text: text.into(), origin: ParamOrigin::File(0) }
    }

    #[test]
    fn exposed_parameters_fill_their_places() {
        let values = [param("width", "2.5"), param("colour", "(1, 2, 3)")];
        assert_eq!(
            fill_params("[Width(Param(\"width\")), Colour(Param(\"colour\"))]", &values).unwrap(),
            "[Width(2.5), Colour((1, 2, 3))]"
        );
        assert_eq!(fill_params("MyParam(\"width\")", &values).unwrap(), "MyParam(\"width\")");
        assert_eq!(fill_params("[Width(Param(\"nope\"))]", &values).unwrap_err(), (7, "nope".to_string()));
    }
}
