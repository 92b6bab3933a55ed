//! Reading a graph file: RON text to [`RawGraph`], nodes and parameters still as located text.
//!
//! The file format (version 1; `fps` and `frames` optional, see [`super::frames`]):
//!
//! ```ron
//! (
//!     version: 1,
//!     fps: 24,
//!     frames: "0..12",
//!     nodes: {
//!         "scene":  (stage: "procedural", params: (seed: 1)),
//!         "camera": (stage: "camera", inputs: (scene: "scene"), params: (azimuth: 30.0)),
//!     },
//! )
//! ```
//!
//! and `groups: ["FILE", ...]` and `define: { "NAME": (...) }` for node groups
//! ([`super::groups`]; a file of groups only may leave out `nodes`), `test: (...)` for
//! `regionink test` ([`crate::snapshots`]).
//!
//! Each node is parsed on its own, so one broken node does not hide the problems of the others.
//! Parameters stay as raw RON text with their byte offsets until the stage parses them: that
//! keeps enum variants intact and lets every error point into the file.

use std::fmt;

use ron::value::RawValue;
use serde::Deserialize;
use serde::de::{self, Deserializer, MapAccess, Visitor};

use crate::diagnostics::{Diagnostic, Location, SourceFile};

/// The graph format version this build reads and writes.
pub const FORMAT_VERSION: u32 = 1;

/// A span of text at a byte offset in the graph file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Located<T> {
    /// The value.
    pub value: T,
    /// Byte offset in the file.
    pub offset: usize,
    /// Byte length of the marked text.
    pub len: usize,
}

/// Where a parameter's text came from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ParamOrigin {
    /// The graph file, at this byte offset of the value text.
    File(usize),
    /// A `--set` argument (the whole argument).
    CommandLine(String),
    /// A `set` entry of a jobs file (`regionink batch`), described for messages. Unlike a
    /// `--set`, it is not the user's own word: its paths are held to the graph's folder.
    Jobs(String),
}

/// One parameter as written: `name: value`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RawParam {
    /// Parameter name.
    pub name: String,
    /// Byte offset of the name in the file, when it came from the file.
    pub name_offset: Option<usize>,
    /// The value as RON text.
    pub text: String,
    /// Where the value came from.
    pub origin: ParamOrigin,
}

/// One input connection as written: `port: "node.port"`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RawInput {
    /// The input port of this node.
    pub port: Located<String>,
    /// The reference, `node` or `node.port`.
    pub source: Located<String>,
}

/// One node as written.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RawNode {
    /// The node's name (the map key), located.
    pub name: Located<String>,
    /// The stage name, when the node gives one.
    pub stage: Option<Located<String>>,
    /// Input connections.
    pub inputs: Vec<RawInput>,
    /// Parameters in file order.
    pub params: Vec<RawParam>,
    /// Byte offset of the node's declaration `( ... )`.
    pub decl_offset: usize,
    /// The node use it was expanded from, for a node inside a group (its name is then
    /// `USE/INNER`, its offsets in the group's file).
    pub group: Option<String>,
}

/// A parsed graph file: structure checked, stages and types not yet.
#[derive(Clone, Debug)]
pub struct RawGraph {
    /// The file's text.
    pub source: SourceFile,
    /// Nodes in file order (duplicates kept, so they can be reported).
    pub nodes: Vec<RawNode>,
    /// `fps: 24`: frames per second of the graph's sequence, as written.
    pub fps: Option<Located<f64>>,
    /// `frames: "0..12"`: the frames `run` draws when the command line does not say.
    pub frames: Option<Located<String>>,
    /// `groups: ["looks/sketchy.ron"]`: files whose groups this file uses (relative to it).
    pub group_files: Vec<Located<String>>,
    /// `define: { "name": (...) }`: the groups this file defines.
    pub definitions: Vec<RawGroup>,
    /// The other files whose text spans are located here (the group files loaded), each at its
    /// base: an offset at or past a base (and below the next) is that file's, shifted.
    pub extra: Vec<(usize, SourceFile)>,
    /// The group files read for it (what watch mode watches besides the graph).
    pub loaded: Vec<std::path::PathBuf>,
    /// `test: (nodes: [...], ...)`: what `regionink test` snapshots, as written.
    pub test: Option<Located<String>>,
}

impl RawGraph {
    /// The location of a byte span of the file, or of a group file loaded with it.
    pub fn locate(&self, offset: usize, len: usize) -> Location {
        match self.extra.iter().rev().find(|(base, _)| offset >= *base) {
            Some((base, source)) => source.locate(offset - base, len),
            None => self.source.locate(offset, len),
        }
    }

    /// The offset past every text this graph locates into (where the next file loaded goes).
    pub fn located_end(&self) -> usize {
        self.extra.last().map_or(self.source.text.len(), |(base, s)| base + s.text.len()) + 1
    }
}

/// A group as its file defines it: a sub-graph with named inputs, outputs and exposed
/// parameters (see [`super::groups`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RawGroup {
    /// Its name, the stage name nodes use it by.
    pub name: Located<String>,
    /// What it does (`doc: "..."`), for `regionink nodes --groups`.
    pub doc: String,
    /// Its input ports, which its nodes read as `input.NAME`.
    pub inputs: Vec<Located<String>>,
    /// Its outputs: name and the inner `node.port` it is.
    pub outputs: Vec<(Located<String>, Located<String>)>,
    /// Its exposed parameters with their default values (its nodes read them as `Param("NAME")`).
    pub params: Vec<RawParam>,
    /// Its nodes.
    pub nodes: Vec<RawNode>,
    /// The file it is defined in.
    pub file: std::path::PathBuf,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, rename = "Graph")]
struct TopLevel<'a> {
    #[serde(default)]
    version: Option<u32>,
    #[serde(borrow, default)]
    nodes: Option<Entries<'a>>,
    #[serde(borrow, default)]
    fps: Option<&'a RawValue>,
    #[serde(borrow, default)]
    frames: Option<&'a RawValue>,
    #[serde(borrow, default)]
    groups: Option<&'a RawValue>,
    #[serde(borrow, default)]
    define: Option<Entries<'a>>,
    #[serde(borrow, default)]
    test: Option<&'a RawValue>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, rename = "Group")]
struct GroupDecl<'a> {
    #[serde(borrow, default)]
    doc: Option<&'a RawValue>,
    #[serde(borrow, default)]
    inputs: Option<&'a RawValue>,
    #[serde(borrow, default)]
    outputs: Option<&'a RawValue>,
    #[serde(borrow, default)]
    params: Option<&'a RawValue>,
    #[serde(borrow, default)]
    nodes: Option<&'a RawValue>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, rename = "Node")]
struct NodeDecl<'a> {
    #[serde(borrow, default)]
    stage: Option<&'a RawValue>,
    #[serde(borrow, default)]
    inputs: Option<&'a RawValue>,
    #[serde(borrow, default)]
    params: Option<&'a RawValue>,
}

/// An ordered list of `key: raw value` pairs, from a RON map `{ "k": v }` or struct `(k: v)`.
struct Entries<'a>(Vec<(String, &'a RawValue)>);

impl<'de: 'a, 'a> Deserialize<'de> for Entries<'a> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct V<'a>(std::marker::PhantomData<&'a ()>);
        impl<'de: 'a, 'a> Visitor<'de> for V<'a> {
            type Value = Entries<'a>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a map `{ \"name\": value, ... }` or a struct `(name: value, ...)`")
            }
            fn visit_unit<E: de::Error>(self) -> Result<Self::Value, E> {
                Ok(Entries(Vec::new()))
            }
            fn visit_seq<A: de::SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
                // `()` can arrive as an empty tuple.
                if seq.next_element::<de::IgnoredAny>()?.is_some() {
                    return Err(de::Error::custom("expected `name: value` pairs, found a list"));
                }
                Ok(Entries(Vec::new()))
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
                let mut out = Vec::new();
                while let Some(key) = map.next_key::<String>()? {
                    let value: &'a RawValue = map.next_value()?;
                    out.push((key, value));
                }
                Ok(Entries(out))
            }
        }
        deserializer.deserialize_any(V(std::marker::PhantomData))
    }
}

/// RON as graph files are read: `Option` fields need no `Some(...)`.
pub fn ron_options() -> ron::Options {
    ron::Options::default().with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME)
}

/// Byte offset of `sub` within `whole`, when `sub` is a slice of it.
fn offset_in(whole: &str, sub: &str) -> usize {
    let start = whole.as_ptr() as usize;
    let p = sub.as_ptr() as usize;
    if p >= start && p + sub.len() <= start + whole.len() { p - start } else { 0 }
}

/// The trimmed text of a raw value and its offset in the file.
fn located_text(whole: &str, raw: &RawValue) -> (String, usize) {
    let t = raw.trim().get_ron();
    (t.to_string(), offset_in(whole, t))
}

/// Turns a RON error inside `sub` (a slice of the file) into a located diagnostic.
pub(crate) fn ron_error_in(
    source: &SourceFile,
    sub_offset: usize,
    sub: &str,
    err: &ron::error::SpannedError,
    what: &str,
) -> Diagnostic {
    let local = SourceFile { path: source.path.clone(), text: sub.to_string() };
    let within = local.offset_of_line_col(err.span.start.line, err.span.start.col);
    Diagnostic::new(format!("{what}: {}", err.code)).at(Some(source.locate(sub_offset + within, 1)))
}

/// Parses graph text. Returns the raw graph with the problems found so far (validation goes on
/// to find the rest), or only problems when the text cannot be read as a graph at all.
pub fn parse(mut source: SourceFile) -> Result<(RawGraph, Vec<Diagnostic>), Vec<Diagnostic>> {
    if let Some(rest) = source.text.strip_prefix('\u{feff}') {
        source.text = rest.to_string();
    }
    let text = source.text.as_str();
    if text.trim().is_empty() {
        return Err(vec![Diagnostic::new(format!("{} is empty", source.path.display())).help(format!(
            "a graph file is `(version: {FORMAT_VERSION}, nodes: {{ ... }})`; see graphs/default.ron"
        ))]);
    }
    let top: TopLevel = match ron_options().from_str(text) {
        Ok(t) => t,
        Err(e) => {
            let what = match e.code {
                // ron's own text speaks to programmers (options, serde_stacker).
                ron::Error::ExceededRecursionLimit => "values nested too deeply (lists or tuples inside one \
                                                       another more than 128 levels)"
                    .to_string(),
                code => code.to_string(),
            };
            let d = Diagnostic::new(format!("invalid RON: {what}"))
                .at(Some(source.locate_line_col(e.span.start.line, e.span.start.col)))
                .help(format!("a graph file is `(version: {FORMAT_VERSION}, nodes: {{ \"name\": (stage: \"...\", inputs: (...), params: (...)), ... }})`"));
            return Err(vec![d]);
        }
    };
    let mut problems = Vec::new();
    match top.version {
        None => problems.push(
            Diagnostic::new("the graph file has no `version`")
                .at(Some(source.locate(0, 1)))
                .help(format!("add `version: {FORMAT_VERSION},` as the first field")),
        ),
        Some(v) if v != FORMAT_VERSION => {
            let off = text.find("version").unwrap_or(0);
            problems.push(
                Diagnostic::new(format!("unsupported graph format version {v}"))
                    .at(Some(source.locate(off, "version".len())))
                    .note(format!("this regionink reads version {FORMAT_VERSION}")),
            );
        }
        Some(_) => {}
    }
    let entries = match top.nodes {
        Some(entries) => entries,
        // A file of groups only.
        None if top.define.is_some() => Entries(Vec::new()),
        None => {
            problems.push(Diagnostic::new("the graph file has no `nodes`").at(Some(source.locate(0, 1))));
            return Err(problems);
        }
    };
    let mut fps = None;
    if let Some(raw) = top.fps {
        let (t, off) = located_text(text, raw);
        match raw.into_rust::<f64>() {
            Ok(v) if v.is_finite() && v > 0.0 => fps = Some(Located { value: v, offset: off, len: t.len() }),
            _ => problems.push(
                Diagnostic::new(format!("`fps` must be a positive number of frames per second, not `{t}`"))
                    .at(Some(source.locate(off, t.len().max(1))))
                    .help("e.g. `fps: 24,` (the default) or `fps: 30,`"),
            ),
        }
    }
    let mut frames = None;
    if let Some(raw) = top.frames {
        let (t, off) = located_text(text, raw);
        match raw.into_rust::<String>().map_err(|e| e.to_string()).and_then(|r| {
            crate::graph::frames::FrameRange::parse(&r)?;
            Ok(r)
        }) {
            Ok(r) => frames = Some(Located { value: r, offset: off, len: t.len() }),
            Err(why) => problems.push(
                Diagnostic::new(format!("`frames` must be a frame range as a string, \"A..B\" or \"N\": {why}"))
                    .at(Some(source.locate(off, t.len().max(1))))
                    .help("e.g. `frames: \"0..12\",` draws frames 0 to 11"),
            ),
        }
    }

    let mut group_files = Vec::new();
    if let Some(raw) = top.groups {
        let (t, off) = located_text(text, raw);
        match ron::from_str::<Vec<&RawValue>>(raw.get_ron()) {
            Ok(list) => {
                for r in list {
                    let (t, off) = located_text(text, r);
                    match r.into_rust::<String>() {
                        Ok(path) => group_files.push(Located { value: path, offset: off, len: t.len() }),
                        Err(_) => problems.push(
                            Diagnostic::new(format!("`groups` lists files: `{t}` is not a path in quotes"))
                                .at(Some(source.locate(off, t.len().max(1)))),
                        ),
                    }
                }
            }
            Err(_) => problems.push(
                Diagnostic::new(format!("`groups` must be a list of files, not `{t}`"))
                    .at(Some(source.locate(off, t.len().max(1))))
                    .help("e.g. `groups: [\"looks/sketchy.ron\"],` (relative to this file)"),
            ),
        }
    }
    let definitions = match top.define {
        Some(defs) => parse_groups(&source, defs, &mut problems),
        None => Vec::new(),
    };
    let test = top.test.map(|raw| {
        let (t, off) = located_text(text, raw);
        Located { len: t.len(), value: t, offset: off }
    });
    let nodes = parse_nodes(&source, entries, &mut problems);
    let extra = Vec::new();
    Ok((RawGraph { source, nodes, fps, frames, group_files, definitions, extra, loaded: Vec::new(), test }, problems))
}

/// The groups of a `define` map.
fn parse_groups(source: &SourceFile, defs: Entries, problems: &mut Vec<Diagnostic>) -> Vec<RawGroup> {
    let text = source.text.as_str();
    let mut out = Vec::new();
    for (name, raw) in defs.0 {
        let (_, decl_offset) = located_text(text, raw);
        let quoted = format!("\"{name}\"");
        let name_offset = text[..decl_offset].rfind(&quoted).unwrap_or(decl_offset);
        let name_loc = Located { value: name.clone(), offset: name_offset, len: quoted.len() };
        let decl: GroupDecl = match ron_options().from_str(raw.get_ron()) {
            Ok(d) => d,
            Err(e) => {
                let raw_off = offset_in(text, raw.get_ron());
                problems.push(ron_error_in(source, raw_off, raw.get_ron(), &e, &format!("group `{name}`")));
                continue;
            }
        };
        let mut group = RawGroup {
            name: name_loc,
            doc: String::new(),
            inputs: Vec::new(),
            outputs: Vec::new(),
            params: Vec::new(),
            nodes: Vec::new(),
            file: source.path.clone(),
        };
        let strings = |raw: &RawValue, what: &str, problems: &mut Vec<Diagnostic>| -> Vec<Located<String>> {
            let (t, off) = located_text(text, raw);
            match ron::from_str::<Vec<&RawValue>>(raw.get_ron()) {
                Ok(list) => list
                    .into_iter()
                    .filter_map(|r| {
                        let (t, off) = located_text(text, r);
                        r.into_rust::<String>().ok().map(|v| Located { value: v, offset: off, len: t.len() })
                    })
                    .collect(),
                Err(_) => {
                    problems.push(
                        Diagnostic::new(format!("group `{name}`: `{what}` must be a list of names, not `{t}`"))
                            .at(Some(source.locate(off, t.len().max(1)))),
                    );
                    Vec::new()
                }
            }
        };
        if let Some(raw) = decl.doc {
            group.doc = raw.into_rust::<String>().unwrap_or_default();
        }
        if let Some(raw) = decl.inputs {
            group.inputs = strings(raw, "inputs", problems);
        }
        if let Some(raw) = decl.outputs {
            match ron::from_str::<Entries>(raw.get_ron()) {
                Ok(entries) => {
                    for (port, r) in entries.0 {
                        let (t, off) = located_text(text, r);
                        let port_off = text[..off].rfind(port.as_str()).unwrap_or(off);
                        match r.into_rust::<String>() {
                            Ok(v) => group.outputs.push((
                                Located { value: port.clone(), offset: port_off, len: port.len() },
                                Located { value: v, offset: off, len: t.len() },
                            )),
                            Err(_) => problems.push(
                                Diagnostic::new(format!(
                                    "group `{name}`: output `{port}` must name one of its nodes' outputs, \"node.port\""
                                ))
                                .at(Some(source.locate(off, t.len()))),
                            ),
                        }
                    }
                }
                Err(e) => {
                    let raw_off = offset_in(text, raw.get_ron());
                    problems.push(ron_error_in(
                        source,
                        raw_off,
                        raw.get_ron(),
                        &e,
                        &format!("group `{name}`: outputs"),
                    ));
                }
            }
        }
        if let Some(raw) = decl.params {
            group.params = parse_params(source, raw, &format!("group `{name}`"), problems);
        }
        match decl.nodes.map(|raw| ron::from_str::<Entries>(raw.get_ron()).map_err(|e| (raw, e))) {
            Some(Ok(entries)) => group.nodes = parse_nodes(source, entries, problems),
            Some(Err((raw, e))) => {
                let raw_off = offset_in(text, raw.get_ron());
                problems.push(ron_error_in(source, raw_off, raw.get_ron(), &e, &format!("group `{name}`: nodes")));
            }
            None => problems.push(
                Diagnostic::new(format!("group `{name}` has no `nodes`")).at(Some(source.locate(decl_offset, 1))),
            ),
        }
        out.push(group);
    }
    out
}

/// `(name: value, ...)` as located parameters.
fn parse_params(source: &SourceFile, raw: &RawValue, what: &str, problems: &mut Vec<Diagnostic>) -> Vec<RawParam> {
    let text = source.text.as_str();
    match ron::from_str::<Entries>(raw.get_ron()) {
        Ok(entries) => entries
            .0
            .into_iter()
            .map(|(param, r)| {
                let (t, off) = located_text(text, r);
                let name_offset = text[..off].rfind(param.as_str());
                RawParam { name: param, name_offset, text: t, origin: ParamOrigin::File(off) }
            })
            .collect(),
        Err(e) => {
            let raw_off = offset_in(text, raw.get_ron());
            problems.push(ron_error_in(source, raw_off, raw.get_ron(), &e, &format!("{what}: params")));
            Vec::new()
        }
    }
}

/// The nodes of a `nodes` map, each parsed on its own.
fn parse_nodes(source: &SourceFile, entries: Entries, problems: &mut Vec<Diagnostic>) -> Vec<RawNode> {
    let text = source.text.as_str();
    let mut nodes = Vec::new();
    for (name, raw) in entries.0 {
        let (decl_text, decl_offset) = located_text(text, raw);
        // The key sits before the declaration: find `"name"` closest before it.
        let quoted = format!("\"{name}\"");
        let name_offset = text[..decl_offset].rfind(&quoted).map_or(decl_offset, |i| i);
        let name_loc = Located { value: name.clone(), offset: name_offset, len: quoted.len() };
        let decl: NodeDecl = match ron_options().from_str(raw.get_ron()) {
            Ok(d) => d,
            Err(e) => {
                let raw_off = offset_in(text, raw.get_ron());
                problems.push(ron_error_in(source, raw_off, raw.get_ron(), &e, &format!("node `{name}`")));
                // Kept without a stage, so inputs naming it are not reported as missing nodes.
                nodes.push(RawNode {
                    name: name_loc,
                    stage: None,
                    inputs: Vec::new(),
                    params: Vec::new(),
                    decl_offset,
                    group: None,
                });
                continue;
            }
        };
        let _ = decl_text;
        let mut node =
            RawNode { name: name_loc, stage: None, inputs: Vec::new(), params: Vec::new(), decl_offset, group: None };
        match decl.stage {
            None => problems.push(
                Diagnostic::new(format!("node `{name}` has no `stage`"))
                    .at(Some(source.locate(decl_offset, 1)))
                    .help("add `stage: \"...\"`; `regionink nodes` lists the stages"),
            ),
            Some(raw) => {
                let (t, off) = located_text(text, raw);
                match raw.into_rust::<String>() {
                    Ok(s) => node.stage = Some(Located { value: s, offset: off, len: t.len() }),
                    Err(_) => problems.push(
                        Diagnostic::new(format!("node `{name}`: `stage` must be a string, e.g. \"load_mesh\""))
                            .at(Some(source.locate(off, t.len()))),
                    ),
                }
            }
        }
        if let Some(raw) = decl.inputs {
            match ron::from_str::<Entries>(raw.get_ron()) {
                Ok(entries) => {
                    for (port, r) in entries.0 {
                        let (t, off) = located_text(text, r);
                        let port_off = text[..off].rfind(port.as_str()).unwrap_or(off);
                        match r.into_rust::<String>() {
                            Ok(s) => node.inputs.push(RawInput {
                                port: Located { value: port.clone(), offset: port_off, len: port.len() },
                                source: Located { value: s, offset: off, len: t.len() },
                            }),
                            Err(_) => problems.push(
                                Diagnostic::new(format!(
                                    "node `{name}`: input `{port}` must name a source as a string, \"node\" or \"node.port\""
                                ))
                                .at(Some(source.locate(off, t.len()))),
                            ),
                        }
                    }
                }
                Err(e) => {
                    let raw_off = offset_in(text, raw.get_ron());
                    problems.push(ron_error_in(source, raw_off, raw.get_ron(), &e, &format!("node `{name}`: inputs")));
                }
            }
        }
        if let Some(raw) = decl.params {
            node.params = parse_params(source, raw, &format!("node `{name}`"), problems);
        }
        nodes.push(node);
    }
    nodes
}

/// Parses `(k: v, ...)` or `{ "k": v }` into `(key, value text)` pairs, in order.
pub fn parse_entries(text: &str) -> Result<Vec<(String, String)>, ron::error::SpannedError> {
    let entries: Entries = ron::from_str(text)?;
    Ok(entries.0.into_iter().map(|(k, v)| (k, v.trim().get_ron().to_string())).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn src(text: &str) -> SourceFile {
        SourceFile { path: "t.ron".into(), text: text.into() }
    }

    #[test]
    fn parses_nodes_inputs_and_params_with_offsets() {
        let text = r#"(
    version: 1,
    nodes: {
        "a": (stage: "procedural", params: (seed: 7, mode: Orbit(x: 1))),
        "b": (stage: "camera", inputs: (scene: "a.scene"), params: ()),
        "c": (stage: "write_png", inputs: { "image": "b" }),
    },
)"#;
        let (g, problems) = parse(src(text)).unwrap();
        assert!(problems.is_empty());
        assert_eq!(g.nodes.len(), 3);
        let a = &g.nodes[0];
        assert_eq!(a.name.value, "a");
        assert_eq!(&text[a.name.offset..a.name.offset + a.name.len], "\"a\"");
        assert_eq!(a.stage.as_ref().unwrap().value, "procedural");
        assert_eq!(a.params.len(), 2);
        assert_eq!(a.params[1].text, "Orbit(x: 1)");
        let ParamOrigin::File(off) = a.params[1].origin else { panic!() };
        assert_eq!(&text[off..off + 5], "Orbit");
        assert_eq!(g.nodes[1].inputs[0].source.value, "a.scene");
        assert_eq!(g.nodes[1].inputs[0].port.value, "scene");
        assert!(g.nodes[1].params.is_empty());
        assert_eq!(g.nodes[2].inputs[0].port.value, "image");
    }

    #[test]
    fn syntax_error_is_located() {
        let text = "(\n  version: 1,\n  nodes: {\n    \"a\": (stage: \"x\" params: ()),\n  },\n)";
        let errs = parse(src(text)).unwrap_err();
        assert_eq!(errs.len(), 1);
        let Some(Location::File { line, .. }) = errs[0].location.as_deref() else { panic!("{:?}", errs[0]) };
        assert_eq!(*line, 4, "{}", errs[0]);
    }

    #[test]
    fn missing_version_and_missing_stage_are_both_reported() {
        let text = "(nodes: { \"a\": (params: ()), \"b\": (stage: 3) })";
        let (_, errs) = parse(src(text)).unwrap();
        let msgs: Vec<_> = errs.iter().map(|d| d.message.clone()).collect();
        assert_eq!(msgs.len(), 3, "{msgs:?}");
        assert!(msgs[0].contains("version"));
        assert!(msgs[1].contains("no `stage`"));
        assert!(msgs[2].contains("must be a string"));
    }
}
