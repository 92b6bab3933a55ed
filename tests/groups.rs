//! Node groups: written once, used by many nodes and graphs; exposed parameters and `--set`
//! into them; an edit of a group file re-runs exactly the nodes that use it (in `run` and in
//! watch mode); errors inside a group located in its file, naming the node that uses it.

mod common;

use std::path::{Path, PathBuf};
use std::process::Output;

use common::regionink;
use common::watch::{Watch, save};

/// Two groups in two files: `pictures` writes a buffer's picture, `frame_json` the camera.
const PICTURES: &str = r#"// A buffer as a picture.
(
    version: 1,
    define: {
        "pictures": (
            doc: "one channel of the buffers, at half size",
            inputs: ["buffers"],
            outputs: { "written": "png" },
            params: (path: "out/picture.png", channel: Depth),
            nodes: {
                "png": (stage: "write_png", inputs: (image: "input.buffers"), params: (path: Param("path"), channel: Param("channel"), scale: 0.5)),
            },
        ),
    },
)
"#;

const CAMERA_JSON: &str = r#"(
    version: 1,
    define: {
        "camera_json": (
            inputs: ["camera"],
            params: (path: "out/camera.json"),
            nodes: { "json": (stage: "write_json", inputs: (value: "input.camera"), params: (path: Param("path"))) },
        ),
    },
)
"#;

const GRAPH: &str = r#"(
    version: 1,
    groups: ["looks/pictures.ron", "looks/camera.ron"],
    nodes: {
        "scene": (stage: "procedural", params: (seed: 1)),
        "camera": (stage: "camera", inputs: (scene: "scene"), params: (azimuth: 30.0, width: 320, height: 180)),
        "buffers": (stage: "render_buffers", inputs: (scene: "scene", camera: "camera")),
        "depth": (stage: "pictures", inputs: (buffers: "buffers"), params: (path: "out/depth.png")),
        "normal": (stage: "pictures", inputs: (buffers: "buffers"), params: (path: "out/normal.png", channel: Normal)),
        "cam": (stage: "camera_json", inputs: (camera: "camera")),
    },
)
"#;

fn folder() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("looks")).unwrap();
    std::fs::write(dir.path().join("looks/pictures.ron"), PICTURES).unwrap();
    std::fs::write(dir.path().join("looks/camera.ron"), CAMERA_JSON).unwrap();
    let graph = dir.path().join("g.ron");
    std::fs::write(&graph, GRAPH).unwrap();
    (dir, graph)
}

fn run(graph: &Path, args: &[&str]) -> (Output, serde_json::Value) {
    let report = graph.with_file_name("report.json");
    let out =
        regionink().arg("run").arg(graph).arg("--quiet").arg("--report").arg(&report).args(args).output().unwrap();
    let json = std::fs::read_to_string(&report).ok().and_then(|t| serde_json::from_str(&t).ok()).unwrap_or_default();
    let _ = std::fs::remove_file(&report);
    (out, json)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn ran(report: &serde_json::Value) -> Vec<String> {
    let mut names: Vec<String> = report["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|n| n["status"] == "ran")
        .map(|n| n["name"].as_str().unwrap().to_string())
        .collect();
    names.sort();
    names
}

fn png_size(path: &Path) -> (u32, u32) {
    let img = image::open(path).unwrap();
    (img.width(), img.height())
}

#[test]
fn a_group_is_written_once_and_used_by_many_nodes() {
    let (dir, graph) = folder();
    let (out, report) = run(&graph, &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(ran(&report), ["buffers", "cam/json", "camera", "depth/png", "normal/png", "scene"]);
    assert_eq!(png_size(&dir.path().join("out/depth.png")), (320, 180), "half the 2x buffers");
    assert!(dir.path().join("out/normal.png").is_file() && dir.path().join("out/camera.json").is_file());
    let depth = std::fs::read(dir.path().join("out/depth.png")).unwrap();
    assert_ne!(depth, std::fs::read(dir.path().join("out/normal.png")).unwrap(), "each use has its own parameters");

    // `regionink nodes --groups` lists them with their inputs, outputs and parameters.
    let listed = regionink().args(["nodes", "--groups"]).arg(&graph).arg("pictures").output().unwrap();
    let text = String::from_utf8_lossy(&listed.stdout);
    assert!(text.contains("pictures (group,") && text.contains("inputs: buffers"), "{text}");
    assert!(text.contains("channel = Depth") && text.contains("nodes: png (write_png)"), "{text}");
}

#[test]
fn editing_a_group_file_reruns_exactly_the_nodes_that_use_it() {
    let (dir, graph) = folder();
    assert!(run(&graph, &[]).0.status.success());
    let (_, again) = run(&graph, &[]);
    assert!(ran(&again).is_empty(), "{:?}", ran(&again));
    std::fs::write(dir.path().join("looks/pictures.ron"), PICTURES.replace("scale: 0.5", "scale: 0.25")).unwrap();
    let (out, edited) = run(&graph, &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(ran(&edited), ["depth/png", "normal/png"], "only the users of the edited group ran");
    assert_eq!(png_size(&dir.path().join("out/depth.png")), (160, 90));
}

#[test]
fn set_reaches_exposed_parameters_and_the_groups_own_nodes() {
    let (dir, graph) = folder();
    let (out, _) = run(&graph, &["--set", "depth.path=out/other.png", "--set", "normal.png.scale=1.0"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(png_size(&dir.path().join("out/other.png")), (320, 180));
    assert_eq!(png_size(&dir.path().join("out/normal.png")), (640, 360));
    // A parameter the group does not expose: named, with what it does expose.
    let (out, _) = run(&graph, &["--set", "depth.width=3"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("group `pictures` has no parameter `width`"), "{}", stderr(&out));
    assert!(stderr(&out).contains("it exposes: path, channel"), "{}", stderr(&out));
    // `--target` a node that uses a group: its nodes.
    let (out, report) = run(&graph, &["--target", "normal", "--no-cache"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(ran(&report), ["buffers", "camera", "normal/png", "scene"]);
}

#[test]
fn an_error_inside_a_group_is_located_in_its_file_and_names_the_node_using_it() {
    let (dir, graph) = folder();
    std::fs::write(dir.path().join("looks/pictures.ron"), PICTURES.replace("scale: 0.5", "scale: -2.0")).unwrap();
    let out = regionink().arg("check").arg(&graph).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = stderr(&out);
    assert!(err.contains("node `depth/png`") && err.contains("scale"), "{err}");
    assert!(err.contains("looks/pictures.ron:11:"), "located in the group's file: {err}");

    // A syntax error in the group file.
    std::fs::write(
        dir.path().join("looks/pictures.ron"),
        PICTURES.replace("inputs: [\"buffers\"],", "inputs: [\"buffers\"]"),
    )
    .unwrap();
    let err = stderr(&regionink().arg("check").arg(&graph).output().unwrap());
    assert!(err.contains("looks/pictures.ron:"), "{err}");

    // An unknown `Param`, a missing input, an unknown output.
    std::fs::write(dir.path().join("looks/pictures.ron"), PICTURES.replace("Param(\"channel\")", "Param(\"chanel\")"))
        .unwrap();
    let err = stderr(&regionink().arg("check").arg(&graph).output().unwrap());
    assert!(
        err.contains("`Param(\"chanel\")` names no parameter of the group") && err.contains("pictures.ron:11:"),
        "{err}"
    );
    std::fs::write(dir.path().join("looks/pictures.ron"), PICTURES).unwrap();
    std::fs::write(&graph, GRAPH.replace("\"cam\": (stage: \"camera_json\", inputs: (camera: \"camera\")),", "\"cam\": (stage: \"camera_json\"),\n        \"j\": (stage: \"write_json\", inputs: (value: \"depth.nothing\"), params: (path: \"out/j.json\")),")).unwrap();
    let err = stderr(&regionink().arg("check").arg(&graph).output().unwrap());
    assert!(err.contains("node `cam` uses group `camera_json`, which needs its input `camera`"), "{err}");
    assert!(err.contains("reads `depth.nothing`: group `pictures` has no output `nothing`"), "{err}");
    assert!(err.contains("its outputs: written"), "{err}");
}

#[test]
fn a_group_that_uses_itself_is_a_cycle() {
    let (dir, graph) = folder();
    let looping = PICTURES.replace(
        "\"png\": (stage: \"write_png\", inputs: (image: \"input.buffers\")",
        "\"png\": (stage: \"pictures\", inputs: (buffers: \"input.buffers\")",
    );
    std::fs::write(dir.path().join("looks/pictures.ron"), looping).unwrap();
    let out = regionink().arg("check").arg(&graph).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = stderr(&out);
    assert!(err.contains("group `pictures` uses itself: pictures -> pictures"), "{err}");
    assert!(err.contains("looks/pictures.ron:"), "{err}");
}

#[test]
fn watch_mode_reruns_the_users_of_an_edited_group() {
    let (dir, graph) = folder();
    let mut w = Watch::start(&graph);
    w.expect("[watch] run 1:");
    w.expect("[watch] watching");
    w.mark();
    save(&dir.path().join("looks/camera.ron"), &CAMERA_JSON.replace("out/camera.json", "out/cam2.json"));
    let second = w.expect("[watch] run 2:");
    assert!(second.contains("recomputed 1 node(s): [cam/json]"), "{second}");
    assert!(dir.path().join("out/cam2.json").is_file());
}

#[test]
fn watch_mode_waits_for_a_fix_of_a_broken_group_file() {
    // The first load fails inside a group file: fixing that file is the change watch waits for.
    let (dir, graph) = folder();
    let pictures = dir.path().join("looks/pictures.ron");
    std::fs::write(&pictures, PICTURES.replace("scale: 0.5", "scale: -1.0")).unwrap();
    let mut w = Watch::start(&graph);
    w.expect("[watch] run 1: the graph is invalid");
    w.expect("[watch] watching");
    w.mark();
    save(&pictures, PICTURES);
    let second = w.expect("[watch] run 2:");
    assert!(second.contains("ok"), "{second}");
}
