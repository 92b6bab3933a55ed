//! Every row of docs/BAD_INPUT.md, through the binary: the exit code, a message naming the file
//! and place (or the node and parameter), no panic, no half-written output, and the good output
//! of an earlier run left as it was.

use std::path::Path;

mod common;
use common::files_under;
use std::process::{Command, Output};

fn exe() -> Command {
    common::regionink()
}

fn text(o: &[u8]) -> String {
    String::from_utf8_lossy(o).into_owned()
}

/// A model graph writing `out/lines.png` from `model.path`.
const MODEL_GRAPH: &str = r#"(
    version: 1,
    nodes: {
        "model": (stage: "load_mesh", params: (path: "good.obj")),
        "camera": (stage: "camera", inputs: (scene: "model"), params: (width: 320, height: 180)),
        "buffers": (stage: "render_buffers", inputs: (scene: "model", camera: "camera")),
        "lines": (stage: "extract_lines", inputs: (scene: "model", camera: "camera", buffers: "buffers")),
        "lines_png": (stage: "write_png", inputs: (image: "lines"), params: (path: "out/lines.png")),
    },
)
"#;

const CUBE: &str = "v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\n\
                    f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n";

/// A glTF of one triangle whose buffer is `uri` (declared `length` bytes), with `count`
/// positions claimed by its accessor.
fn gltf(uri: &str, length: usize, count: usize) -> String {
    format!(
        r#"{{"asset":{{"version":"2.0"}},"scenes":[{{"nodes":[0]}}],"scene":0,"nodes":[{{"mesh":0}}],
"meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}},"indices":1}}]}}],
"buffers":[{{"uri":"{uri}","byteLength":{length}}}],
"bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":36}},{{"buffer":0,"byteOffset":36,"byteLength":6}}],
"accessors":[{{"bufferView":0,"componentType":5126,"count":{count},"type":"VEC3","min":[0,0,0],"max":[1,1,0]}},
{{"bufferView":1,"componentType":5123,"count":3,"type":"SCALAR"}}]}}"#
    )
}

/// A glTF whose mesh 0's POSITION accessor has `count` elements and no buffer view (all zeros
/// but for one sparse value: gltf requires a view or a sparse block), and `nodes` is the JSON
/// of the node list.
fn viewless_gltf(count: u64, nodes: &str) -> String {
    format!(
        r#"{{"asset":{{"version":"2.0"}},"nodes":[{nodes}],"meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}}}}]}}],
"buffers":[{{"byteLength":16,"uri":"data:application/octet-stream;base64,AAAAAAAAAAAAAAAAAAAAAA=="}}],
"bufferViews":[{{"buffer":0,"byteLength":1}},{{"buffer":0,"byteOffset":4,"byteLength":12}}],
"accessors":[{{"componentType":5126,"count":{count},"type":"VEC3","min":[0,0,0],"max":[0,0,0],
"sparse":{{"count":1,"indices":{{"bufferView":0,"componentType":5121}},"values":{{"bufferView":1}}}}}}]}}"#
    )
}

fn triangle_buffer() -> Vec<u8> {
    let mut b: Vec<u8> =
        [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0].iter().flat_map(|f| f.to_le_bytes()).collect();
    b.extend([0u16, 1, 2].iter().flat_map(|i| i.to_le_bytes()));
    b.extend([0, 0]);
    b
}

/// A file with these bytes in a [`Case`] is made a symbolic link to `/dev/zero` instead.
const LINK_TO_DEV_ZERO: &[u8] = b"\0link to /dev/zero";
/// A file with these bytes in a [`Case`] is made a named pipe (nobody writes to it) instead.
const NAMED_PIPE: &[u8] = b"\0named pipe";
/// A file with these bytes in a [`Case`] is made a symbolic link to a fresh folder outside the
/// case's folder instead.
const LINK_OUT: &[u8] = b"\0link out of the folder";

/// The model graph with an `exec` node that would run a harmless shell command.
fn exec_graph(extra_params: &str) -> String {
    MODEL_GRAPH.replace(
        "\"lines_png\"",
        &format!("\"hook\": (stage: \"exec\", params: (program: \"sh\", args: [\"-c\", \"exit 0\"]{extra_params})),\n        \"lines_png\""),
    )
}

/// [`MODEL_GRAPH`] with a prefilter at alpha 20 and an optimization with `optimize_params`.
fn simplify_graph(optimize_params: &str) -> String {
    MODEL_GRAPH.replace(
        "\"lines_png\"",
        &format!(
            "\"planar_map\": (stage: \"planar_map\", inputs: (lines: \"lines\", buffers: \"buffers\")),
        \"prefilter\": (stage: \"prefilter\", inputs: (map: \"planar_map\", buffers: \"buffers\"), params: (alpha: 20.0)),
        \"optimize\": (stage: \"optimize\", inputs: (map: \"prefilter\"), params: ({optimize_params})),
        \"lines_png\""
        ),
    )
}

struct Case {
    name: &'static str,
    /// Files to create: (name, bytes; or [`LINK_TO_DEV_ZERO`], [`NAMED_PIPE`]).
    files: Vec<(&'static str, Vec<u8>)>,
    /// The graph to run (a file name in the folder) and extra arguments.
    args: Vec<String>,
    exit: i32,
    /// Substrings stderr must contain.
    says: Vec<&'static str>,
    /// Environment variables of the run.
    env: Vec<(&'static str, &'static str)>,
}

fn case(
    name: &'static str,
    files: Vec<(&'static str, Vec<u8>)>,
    args: &[&str],
    exit: i32,
    says: &[&'static str],
) -> Case {
    Case { name, files, args: args.iter().map(|s| s.to_string()).collect(), exit, says: says.to_vec(), env: Vec::new() }
}

fn graph_file(name: &'static str, text: &str) -> (&'static str, Vec<u8>) {
    (name, text.as_bytes().to_vec())
}

/// Runs `regionink run` in `dir` with `args`.
fn run_in(dir: &Path, args: &[String]) -> Output {
    run_env(dir, args, &[])
}

/// Runs `regionink run` in `dir` with `args` and these environment variables.
fn run_env(dir: &Path, args: &[String], env: &[(&str, &str)]) -> Output {
    let mut command = exe();
    command.current_dir(dir).arg("run").arg("--no-cache").arg("--quiet").args(args);
    for (k, v) in env {
        command.env(k, v);
    }
    command.output().unwrap()
}

fn model(path: &str) -> Vec<String> {
    vec!["model.ron".into(), "--set".into(), format!("model.path={path}")]
}

/// Every row, in the order of the table.
fn cases() -> Vec<Case> {
    [graph_text_cases(), graph_file_and_trust_cases(), model_cases(), drawing_cases()].into_iter().flatten().collect()
}

/// Graph files whose text is wrong.
fn graph_text_cases() -> Vec<Case> {
    let good_graph = graph_file("g.ron", MODEL_GRAPH);
    let truncated = &MODEL_GRAPH[..MODEL_GRAPH.len() / 2];
    vec![
        // Graph files.
        case("empty graph", vec![graph_file("g.ron", "")], &["g.ron"], 2, &["g.ron is empty"]),
        case("truncated graph", vec![graph_file("g.ron", truncated)], &["g.ron"], 2, &["g.ron:"]),
        case("not RON", vec![graph_file("g.ron", "{\"version\": 1, \"nodes\": []}")], &["g.ron"], 2, &["g.ron:1:"]),
        case(
            "wrong version",
            vec![graph_file("g.ron", &MODEL_GRAPH.replace("version: 1", "version: 9"))],
            &["g.ron"],
            2,
            &["g.ron:2:", "version"],
        ),
        case(
            "unknown stage",
            vec![graph_file("g.ron", &MODEL_GRAPH.replace("\"extract_lines\"", "\"extract_line\""))],
            &["g.ron"],
            2,
            &["g.ron:7:26", "unknown stage `extract_line`", "did you mean `extract_lines`"],
        ),
        case(
            "duplicate node names",
            vec![graph_file("g.ron", &MODEL_GRAPH.replace("\"lines_png\"", "\"lines\""))],
            &["g.ron"],
            2,
            &["g.ron:8:9", "duplicate"],
        ),
        case(
            "parameter of the wrong type",
            vec![graph_file("g.ron", &MODEL_GRAPH.replace("width: 320", "width: \"wide\""))],
            &["g.ron"],
            2,
            &["g.ron:5:79", "`width`"],
        ),
        case(
            "NaN where a positive number is needed",
            vec![graph_file("g.ron", &MODEL_GRAPH.replace("width: 320,", "width: 320, fov: NaN,"))],
            &["g.ron"],
            2,
            &["g.ron:5:89", "`fov`"],
        ),
        case(
            "negative where a positive number is needed",
            vec![good_graph.clone()],
            &["g.ron", "--set", "lines_png.scale=-2"],
            2,
            &["--set lines_png.scale=-2", "`scale`"],
        ),
        case(
            "cycle",
            vec![graph_file(
                "g.ron",
                r#"(version: 1, nodes: {
    "a": (stage: "visualize", inputs: (image: "b")),
    "b": (stage: "visualize", inputs: (image: "a")),
})"#,
            )],
            &["g.ron"],
            2,
            &["g.ron:2:", "cycle", "`a`", "`b`"],
        ),
        case(
            "self-loop",
            vec![graph_file("g.ron", r#"(version: 1, nodes: { "a": (stage: "visualize", inputs: (image: "a")) })"#)],
            &["g.ron"],
            2,
            &["g.ron:1:", "`a`"],
        ),
        case(
            "graph nested too deeply",
            vec![graph_file(
                "g.ron",
                &format!(
                    "(version: 1, nodes: {{ \"s\": (stage: \"procedural\", params: (seed: {}{})) }})",
                    "[".repeat(100_000),
                    "]".repeat(100_000)
                ),
            )],
            &["g.ron"],
            2,
            &["g.ron:1:", "nested too deeply"],
        ),
    ]
}

/// Graph paths that are not graph files, and what a graph may not do without trust.
fn graph_file_and_trust_cases() -> Vec<Case> {
    let good_graph = graph_file("g.ron", MODEL_GRAPH);
    vec![
        case("missing graph file", vec![], &["nope.ron"], 2, &["nope.ron"]),
        case("graph path is a directory", vec![("adir/.keep", vec![])], &["adir"], 2, &["adir"]),
        case("graph path is a device", vec![], &["/dev/zero"], 2, &["/dev/zero", "not a regular file"]),
        case(
            "0 x 0 image",
            vec![good_graph.clone(), ("good.obj", CUBE.into())],
            &["g.ron", "--set", "camera.width=0", "--set", "camera.height=0"],
            2,
            &["--set camera.width=0", "`width`", "1..=32768"],
        ),
        case(
            "100000 x 100000 image",
            vec![good_graph.clone(), ("good.obj", CUBE.into())],
            &["g.ron", "--set", "camera.width=100000", "--set", "camera.height=100000"],
            2,
            &["--set camera.width=100000", "`width`"],
        ),
        case(
            "sink writes over its graph file",
            vec![graph_file("g.ron", &MODEL_GRAPH.replace("out/lines.png", "g.ron")), ("good.obj", CUBE.into())],
            &["g.ron"],
            1,
            &["g.ron: is an input of this run"],
        ),
        case(
            "exec node in an untrusted graph",
            vec![graph_file("g.ron", &exec_graph("")), ("good.obj", CUBE.into())],
            &["g.ron"],
            2,
            &[
                "node `hook` would run a program",
                "g.ron:8:9",
                "it runs: sh -c \"exit 0\"",
                "--allow-exec",
                "regionink trust",
            ],
        ),
        case(
            "optimize alpha contradicting the prefilter's",
            vec![graph_file("g.ron", &simplify_graph("alpha: 35.0, rounds: 2")), ("good.obj", CUBE.into())],
            &["g.ron"],
            1,
            &[
                "node `optimize` (optimize) failed: parameter `alpha`: alpha 35 contradicts the map's alpha 20",
                "leave `alpha` out here",
                "g.ron:10:85",
            ],
        ),
        case(
            "exec node naming a bad environment variable",
            vec![graph_file("g.ron", &exec_graph(", env: [\"A=B\"]")), ("good.obj", CUBE.into())],
            &["g.ron", "--allow-exec"],
            2,
            &["node `hook`: parameter `env` `A=B` is not an environment variable name", "g.ron:8:86"],
        ),
        case(
            "sink writes outside the graph folder",
            vec![
                graph_file("g.ron", &MODEL_GRAPH.replace("out/lines.png", "../elsewhere/lines.png")),
                ("good.obj", CUBE.into()),
            ],
            &["g.ron"],
            2,
            &[
                "parameter `path` would write `../elsewhere/lines.png`",
                "outside the graph's folder",
                "g.ron:8:",
                "--allow-outside",
            ],
        ),
        case(
            "sink writes through a link out of the folder",
            vec![
                graph_file("g.ron", &MODEL_GRAPH.replace("out/lines.png", "away/lines.png")),
                ("good.obj", CUBE.into()),
                ("away", LINK_OUT.to_vec()),
            ],
            &["g.ron"],
            2,
            &["parameter `path` would write `away/lines.png`: it resolves to", "outside the graph's folder"],
        ),
        Case {
            env: vec![("REGIONINK_CACHE_KEY", "")],
            ..case(
                "empty cache key",
                vec![good_graph.clone(), ("good.obj", CUBE.into())],
                &["g.ron"],
                2,
                &["REGIONINK_CACHE_KEY is set but empty"],
            )
        },
        case(
            "sink writes over a model it reads",
            vec![graph_file("g.ron", &MODEL_GRAPH.replace("out/lines.png", "good.obj")), ("good.obj", CUBE.into())],
            &["g.ron"],
            1,
            &["good.obj: is an input of this run"],
        ),
    ]
}

/// Models (through model.ron, which writes the same out/lines.png as the good run).
fn model_cases() -> Vec<Case> {
    let mut c = Vec::new();
    let tri = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec();
    let m = |name: &'static str, files: Vec<(&'static str, Vec<u8>)>, path: &str, exit: i32, says: &[&'static str]| {
        let mut files = files;
        files.push(graph_file("model.ron", MODEL_GRAPH));
        Case { name, files, args: model(path), exit, says: says.to_vec(), env: Vec::new() }
    };
    let buf = triangle_buffer();
    let glb_head: Vec<u8> = {
        let mut v = b"glTF".to_vec();
        v.extend(2u32.to_le_bytes());
        v.extend(5000u32.to_le_bytes());
        v.extend(b"\x10\x00\x00\x00JSON{\"asset\":");
        v
    };
    c.extend([
        m("model file missing", vec![], "nope.obj", 1, &["nope.obj", "No such file"]),
        m(
            "directory where a model file is expected",
            vec![("d.obj/.keep", vec![])],
            "d.obj",
            1,
            &["d.obj", "directory"],
        ),
        m(
            "model path is a device",
            vec![("z.obj", LINK_TO_DEV_ZERO.into())],
            "z.obj",
            1,
            &["z.obj", "not a regular file"],
        ),
        m(
            "model path is a named pipe",
            vec![("p.obj", NAMED_PIPE.into())],
            "p.obj",
            1,
            &["p.obj", "not a regular file"],
        ),
        m("empty OBJ", vec![("e.obj", vec![])], "e.obj", 1, &["e.obj", "empty"]),
        m("empty GLB", vec![("e.glb", vec![])], "e.glb", 1, &["e.glb", "empty"]),
        m("truncated GLB", vec![("t.glb", glb_head)], "t.glb", 1, &["t.glb", "truncated"]),
        m(
            "glTF whose buffer is missing",
            vec![("m.gltf", gltf("missing.bin", buf.len(), 3).into_bytes())],
            "m.gltf",
            1,
            &["m.gltf", "missing.bin"],
        ),
        m(
            "glTF whose buffer is shorter than it declares",
            vec![("s.gltf", gltf("s.bin", buf.len(), 3).into_bytes()), ("s.bin", buf[..20].to_vec())],
            "s.gltf",
            1,
            &["s.gltf", "byteLength"],
        ),
        m(
            "glTF accessor claiming more than its buffer holds",
            vec![("a.gltf", gltf("a.bin", buf.len(), 300).into_bytes()), ("a.bin", buf.clone())],
            "a.gltf",
            1,
            &["a.gltf", "accessor 0"],
        ),
        m(
            "glTF accessor without a buffer view claiming billions of elements",
            vec![("v.gltf", viewless_gltf(4_000_000_000, r#"{"mesh":0}"#).into_bytes())],
            "v.gltf",
            1,
            &["v.gltf: accessor 0 (POSITION of mesh 0 primitive 0): 4000000000 elements without a buffer view"],
        ),
        m(
            "glTF node with two parents",
            vec![(
                "p.gltf",
                viewless_gltf(3, r#"{"children":[1,2]},{"children":[3]},{"children":[3]},{"mesh":0}"#).into_bytes(),
            )],
            "p.gltf",
            1,
            &["p.gltf: node 3 is a child of both node 1 and node 2"],
        ),
        m(
            "OBJ with an out-of-range index",
            vec![("o.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n".to_vec())],
            "o.obj",
            1,
            &["o.obj:4:7: face index 9 is out of range: the file defines only 3 vertices"],
        ),
        m(
            "OBJ with a negative index past the start",
            vec![("n.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -7\n".to_vec())],
            "n.obj",
            1,
            &["n.obj:4:9: face index -7 is out of range: only 3 vertices are defined before this line"],
        ),
        m(
            "OBJ with only NaN and infinite coordinates",
            vec![("nan.obj", b"v nan 0 0\nv 1 inf 0\nv 0 1 -inf\nf 1 2 3\n".to_vec())],
            "nan.obj",
            1,
            &["nan.obj", "NaN/infinite"],
        ),
    ]);
    // The camera: a mesh entirely behind it, the eye inside a closed mesh.
    let mut behind = m(
        "mesh entirely behind the camera",
        vec![("tri.obj", tri.clone())],
        "tri.obj",
        1,
        &["`eye`", "behind the camera"],
    );
    behind.args.extend(
        ["--set", "camera.mode=LookAt", "--set", "camera.eye=(0.3, 0.3, 5)", "--set", "camera.target=(0.3, 0.3, 10)"]
            .map(String::from),
    );
    let mut inside =
        m("camera inside the mesh", vec![("cube.obj", CUBE.into())], "cube.obj", 1, &["`eye`", "inside object"]);
    inside.args.extend(
        ["--set", "camera.mode=LookAt", "--set", "camera.eye=(0, 0, 0.2)", "--set", "camera.target=(0, 0, 1)"]
            .map(String::from),
    );
    c.extend([behind, inside]);
    c
}

/// Drawings from other tools: an SVG that is not XML, an EXR that is not an EXR.
fn drawing_cases() -> Vec<Case> {
    let svg_graph = r#"(version: 1, nodes: {
        "svg": (stage: "load_svg", params: (path: "bad.svg")),
        "png": (stage: "write_png", inputs: (image: "svg"), params: (path: "out/svg.png")),
    })"#;
    let exr_graph = r#"(version: 1, nodes: {
        "depth": (stage: "load_exr", params: (path: "d.exr")),
        "png": (stage: "write_png", inputs: (image: "depth"), params: (path: "out/depth.png")),
    })"#;
    let unclosed =
        b"<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"10\" height=\"10\">\n  <path d=\"M 0 0 L 5 5\">\n</svg>\n";
    vec![
        case(
            "SVG that is not well-formed XML",
            vec![graph_file("svg.ron", svg_graph), ("bad.svg", unclosed.to_vec())],
            &["svg.ron"],
            1,
            &["node `svg` (load_svg) failed", "bad.svg: not well-formed XML", "at 3:1"],
        ),
        case(
            "EXR that is not an EXR",
            vec![graph_file("exr.ron", exr_graph), ("d.exr", b"P6 not an exr\n".to_vec())],
            &["exr.ron"],
            1,
            &["node `depth` (load_exr) failed", "d.exr: not a readable EXR"],
        ),
    ]
}

#[test]
fn every_row_of_the_bad_input_table_fails_cleanly_and_keeps_earlier_output() {
    let cases = cases();
    let mut failures = Vec::new();
    for c in &cases {
        let dir = tempfile::tempdir().unwrap();
        let outside = tempfile::tempdir().unwrap();
        // A good earlier run writes out/lines.png.
        std::fs::write(dir.path().join("good.obj"), CUBE).unwrap();
        std::fs::write(dir.path().join("good.ron"), MODEL_GRAPH).unwrap();
        let good = run_in(dir.path(), &["good.ron".into()]);
        assert!(good.status.success(), "{}: the good run failed: {}", c.name, text(&good.stderr));
        let before = std::fs::read(dir.path().join("out/lines.png")).unwrap();
        for (name, bytes) in &c.files {
            let path = dir.path().join(name);
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            if bytes == LINK_TO_DEV_ZERO {
                std::os::unix::fs::symlink("/dev/zero", &path).unwrap();
            } else if bytes == LINK_OUT {
                std::os::unix::fs::symlink(outside.path(), &path).unwrap();
            } else if bytes == NAMED_PIPE {
                let made = std::process::Command::new("mkfifo").arg(&path).status().unwrap();
                assert!(made.success(), "mkfifo {}", path.display());
            } else if !name.ends_with(".keep") || !path.exists() {
                std::fs::write(&path, bytes).unwrap();
            }
        }
        let out = run_env(dir.path(), &c.args, &c.env);
        let err = text(&out.stderr);
        if std::env::var_os("BAD_INPUT_DUMP").is_some() {
            let first = err.lines().find(|l| l.starts_with("error")).unwrap_or("");
            let at = err.lines().find(|l| l.trim_start().starts_with("-->")).unwrap_or("");
            eprintln!("DUMP | {} | {:?} | {} {}", c.name, out.status.code(), first, at.trim());
        }
        if out.status.code() != Some(c.exit) {
            failures.push(format!("{}: exit {:?}\n{err}", c.name, out.status.code()));
        }
        if err.contains("panicked") {
            failures.push(format!("{}: panicked\n{err}", c.name));
        }
        for s in &c.says {
            if !err.contains(s) {
                failures.push(format!("{}: the message does not say `{s}`:\n{err}", c.name));
            }
        }
        for (name, bytes) in &c.files {
            let path = dir.path().join(name);
            if path.is_file() && !name.ends_with(".keep") && std::fs::read(&path).unwrap() != *bytes {
                failures.push(format!("{}: the input {name} was overwritten", c.name));
            }
        }
        if std::fs::read(dir.path().join("out/lines.png")).unwrap() != before {
            failures.push(format!("{}: the earlier output changed", c.name));
        }
        let stray: Vec<_> =
            files_under(&dir.path().join("out")).into_iter().filter(|p| !p.ends_with("lines.png")).collect();
        if !stray.is_empty() {
            failures.push(format!("{}: left {stray:?}", c.name));
        }
        let outside_files = files_under(outside.path());
        let parent_files = files_under(&dir.path().join("../elsewhere"));
        if !outside_files.is_empty() || !parent_files.is_empty() {
            failures.push(format!("{}: wrote outside its folder {outside_files:?} {parent_files:?}", c.name));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n---\n"));
    // The table in docs/BAD_INPUT.md lists exactly these rows.
    let doc = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/BAD_INPUT.md")).unwrap();
    for c in &cases {
        assert!(doc.contains(&format!("| {} |", c.name)), "docs/BAD_INPUT.md has no row `{}`", c.name);
    }
}

#[test]
fn a_single_triangle_is_drawn() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("tri.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    std::fs::write(dir.path().join("model.ron"), MODEL_GRAPH).unwrap();
    let out = run_in(dir.path(), &model("tri.obj"));
    assert!(out.status.success(), "{}", text(&out.stderr));
    let png = image::open(dir.path().join("out/lines.png")).unwrap().to_rgba8();
    let dark = png.pixels().filter(|p| p[0] < 128).count();
    assert!(dark > 100, "the triangle's outline is drawn ({dark} dark pixels)");
}
