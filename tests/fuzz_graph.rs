//! Fuzz-style property tests of graph loading (`graph::load` / `graph::load_text`: RON parsing,
//! then validation against the built-in registry, `--set` overrides included), the path every
//! CLI command takes. Inputs: arbitrary text and RON token soups; the real graph files of
//! `graphs/` and `tests/graphs/` with bytes flipped, cut, deleted, duplicated and RON tokens
//! inserted; and generated graphs of real stages with random wiring and random parameter values.
//! Loading must give `Ok` or `Err` (diagnostics), never panic.
//!
//! Cases: `REGIONINK_FUZZ_CASES` per test (defaults below, ~26 s for the file in the dev profile
//! on two busy cores); the seed is fixed (`REGIONINK_FUZZ_SEED` picks another), and no failure file
//! is written: a crash found here becomes an explicit unit test next to the fixed code.
//!
//! ```text
//! REGIONINK_FUZZ_CASES=100000 cargo test --release --test fuzz_graph -- --nocapture
//! ```

use regionink::trust::Permissions;
use std::path::{Path, PathBuf};

use proptest::prelude::*;
use proptest::sample::{Index, select};
use regionink::diagnostics::SourceFile;
use regionink::graph::{self, Override};
use regionink_core::Registry;

#[path = "common/fuzz.rs"]
mod fuzz;
use fuzz::{Tally, runner};

/// Ok / Err counts, printed at the end (`--nocapture`).
#[derive(Default)]
struct Counts {
    tally: Tally,
}

impl Counts {
    fn record(&self, r: &Result<graph::Graph, regionink::diagnostics::Diagnostics>) -> Result<(), TestCaseError> {
        self.tally.count(r);
        match r {
            Ok(g) => {
                // What `check`, `graph` and `run` do next with a loaded graph.
                let sinks = g.sinks();
                prop_assert!(g.ancestors(&sinks).len() <= g.nodes.len());
                prop_assert!(g.to_dot().starts_with("digraph"));
            }
            Err(d) => {
                prop_assert!(!d.0.is_empty(), "an error with no diagnostic");
                // Rendering the diagnostics (carets, line text) must not panic either.
                prop_assert!(!d.to_string().is_empty());
            }
        }
        Ok(())
    }

    fn report(&self, name: &str, cases: u32, start: std::time::Instant) {
        self.tally.report(name, cases, start, "");
    }
}

fn load_text(
    registry: &Registry,
    text: &str,
    overrides: &[Override],
) -> Result<graph::Graph, regionink::diagnostics::Diagnostics> {
    let source = SourceFile { path: PathBuf::from("fuzz.ron"), text: text.to_string() };
    graph::load_text(source, Path::new("/nonexistent/fuzz"), registry, overrides, &Permissions::none())
}

/// What the registry offers, for generating plausible graphs.
struct Vocabulary {
    stages: Vec<String>,
    /// Per stage: parameter names with their default RON text.
    params: Vec<Vec<(String, String)>>,
    /// Per stage: input and output port names (for default parameters).
    inputs: Vec<Vec<String>>,
    outputs: Vec<Vec<String>>,
    /// Every identifier in the default parameter texts (enum variants, struct names).
    idents: Vec<String>,
    /// Every parameter name of every stage.
    param_names: Vec<String>,
}

fn vocabulary(registry: &Registry) -> Vocabulary {
    let mut v = Vocabulary {
        stages: Vec::new(),
        params: Vec::new(),
        inputs: Vec::new(),
        outputs: Vec::new(),
        idents: Vec::new(),
        param_names: Vec::new(),
    };
    let mut names = registry.names();
    names.sort_unstable();
    for name in names {
        let stage = registry.get(name).unwrap();
        let defaults = graph::default_params(stage.as_ref());
        let parsed = stage.parse_params("()").ok();
        v.inputs.push(parsed.as_ref().map_or_else(Vec::new, |p| stage.inputs(p).into_iter().map(|s| s.name).collect()));
        v.outputs
            .push(parsed.as_ref().map_or_else(Vec::new, |p| stage.outputs(p).into_iter().map(|s| s.name).collect()));
        for (k, text) in &defaults {
            v.param_names.push(k.clone());
            let mut word = String::new();
            for c in text.chars().chain([' ']) {
                if c.is_ascii_alphanumeric() || c == '_' {
                    word.push(c);
                } else {
                    if word.starts_with(|c: char| c.is_ascii_uppercase()) {
                        v.idents.push(std::mem::take(&mut word));
                    }
                    word.clear();
                }
            }
        }
        v.stages.push(name.to_string());
        v.params.push(defaults);
    }
    for extra in ["None", "Some", "true", "false", "Image", "Lines", "Scene", "Json", "Ron", "Foo", "inf", "NaN"] {
        v.idents.push(extra.to_string());
    }
    v.idents.sort();
    v.idents.dedup();
    v.param_names.sort();
    v.param_names.dedup();
    v
}

/// Every `.ron` file under the graph folders: the seeds of the mutation test.
fn seed_files() -> Vec<(String, Vec<u8>)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut out = Vec::new();
    for dir in ["graphs", "tests/graphs", "tests/graphs/invalid"] {
        let Ok(entries) = std::fs::read_dir(root.join(dir)) else { continue };
        let mut paths: Vec<PathBuf> = entries.flatten().map(|e| e.path()).collect();
        paths.sort();
        for p in paths {
            if p.extension().is_some_and(|e| e == "ron") {
                out.push((p.display().to_string(), std::fs::read(&p).unwrap()));
            }
        }
    }
    assert!(out.len() >= 10, "expected the graph files of graphs/ and tests/graphs/");
    out
}

/// RON-ish tokens: structure, keys of the format, literals at the edges of their types.
const TOKENS: &[&str] = &[
    "(",
    ")",
    "{",
    "}",
    "[",
    "]",
    ":",
    ",",
    ",",
    " ",
    "\n",
    "\t",
    "\r\n",
    "\"",
    "\\",
    "'",
    "#",
    "//",
    "/*",
    "*/",
    "version",
    "version: 1,",
    "version: 2,",
    "version: -1,",
    "version: 4294967296,",
    "nodes",
    "nodes: {",
    "stage",
    "stage: \"camera\"",
    "inputs",
    "inputs: (scene: \"scene\")",
    "params",
    "params: ()",
    "\"scene\"",
    "\"a.b\"",
    "\"\"",
    "\"scene.scene\"",
    "\"..\"",
    "\".\"",
    "\"\\u{0}\"",
    "\"é\"",
    "é",
    "→",
    "\u{feff}",
    "\u{0}",
    "0",
    "1",
    "-1",
    "1.5",
    "-0.0",
    "1e309",
    "-1e309",
    "NaN",
    "inf",
    "-inf",
    "18446744073709551616",
    "-9223372036854775809",
    "0x10",
    "0b2",
    "1_000",
    ".5",
    "5.",
    "true",
    "false",
    "None",
    "Some(",
    "Some(1)",
    "()",
    "(())",
    "[]",
    "{}",
    "r#\"x\"#",
    "'c'",
    "b\"x\"",
    "Orbit",
    "Transferred",
    "Smooth(radius: 2.0)",
    "#![enable(implicit_some)]",
    "\"path\"",
    "path: \"m.obj\"",
    "path: \"\"",
    "width: 0",
    "height: 4294967295",
    "fov: -5.0",
    "seed: \"one\"",
];

fn token_soup() -> impl Strategy<Value = String> {
    prop::collection::vec(select(TOKENS), 0..80).prop_map(|t| t.concat())
}

/// One edit of a file's bytes.
#[derive(Clone, Debug)]
enum Mutation {
    Flip(Index, u8),
    Truncate(Index),
    Delete(Index, usize),
    Insert(Index, &'static str),
    Duplicate(Index, usize, Index),
    /// Replaces the number (or word) starting at a position with a token.
    Replace(Index, &'static str),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        3 => (any::<Index>(), 1u8..=255).prop_map(|(i, x)| Mutation::Flip(i, x)),
        1 => any::<Index>().prop_map(Mutation::Truncate),
        2 => (any::<Index>(), 1usize..40).prop_map(|(i, n)| Mutation::Delete(i, n)),
        4 => (any::<Index>(), select(TOKENS)).prop_map(|(i, t)| Mutation::Insert(i, t)),
        1 => (any::<Index>(), 1usize..200, any::<Index>()).prop_map(|(i, n, j)| Mutation::Duplicate(i, n, j)),
        3 => (any::<Index>(), select(TOKENS)).prop_map(|(i, t)| Mutation::Replace(i, t)),
    ]
}

fn apply(bytes: &mut Vec<u8>, m: &Mutation) {
    if bytes.is_empty() {
        if let Mutation::Insert(_, t) | Mutation::Replace(_, t) = m {
            bytes.extend_from_slice(t.as_bytes());
        }
        return;
    }
    let n = bytes.len();
    match m {
        Mutation::Flip(i, x) => bytes[i.index(n)] ^= x,
        Mutation::Truncate(i) => bytes.truncate(i.index(n)),
        Mutation::Delete(i, len) => {
            let a = i.index(n);
            bytes.drain(a..(a + len).min(n));
        }
        Mutation::Insert(i, t) => {
            let a = i.index(n + 1);
            bytes.splice(a..a, t.bytes());
        }
        Mutation::Duplicate(i, len, j) => {
            let a = i.index(n);
            let piece = bytes[a..(a + len).min(n)].to_vec();
            let b = j.index(n + 1);
            bytes.splice(b..b, piece);
        }
        Mutation::Replace(i, t) => {
            let a = i.index(n);
            let word = |c: &u8| c.is_ascii_alphanumeric() || matches!(c, b'.' | b'_' | b'-');
            let end = a + bytes[a..].iter().take_while(|c| word(c)).count().max(1);
            bytes.splice(a..end, t.bytes());
        }
    }
}

/// A RON value: literals at the edges of their types, and nested structures of them.
fn ron_value(v: &Vocabulary) -> impl Strategy<Value = String> + use<> {
    let idents = v.idents.clone();
    let names = v.param_names.clone();
    let leaf = prop_oneof![
        select(vec![
            "0",
            "1",
            "-1",
            "2",
            "3",
            "255",
            "256",
            "65536",
            "4294967295",
            "4294967296",
            "-2147483649",
            "9223372036854775807",
            "18446744073709551615",
            "18446744073709551616",
            "0.0",
            "-0.0",
            "0.5",
            "1.0",
            "2.5",
            "35.0",
            "1e-320",
            "1e38",
            "3.5e38",
            "1e308",
            "1e309",
            "-1e309",
            "NaN",
            "inf",
            "-inf",
            "true",
            "false",
            "()",
            "None",
            "'c'",
            "\"\"",
            "\" \"",
            "\"a\"",
            "\"m.obj\"",
            "\"m.GLB\"",
            "\"m.stl\"",
            "\"../up.obj\"",
            "\"/abs/m.gltf\"",
            "\"dir/\"",
            "\"out/x.png\"",
            "\"out/x.svg\"",
            "\"{manifest}\"",
            "\"{in:image}\"",
            "\"{out:nope}\"",
            "\"\\u{0}\"",
            "\"é→\"",
            "\"a.b\"",
        ])
        .prop_map(str::to_string),
        any::<i64>().prop_map(|i| i.to_string()),
        any::<f64>().prop_map(|f| format!("{f:?}")),
        (-1e4..1e4f64).prop_map(|f| format!("{f}")),
        select(idents.clone()).prop_map(|s| s),
    ];
    leaf.prop_recursive(3, 24, 4, move |inner| {
        let names = names.clone();
        let idents = idents.clone();
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..4).prop_map(|v| format!("[{}]", v.join(", "))),
            prop::collection::vec(inner.clone(), 1..4).prop_map(|v| format!("({})", v.join(", "))),
            (select(idents.clone()), inner.clone()).prop_map(|(i, v)| format!("{i}({v})")),
            (select(idents), prop::collection::vec((select(names.clone()), inner.clone()), 0..3)).prop_map(|(i, f)| {
                let f: Vec<String> = f.into_iter().map(|(k, v)| format!("{k}: {v}")).collect();
                format!("{i}({})", f.join(", "))
            }),
            prop::collection::vec((select(names), inner.clone()), 0..3).prop_map(|f| {
                let f: Vec<String> = f.into_iter().map(|(k, v)| format!("\"{k}\": {v}")).collect();
                format!("{{{}}}", f.join(", "))
            }),
        ]
    })
}

/// One node of a generated graph.
#[derive(Clone, Debug)]
struct GenNode {
    name: String,
    /// `None`: no `stage` field; `Some(Err)`: a non-string or unknown stage.
    stage: Option<Result<usize, String>>,
    inputs: Vec<(String, String)>,
    params: Vec<(String, String)>,
    /// `{ "k": v }` instead of `(k: v)` for inputs and params.
    map_form: bool,
}

fn gen_graph(v: &Vocabulary) -> impl Strategy<Value = (Option<String>, Vec<GenNode>, Vec<String>)> + use<> {
    let nstages = v.stages.len();
    let params = v.params.clone();
    let inputs = v.inputs.clone();
    let outputs = v.outputs.clone();
    let all_ports: Vec<String> = {
        let mut p: Vec<String> = v.inputs.iter().chain(&v.outputs).flatten().cloned().collect();
        p.sort();
        p.dedup();
        p.push("nope".into());
        p
    };
    let value = ron_value(v);
    let param_names = v.param_names.clone();
    let version = prop_oneof![
        8 => Just(Some("1".to_string())),
        1 => Just(None),
        1 => select(vec!["2", "0", "-1", "\"1\"", "1.0", "4294967296"]).prop_map(|s| Some(s.to_string())),
    ];
    let node = (
        prop_oneof![
            8 => (0usize..8).prop_map(|i| format!("n{i}")),
            1 => select(vec!["", "a.b", "a b", "é", "\\\"", "n0", "x\u{0}"]).prop_map(str::to_string),
        ],
        prop_oneof![
            10 => (0..nstages).prop_map(|i| Some(Ok(i))),
            1 => Just(None),
            1 => select(vec!["3", "\"no_such_stage\"", "\"Camera\"", "[\"camera\"]", "\"\"", "None"])
                .prop_map(|s| Some(Err(s.to_string()))),
        ],
        // Inputs: (port choice, source node, source port choice).
        prop::collection::vec((any::<Index>(), 0usize..9, any::<Index>(), 0u8..4), 0..4),
        // Parameters: (own parameter or any, value from its default or random).
        prop::collection::vec((any::<Index>(), any::<bool>(), select(param_names), value, 0u8..3), 0..5),
        prop::bool::weighted(0.1),
    )
        .prop_map(move |(name, stage, ins, ps, map_form)| {
            let si = match &stage {
                Some(Ok(i)) => Some(*i),
                _ => None,
            };
            let mut node = GenNode { name, stage, inputs: Vec::new(), params: Vec::new(), map_form };
            for (port, src, src_port, how) in ins {
                let port = match si {
                    Some(i) if !inputs[i].is_empty() && how != 0 => port.get(&inputs[i]).clone(),
                    _ => port.get(&all_ports).clone(),
                };
                let source = match how {
                    0 | 1 => format!("n{src}"),
                    2 => format!("n{src}.{}", src_port.get(&all_ports)),
                    _ => {
                        let own = &outputs[src % outputs.len()];
                        format!("n{src}.{}", src_port.get(if own.is_empty() { &all_ports } else { own }))
                    }
                };
                node.inputs.push((port, source));
            }
            for (which, own, any_name, random, how) in ps {
                let (name, default) = match si {
                    Some(i) if own && !params[i].is_empty() => which.get(&params[i]).clone(),
                    _ => (any_name, random.clone()),
                };
                let text = match how {
                    0 => default,
                    _ => random,
                };
                node.params.push((name, text));
            }
            node
        });
    let overrides = prop::collection::vec(
        prop_oneof![
            4 => ((0usize..9), select(v.param_names.clone()), ron_value(v))
                .prop_map(|(n, p, val)| format!("n{n}.{p}={val}")),
            1 => select(vec!["", "=", ".", "a.=1", ".b=1", "n0.x", "n0.path=dir/file.obj", "n0.path=", "n1.seed==3"])
                .prop_map(str::to_string),
        ],
        0..3,
    );
    (version, prop::collection::vec(node, 0..9), overrides)
}

fn render(version: &Option<String>, nodes: &[GenNode], stages: &[String]) -> String {
    let mut out = String::from("(\n");
    if let Some(v) = version {
        out.push_str(&format!("    version: {v},\n"));
    }
    out.push_str("    nodes: {\n");
    for n in nodes {
        let mut fields = Vec::new();
        match &n.stage {
            Some(Ok(i)) => fields.push(format!("stage: \"{}\"", stages[*i])),
            Some(Err(text)) => fields.push(format!("stage: {text}")),
            None => {}
        }
        let entries = |list: &[(String, String)], quote_values: bool| -> String {
            let items: Vec<String> = list
                .iter()
                .map(|(k, v)| {
                    let v = if quote_values { format!("\"{v}\"") } else { v.clone() };
                    if n.map_form { format!("\"{k}\": {v}") } else { format!("{k}: {v}") }
                })
                .collect();
            if n.map_form { format!("{{{}}}", items.join(", ")) } else { format!("({})", items.join(", ")) }
        };
        if !n.inputs.is_empty() {
            fields.push(format!("inputs: {}", entries(&n.inputs, true)));
        }
        if !n.params.is_empty() {
            fields.push(format!("params: {}", entries(&n.params, false)));
        }
        out.push_str(&format!("        \"{}\": ({}),\n", n.name, fields.join(", ")));
    }
    out.push_str("    },\n)\n");
    out
}

#[test]
fn arbitrary_text_never_panics() {
    let registry = regionink::builtin_registry();
    let counts = Counts::default();
    let start = std::time::Instant::now();
    let mut runner = runner(150_000, 1);
    let cases = runner.config().cases;
    let text = prop_oneof![
        1 => any::<String>(),
        1 => "[ -~\n\t]{0,200}",
        3 => token_soup(),
        // A valid frame around a soup.
        3 => token_soup().prop_map(|s| format!("(version: 1, nodes: {{ \"a\": ({s}) }})")),
    ];
    let result = runner.run(&text, |t| counts.record(&load_text(&registry, &t, &[])));
    counts.report("fuzz_graph text", cases, start);
    result.unwrap();
}

#[test]
fn mutated_graph_files_never_panic() {
    let registry = regionink::builtin_registry();
    let seeds = seed_files();
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("graph.ron");
    let counts = Counts::default();
    let start = std::time::Instant::now();
    let mut runner = runner(60_000, 2);
    let cases = runner.config().cases;
    let strategy = (0..seeds.len(), prop::collection::vec(mutation(), 1..8), any::<bool>());
    let result = runner.run(&strategy, |(k, edits, through_file)| {
        let mut bytes = seeds[k].1.clone();
        for m in &edits {
            apply(&mut bytes, m);
        }
        // Bytes that are not UTF-8 can only come through a file.
        let r = match String::from_utf8(bytes) {
            Ok(text) if !through_file => load_text(&registry, &text, &[]),
            Ok(text) => {
                std::fs::write(&file, text).unwrap();
                graph::load(&file, &registry, &[], &Permissions::none())
            }
            Err(e) => {
                std::fs::write(&file, e.into_bytes()).unwrap();
                graph::load(&file, &registry, &[], &Permissions::none())
            }
        };
        counts.record(&r)
    });
    counts.report("fuzz_graph mutations", cases, start);
    result.unwrap();
}

#[test]
fn generated_graphs_never_panic() {
    let registry = regionink::builtin_registry();
    let vocabulary = vocabulary(&registry);
    let counts = Counts::default();
    let start = std::time::Instant::now();
    let mut runner = runner(25_000, 3);
    let cases = runner.config().cases;
    let result = runner.run(&gen_graph(&vocabulary), |(version, nodes, sets)| {
        let text = render(&version, &nodes, &vocabulary.stages);
        // Overrides as the CLI takes them: the malformed ones are the CLI's own diagnostics.
        let overrides: Vec<Override> = sets.iter().filter_map(|s| Override::parse(s).ok()).collect();
        counts.record(&load_text(&registry, &text, &overrides))
    });
    counts.report("fuzz_graph generated", cases, start);
    result.unwrap();
}
