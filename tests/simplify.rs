//! `graphs/simplify.ron` through the binary, as the command runs it on a model file:
//! the report gives the counts before and after, the drawing gets simpler, the pictures and the
//! loss plot are written, and a second run with the same seed reproduces the priorities' bytes.
//! Needs `../shared/models` (skipped when absent, a failure under CI).

use std::path::Path;
use std::process::Command;

fn summary<'a>(report: &'a serde_json::Value, node: &str) -> &'a serde_json::Value {
    let nodes = report["nodes"].as_array().unwrap();
    &nodes.iter().find(|n| n["name"] == node).unwrap_or_else(|| panic!("{node} in the report"))["summary"]
}

#[test]
fn simplify_graph_reduces_a_model_and_reports_the_counts() {
    let Some(models) = regionink_scene::reference::models_dir() else { return };
    let dir = tempfile::tempdir().unwrap();
    let graph = dir.path().join("simplify.ron");
    std::fs::copy(Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs/simplify.ron"), &graph).unwrap();
    let model = models.join("GlassVaseFlowers/GlassVaseFlowers.glb");
    let run = |extra: &[&str]| {
        let report = dir.path().join("r.json");
        let out = Command::new(env!("CARGO_BIN_EXE_regionink"))
            .arg("run")
            .arg(&graph)
            .arg("--quiet")
            .arg("--no-cache")
            .args(["--report", report.to_str().unwrap()])
            .arg("--set")
            .arg(format!("model.path={}", model.display()))
            .args(extra)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice::<serde_json::Value>(&std::fs::read(report).unwrap()).unwrap()
    };
    // 40 rounds keep the test short; the defaults' 80 are measured in docs/SIMPLIFY.md.
    let report = run(&["--set", "optimize.rounds=40"]);
    let (before, after) = (summary(&report, "prefilter"), summary(&report, "threshold"));
    let count = |v: &serde_json::Value, k: &str| v[k].as_u64().unwrap();
    assert!(count(after, "curves") * 2 < count(before, "curves"), "{before} -> {after}");
    assert!(count(after, "regions") * 2 < count(before, "regions"), "{before} -> {after}");
    // The vases and flowers stay: merged regions that are not background remain.
    assert!(count(after, "regions") > count(after, "background_regions") + 10, "{after}");
    for file in ["regions-before.png", "regions-after.png", "lines-after.png", "priorities.png", "loss.png", "loss.svg"]
    {
        assert!(dir.path().join("out/simplify").join(file).is_file(), "{file}");
    }
    let picture = |f: &str| std::fs::read(dir.path().join("out/simplify").join(f)).unwrap();
    let (priorities, regions) = (picture("priorities.png"), picture("regions-after.png"));
    let again = run(&["--set", "optimize.rounds=40"]);
    assert!(
        priorities == picture("priorities.png") && regions == picture("regions-after.png"),
        "same seed, same bytes"
    );
    assert_eq!(summary(&report, "optimize"), summary(&again, "optimize"));
    assert_eq!(summary(&report, "threshold"), summary(&again, "threshold"));
}
