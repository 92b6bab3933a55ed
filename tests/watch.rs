//! Watch mode end to end: start it, edit a parameter (saved by write-then-rename, as editors
//! do), see only the downstream nodes recompute, break the graph, see the located error and no
//! crash, fix it, see recovery; a model file deleted and re-created; Ctrl-C exits cleanly.

use std::process::Command;

mod common;
use common::watch::{Watch, save};

const GRAPH: &str = r#"(
    version: 1,
    nodes: {
        "model": (stage: "load_mesh", params: (path: "tri.obj")),
        "camera": (stage: "camera", inputs: (scene: "model"), params: (azimuth: 30.0, width: 160, height: 90)),
        "buffers": (stage: "render_buffers", inputs: (scene: "model", camera: "camera")),
        "png": (stage: "write_png", inputs: (image: "buffers"), params: (path: "out/depth.png", scale: 0.5)),
        "mesh_json": (stage: "write_json", inputs: (value: "model"), params: (path: "out/mesh.json")),
    },
)"#;

const MESH: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";

/// A temporary folder with the graph and its model; the graph's path.
fn graph_folder() -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let graph = dir.path().join("g.ron");
    std::fs::write(&graph, GRAPH).unwrap();
    std::fs::write(dir.path().join("tri.obj"), MESH).unwrap();
    (dir, graph)
}

#[test]
fn watch_recomputes_downstream_survives_errors_and_recovers() {
    let (dir, graph) = graph_folder();
    let mut w = Watch::start(&graph);
    let first = w.expect("[watch] run 1:");
    assert!(first.contains("ok; recomputed 5 node(s)"), "{first}");
    w.expect("[watch] watching");

    w.mark();
    // One parameter: camera and what follows recompute; the model and its JSON do not.
    save(&graph, &GRAPH.replace("azimuth: 30.0", "azimuth: 75.0"));
    let second = w.expect("[watch] run 2:");
    assert!(second.contains("recomputed 3 node(s): [camera, buffers, png]"), "{second}");

    w.mark();
    // A syntax error: located, no crash, outputs kept.
    save(&graph, &GRAPH.replace("(stage: \"camera\",", "(stage: \"camera\""));
    w.expect("g.ron:5:");
    w.expect("[watch] run 3: the graph is invalid");
    assert!(dir.path().join("out/depth.png").exists());

    w.mark();
    // Fixed: back to the state of run 2, all of it still in the in-memory cache.
    save(&graph, &GRAPH.replace("azimuth: 30.0", "azimuth: 75.0"));
    let fourth = w.expect("[watch] run 4:");
    assert!(fourth.contains("ok; recomputed 0 node(s)"), "{fourth}");

    w.mark();
    // The model file deleted: a located stage error, and the watch goes on.
    std::fs::remove_file(dir.path().join("tri.obj")).unwrap();
    let fifth = w.expect("[watch] run 5:");
    assert!(fifth.contains("FAILED"), "{fifth}");
    w.expect("tri.obj");
    w.mark();
    // Re-created with other content: the model and everything after it recompute.
    std::fs::write(dir.path().join("tri.obj"), MESH.replace("v 0 0 1", "v 0 0 2")).unwrap();
    let sixth = w.expect("[watch] run 6:");
    assert!(sixth.contains("ok; recomputed 5 node(s)"), "{sixth}");

    // Ctrl-C: a clean exit.
    let status = Command::new("kill").args(["-INT", &w.child.id().to_string()]).status().unwrap();
    assert!(status.success());
    w.expect("[watch] stopped");
    let code = w.child.wait().unwrap();
    assert_eq!(code.code(), Some(0));
}

#[test]
fn quiet_watch_mode_prints_no_status_lines() {
    let (dir, graph) = graph_folder();
    let mut child = common::regionink()
        .args(["watch", "--quiet", "--no-cache"])
        .arg(&graph)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // The first run's outputs appear; then it is stopped and its output read.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while !dir.path().join("out/mesh.json").exists() || !dir.path().join("out/depth.png").exists() {
        assert!(std::time::Instant::now() < deadline, "the first run never finished");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
    child.kill().unwrap();
    let out = child.wait_with_output().unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(!stdout.contains("[watch]") && !stderr.contains("[watch]"), "stdout: {stdout}\nstderr: {stderr}");
    assert!(stdout.is_empty(), "no table either: {stdout}");
}
