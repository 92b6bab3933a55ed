//! `regionink batch`: jobs become tasks, each reported; reruns do only what is not done; shards
//! (from `--shard` or the environment of Slurm and Kubernetes) give the bytes one process
//! gives; processes sharing one cache compute a node once, and survive SIGKILL.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Output, Stdio};
use std::time::{Duration, Instant};

use common::{files_under, regionink};

/// The whole method on the procedural scene, small: `{job}` names its picture.
const GRAPH: &str = r#"(
    version: 1,
    nodes: {
        "scene": (stage: "procedural", params: (seed: 1)),
        "camera": (stage: "camera", inputs: (scene: "scene"), params: (mode: Orbit, azimuth: 30.0, elevation: 20.0, fov: 40.0, width: 320, height: 180)),
        "buffers": (stage: "render_buffers", inputs: (scene: "scene", camera: "camera"), params: (depth_scale: 2.0)),
        "lines": (stage: "extract_lines", inputs: (scene: "scene", camera: "camera", buffers: "buffers")),
        "planar_map": (stage: "planar_map", inputs: (lines: "lines", buffers: "buffers")),
        "prefilter": (stage: "prefilter", inputs: (map: "planar_map", buffers: "buffers"), params: (alpha: 10.0)),
        "optimize": (stage: "optimize", inputs: (map: "prefilter"), params: (rounds: 10)),
        "threshold": (stage: "threshold", inputs: (map: "prefilter", priorities: "optimize", buffers: "buffers")),
        "stylize": (stage: "stylize", inputs: (drawing: "threshold"), params: (strokes: [Width(2.0)], regions: Transferred)),
        "styled": (stage: "composite", inputs: (styled: "stylize"), params: (png: "out/{job}.png")),
    },
)"#;

fn folder(jobs: &str) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("g.ron"), GRAPH).unwrap();
    std::fs::write(dir.path().join("jobs.ron"), jobs).unwrap();
    dir
}

fn batch(dir: &Path, args: &[&str]) -> Output {
    regionink().current_dir(dir).arg("batch").arg("jobs.ron").args(args).output().unwrap()
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

fn report(dir: &Path, task: &str) -> serde_json::Value {
    let path = dir.join("jobs.reports").join(format!("{task}.json"));
    serde_json::from_str(&std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))).unwrap()
}

/// Every output file (not reports, not the cache), by path relative to `dir`, with its bytes.
fn outputs(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    // A process killed while writing leaves its temp file (swept once stale), never a torn output.
    let mut files: Vec<(PathBuf, Vec<u8>)> = files_under(&dir.join("out"))
        .into_iter()
        .filter(|p| !p.file_name().unwrap().to_string_lossy().starts_with(regionink_core::context::TEMP_PREFIX))
        .map(|p| (p.strip_prefix(dir).unwrap().to_path_buf(), std::fs::read(&p).unwrap()))
        .collect();
    files.sort();
    files
}

const THREE_JOBS: &str = r#"(graph: "g.ron", jobs: [
    (name: "a", set: ["camera.azimuth=10"]),
    (name: "b", set: ["camera.azimuth=50"]),
    (name: "bad", set: ["camera.fov=-5"]),
])"#;

#[test]
fn a_batch_reports_every_task_and_a_rerun_does_only_what_is_not_done() {
    let dir = folder(THREE_JOBS);
    let first = batch(dir.path(), &[]);
    assert_eq!(first.status.code(), Some(1), "a failing task makes the batch fail: {}", text(&first));
    assert!(text(&first).contains("2 ran, 0 already done, 1 failed"), "{}", text(&first));
    for job in ["a", "b"] {
        assert!(dir.path().join(format!("out/{job}.png")).is_file(), "the failing task stops no other");
        let r = report(dir.path(), job);
        assert_eq!(r["status"], "done");
        assert!(r["nodes"].as_array().unwrap().iter().any(|n| n["name"] == "styled" && n["writes"].is_array()), "{r}");
    }
    let bad = report(dir.path(), "bad");
    assert_eq!(bad["status"], "failed");
    assert!(bad["error"].as_str().unwrap().contains("fov"), "{bad}");

    let check = batch(dir.path(), &["--check"]);
    assert_eq!(check.status.code(), Some(2), "{}", text(&check));
    assert!(
        text(&check).contains("task 2 (bad):") && text(&check).contains("1 of 3 tasks are not valid"),
        "{}",
        text(&check)
    );

    let status = batch(dir.path(), &["--status"]);
    assert_eq!(status.status.code(), Some(1), "not every task is done");
    assert!(text(&status).contains("3 tasks: 2 done, 1 failed, 0 running, 0 pending"), "{}", text(&status));
    assert!(text(&status).contains("bad: the graph is not valid for this job"), "{}", text(&status));
    let json: serde_json::Value = serde_json::from_slice(&batch(dir.path(), &["--status", "--json"]).stdout).unwrap();
    let states: Vec<&str> = json["tasks"].as_array().unwrap().iter().map(|t| t["state"].as_str().unwrap()).collect();
    assert_eq!(states, ["done", "done", "failed"]);

    // The same command again: only the failed task runs.
    let started_a = report(dir.path(), "a")["started"].clone();
    let again = batch(dir.path(), &[]);
    assert!(text(&again).contains("0 ran, 2 already done, 1 failed"), "{}", text(&again));
    assert_eq!(report(dir.path(), "a")["started"], started_a, "a done task is not run again");

    // A done task whose picture is gone is done no more.
    std::fs::remove_file(dir.path().join("out/b.png")).unwrap();
    let status = text(&batch(dir.path(), &["--status"]));
    assert!(status.contains("1 stale") && status.contains("b.png changed since it ran"), "{status}");
    let again = batch(dir.path(), &[]);
    assert!(text(&again).contains("1 ran, 1 already done, 1 failed"), "{}", text(&again));
    assert!(dir.path().join("out/b.png").is_file());
    assert_eq!(report(dir.path(), "a")["started"], started_a);

    // Once the job is fixed, everything is done.
    let fixed = THREE_JOBS.replace("camera.fov=-5", "camera.fov=30");
    std::fs::write(dir.path().join("jobs.ron"), fixed).unwrap();
    assert_eq!(batch(dir.path(), &["--check"]).status.code(), Some(0));
    assert_eq!(batch(dir.path(), &["--quiet"]).status.code(), Some(0));
    assert_eq!(batch(dir.path(), &["--status"]).status.code(), Some(0));
}

const FOUR_JOBS: &str = r#"(graph: "g.ron", jobs: [
    (name: "j0", set: ["camera.azimuth=0"]),
    (name: "j1", set: ["camera.azimuth=30"]),
    (name: "j2", set: ["camera.azimuth=60"]),
    (name: "j3", set: ["camera.azimuth=90"]),
])"#;

#[test]
fn shards_from_the_command_line_slurm_or_kubernetes_give_the_bytes_of_one_process() {
    let one = folder(FOUR_JOBS);
    assert!(batch(one.path(), &["--quiet"]).status.success());
    let reference = outputs(one.path());
    assert_eq!(reference.len(), 4);

    // Three ways to name a shard, each its own process, all at once on one cache.
    let sharded = folder(FOUR_JOBS);
    let spawn = |args: &[&str], env: &[(&str, &str)]| -> Child {
        let mut c = regionink();
        c.current_dir(sharded.path()).arg("batch").arg("jobs.ron").arg("--quiet").args(args);
        for (k, v) in env {
            c.env(k, v);
        }
        c.env_remove("SLURM_ARRAY_TASK_ID").env_remove("JOB_COMPLETION_INDEX");
        for (k, v) in env {
            c.env(k, v);
        }
        c.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap()
    };
    let children = [
        spawn(&["--shard", "0/3"], &[]),
        spawn(&[], &[("SLURM_ARRAY_TASK_ID", "1"), ("SLURM_ARRAY_TASK_COUNT", "3")]),
        spawn(&["--shard-count", "3"], &[("JOB_COMPLETION_INDEX", "2")]),
    ];
    for child in children {
        let out = child.wait_with_output().unwrap();
        assert!(out.status.success(), "{}", text(&out));
    }
    assert_eq!(outputs(sharded.path()), reference, "every output byte-identical to one process's");
    // Shard 0 of 3 took tasks 0 and 3.
    assert_eq!(report(sharded.path(), "j0")["pid"], report(sharded.path(), "j3")["pid"]);
    assert_ne!(report(sharded.path(), "j0")["pid"], report(sharded.path(), "j1")["pid"]);
    // An inconsistent environment is refused before anything runs.
    let out = regionink()
        .current_dir(sharded.path())
        .args(["batch", "jobs.ron"])
        .env("JOB_COMPLETION_INDEX", "1")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out).contains("--shard-count"), "{}", text(&out));
}

#[test]
fn a_job_with_frames_is_cut_into_chunks_each_a_task() {
    let graph = GRAPH
        .replace("azimuth: 30.0", "azimuth: Expr(\"10 * frame\")")
        .replace("out/{job}.png", "out/{job}/f_{frame:04}.png");
    let dir = folder(r#"(graph: "g.ron", jobs: [(name: "shot", frames: Some((0, 3)), chunk: 2)])"#);
    std::fs::write(dir.path().join("g.ron"), graph).unwrap();
    let out = batch(dir.path(), &[]);
    assert!(out.status.success(), "{}", text(&out));
    assert_eq!(report(dir.path(), "shot.0-2")["frames"], serde_json::json!([0, 2]));
    assert_eq!(report(dir.path(), "shot.2-3")["frames"], serde_json::json!([2, 3]));
    let names: Vec<PathBuf> = outputs(dir.path()).into_iter().map(|(p, _)| p).collect();
    let expected: Vec<PathBuf> = (0..3).map(|f| PathBuf::from(format!("out/shot/f_{f:04}.png"))).collect();
    assert_eq!(names, expected);
}

#[test]
fn a_graph_with_a_job_pattern_needs_a_job() {
    let dir = folder(THREE_JOBS);
    let out = regionink().current_dir(dir.path()).args(["run", "g.ron", "--quiet"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out).contains("holds `{job}`, and this run has no job"), "{}", text(&out));
    assert!(text(&out).contains("g.ron:13:"), "located: {}", text(&out));
    let out =
        regionink().current_dir(dir.path()).args(["run", "g.ron", "--quiet", "--job", "by-hand"]).output().unwrap();
    assert!(out.status.success(), "{}", text(&out));
    assert!(dir.path().join("out/by-hand.png").is_file());
}

#[test]
fn a_jobs_file_path_outside_the_graph_folder_needs_allow_outside() {
    let dir = folder(r#"(graph: "g.ron", jobs: [(name: "a", set: ["styled.png=../elsewhere.png"])])"#);
    let out = batch(dir.path(), &["--quiet"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(report(dir.path(), "a")["error"].as_str().unwrap().contains("--allow-outside"), "{}", text(&out));
    assert!(!dir.path().join("../elsewhere.png").exists());
}

/// Per node key met in the reports (every task of every process): how many times it ran.
fn runs_per_key(reports: &[PathBuf], tasks: &[&str]) -> std::collections::BTreeMap<String, usize> {
    let mut out = std::collections::BTreeMap::new();
    for dir in reports {
        for task in tasks {
            let r: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(dir.join(format!("{task}.json"))).unwrap()).unwrap();
            for node in r["nodes"].as_array().unwrap() {
                let key = format!("{}/{}", node["name"].as_str().unwrap(), node["key"].as_str().unwrap());
                *out.entry(key).or_insert(0) += usize::from(node["status"] == "ran");
            }
        }
    }
    out
}

#[test]
fn processes_sharing_a_cache_compute_each_node_once() {
    // Two processes run the same tasks at the same time on one cache, each reporting to its own
    // folder: every node (by key: the jobs share their scene) runs once in all, in one of them,
    // while the other waits for it and loads it.
    let dir = folder(FOUR_JOBS);
    let spawn = |reports: &str| {
        regionink()
            .current_dir(dir.path())
            .args(["batch", "jobs.ron", "--quiet", "--reports", reports])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let (a, b) = (spawn("reports-a"), spawn("reports-b"));
    for child in [a, b] {
        let out = child.wait_with_output().unwrap();
        assert!(out.status.success(), "{}", text(&out));
    }
    let reports = [dir.path().join("reports-a"), dir.path().join("reports-b")];
    let runs = runs_per_key(&reports, &["j0", "j1", "j2", "j3"]);
    assert!(runs.len() > 20, "{runs:?}");
    for (node, ran) in runs {
        assert_eq!(ran, 1, "{node} ran {ran} times in the two processes");
    }
}

#[test]
fn processes_killed_while_sharing_a_cache_lose_nothing() {
    // The reference: one process, its own cache.
    let reference_dir = folder(FOUR_JOBS);
    assert!(batch(reference_dir.path(), &["--quiet"]).status.success());
    let reference = outputs(reference_dir.path());

    // Four processes with overlapping work on one cache and one output folder; two of them
    // are killed (SIGKILL) while they run, at different moments.
    let dir = folder(FOUR_JOBS);
    let cache = dir.path().join("shared-cache");
    let spawn = |args: &[&str]| {
        regionink()
            .current_dir(dir.path())
            .args(["batch", "jobs.ron", "--quiet", "--cache-dir"])
            .arg(&cache)
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let mut victims = [spawn(&["--force"]), spawn(&["--force", "-j", "2"])];
    let survivors = [spawn(&["--force", "--reports", "r1"]), spawn(&["--force", "--reports", "r2", "--shard", "1/2"])];
    let start = Instant::now();
    for (k, victim) in victims.iter_mut().enumerate() {
        std::thread::sleep(Duration::from_millis(150 + 250 * k as u64));
        let _ = victim.kill(); // SIGKILL
        let _ = victim.wait();
    }
    for child in survivors {
        let out = child.wait_with_output().unwrap();
        assert!(out.status.success(), "{}", text(&out));
        assert!(!text(&out).contains("corrupt"), "no record was torn: {}", text(&out));
    }
    assert!(start.elapsed() < Duration::from_secs(120), "a killed process never blocks the others");
    // The next run on the same cache recovers whatever the killed ones left: every task done,
    // the same bytes as one process alone, and no damaged record met on the way.
    let rerun = regionink()
        .current_dir(dir.path())
        .args(["batch", "jobs.ron", "--force", "--cache-dir"])
        .arg(&cache)
        .output()
        .unwrap();
    assert!(rerun.status.success(), "{}", text(&rerun));
    assert!(!text(&rerun).contains("corrupt"), "{}", text(&rerun));
    assert!(text(&rerun).contains("4 ran"), "{}", text(&rerun));
    assert_eq!(outputs(dir.path()), reference, "every output whole, and the bytes of one process alone");
}
