//! The `regionink` binary as a user runs it: located validation errors (snapshots) with exit
//! code 2, runs that write pictures, a second run fully cached, `--set` recomputing only what
//! it should, the JSON report, `graph --dot`, `nodes`, and SIGKILL at random points leaving
//! no corrupt cache entry and no half-written output.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;
use common::files_under;

fn exe() -> Command {
    let mut c = common::regionink();
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn text(o: &[u8]) -> String {
    String::from_utf8_lossy(o).into_owned()
}

#[test]
fn invalid_graphs_give_located_errors_and_exit_2() {
    insta::glob!("graphs/invalid/*.ron", |path| {
        let rel = path.strip_prefix(env!("CARGO_MANIFEST_DIR")).unwrap();
        let out = exe().arg("check").arg(rel).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
        assert!(out.stdout.is_empty());
        insta::assert_snapshot!(text(&out.stderr));
    });
}

#[test]
fn command_line_mistakes_exit_2() {
    let bad_set = exe().args(["check", "tests/graphs/small.ron", "--set", "camera.fov"]).output().unwrap();
    assert_eq!(bad_set.status.code(), Some(2));
    assert!(text(&bad_set.stderr).contains("NODE.PARAM=VALUE"));
    let no_node = exe().args(["check", "tests/graphs/small.ron", "--set", "camra.fov=30"]).output().unwrap();
    assert_eq!(no_node.status.code(), Some(2));
    assert!(text(&no_node.stderr).contains("did you mean `camera`?"), "{}", text(&no_node.stderr));
    let bad_value = exe().args(["check", "tests/graphs/small.ron", "--set", "camera.fov=wide"]).output().unwrap();
    assert_eq!(bad_value.status.code(), Some(2));
    assert!(text(&bad_value.stderr).contains("--set camera.fov=wide"), "{}", text(&bad_value.stderr));
    let missing = exe().args(["run", "tests/graphs/no_such_graph.ron"]).output().unwrap();
    assert_eq!(missing.status.code(), Some(2));
    assert!(text(&missing.stderr).contains("no_such_graph.ron"));
    let dir = exe().args(["check", "tests/graphs"]).output().unwrap();
    assert_eq!(dir.status.code(), Some(2));
    assert!(text(&dir.stderr).contains("is a directory"), "{}", text(&dir.stderr));
    let unknown_cmd = exe().args(["frobnicate"]).output().unwrap();
    assert_eq!(unknown_cmd.status.code(), Some(2));
    let bad_target =
        exe().args(["run", "--no-cache", "tests/graphs/small.ron", "--target", "buffer"]).output().unwrap();
    assert_eq!(bad_target.status.code(), Some(2));
    assert!(text(&bad_target.stderr).contains("did you mean `buffers`?"));
}

/// A copy of `tests/graphs/small.ron` in a fresh folder, so outputs and cache land there.
fn small_graph() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let graph = dir.path().join("small.ron");
    std::fs::copy(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/graphs/small.ron"), &graph).unwrap();
    (dir, graph)
}

fn run(graph: &Path, extra: &[&str]) -> (Output, serde_json::Value) {
    let report = graph.with_file_name("report.json");
    let out = exe().arg("run").arg(graph).arg("--report").arg(&report).args(extra).output().unwrap();
    let json = std::fs::read(&report).map(|b| serde_json::from_slice(&b).unwrap()).unwrap_or(serde_json::Value::Null);
    (out, json)
}

fn ran(report: &serde_json::Value) -> Vec<String> {
    report["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|n| n["cached"] == false)
        .map(|n| n["name"].as_str().unwrap().to_string())
        .collect()
}

#[test]
fn runs_write_pictures_then_cache_and_set_recomputes_only_downstream() {
    let (dir, graph) = small_graph();
    let (out, report) = run(&graph, &[]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let depth = image::open(dir.path().join("out/depth.png")).unwrap();
    assert_eq!((depth.width(), depth.height()), (320, 180));
    assert!(dir.path().join(".regionink-cache/v1").is_dir(), "the cache sits beside the graph");
    let nodes = report["nodes"].as_array().unwrap();
    assert_eq!(nodes.len(), 6);
    for n in nodes {
        for field in ["name", "stage", "key", "cached", "seconds", "summary"] {
            assert!(n.get(field).is_some(), "report entry lacks {field}: {n}");
        }
    }
    let scene = nodes.iter().find(|n| n["name"] == "scene").unwrap();
    assert_eq!(scene["stage"], "procedural");
    assert!(scene["summary"]["triangles"].as_u64().unwrap() > 1000);
    assert!(scene["summary"]["objects"].as_u64().unwrap() > 1);
    assert!(text(&out.stdout).contains("6 nodes, 6 ran"), "the table: {}", text(&out.stdout));

    let (out, second) = run(&graph, &[]);
    assert!(out.status.success());
    assert!(ran(&second).is_empty(), "second run recomputed {:?}", ran(&second));
    let keys =
        |r: &serde_json::Value| r["nodes"].as_array().unwrap().iter().map(|n| n["key"].clone()).collect::<Vec<_>>();
    assert_eq!(keys(&report), keys(&second), "keys are stable");

    let (out, third) = run(&graph, &["--set", "camera.azimuth=60"]);
    assert!(out.status.success());
    assert_eq!(ran(&third), ["camera", "buffers", "depth_png", "objects_png", "camera_json"]);

    let (_, fourth) = run(&graph, &["--set", "camera.azimuth=60", "--set", "depth_png.scale=0.25"]);
    assert_eq!(ran(&fourth), ["depth_png"]);
    let small = image::open(dir.path().join("out/depth.png")).unwrap();
    assert_eq!((small.width(), small.height()), (160, 90));

    // Outputs are deterministic: a fresh folder, without cache, writes the same bytes.
    let (dir2, graph2) = small_graph();
    let (out, _) = run(&graph2, &["--no-cache"]);
    assert!(out.status.success());
    assert!(!dir2.path().join(".regionink-cache").exists());
    run(&graph, &[]);
    for f in ["out/depth.png", "out/objects.png", "out/camera.json"] {
        assert_eq!(std::fs::read(dir.path().join(f)).unwrap(), std::fs::read(dir2.path().join(f)).unwrap(), "{f}");
    }
}

fn folder_bytes(dir: &Path) -> u64 {
    files_under(dir).iter().filter_map(|p| std::fs::metadata(p).ok()).filter(|m| m.is_file()).map(|m| m.len()).sum()
}

#[test]
fn the_disk_cache_keeps_to_its_size_bound() {
    let (dir, graph) = small_graph();
    let cache = dir.path().join(".regionink-cache");
    let (out, _) = run(&graph, &[]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let full = folder_bytes(&cache);
    assert!(full > 20_000, "the small graph caches {full} bytes");
    // A bound below what one run caches: least recently used entries go, the run still succeeds
    // and the next run recomputes what was evicted.
    let bound = full / 3;
    let (out, _) = run(&graph, &["--cache-max", &bound.to_string()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(folder_bytes(&cache) <= bound, "{} bytes over a bound of {bound}", folder_bytes(&cache));
    let (out, report) = run(&graph, &["--cache-max", &bound.to_string()]);
    assert!(out.status.success());
    assert!(!ran(&report).is_empty(), "evicted entries are recomputed");
    // A bad bound is a command-line error.
    let (out, _) = run(&graph, &["--cache-max", "lots"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("not a size"), "{}", text(&out.stderr));
}

#[test]
fn a_damaged_cache_folder_is_recovered_from() {
    let (dir, graph) = small_graph();
    let cache = dir.path().join(".regionink-cache");
    let (out, _) = run(&graph, &[]);
    assert!(out.status.success());
    let good = std::fs::read(dir.path().join("out/depth.png")).unwrap();
    // Every record damaged: flipped bytes, truncations, junk, a stray file (the claim files
    // beside the records hold nothing).
    let records = files_under(&cache).into_iter().filter(|p| !p.parent().unwrap().ends_with("claims"));
    for (i, p) in records.enumerate() {
        let mut bytes = std::fs::read(&p).unwrap();
        match i % 3 {
            0 => {
                let k = bytes.len() / 2;
                bytes[k] ^= 0x5A;
            }
            1 => bytes.truncate(bytes.len() / 3),
            _ => bytes = b"junk".to_vec(),
        }
        std::fs::write(&p, bytes).unwrap();
    }
    std::fs::write(cache.join("v1/values/not-a-record"), b"?").unwrap();
    let (out, report) = run(&graph, &[]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert_eq!(ran(&report).len(), 6, "every damaged entry is recomputed");
    assert_eq!(std::fs::read(dir.path().join("out/depth.png")).unwrap(), good);
    let (out, report) = run(&graph, &[]);
    assert!(out.status.success() && ran(&report).is_empty(), "the repaired cache serves the next run");
    // The cache folder replaced by a file: a warning, and the run goes on without a disk cache.
    std::fs::remove_dir_all(&cache).unwrap();
    std::fs::write(&cache, b"not a folder").unwrap();
    let (out, _) = run(&graph, &[]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stderr).contains("cannot use the cache folder"), "{}", text(&out.stderr));
}

#[test]
fn a_failing_stage_exits_1_and_names_the_node_and_file() {
    let dir = tempfile::tempdir().unwrap();
    let graph = dir.path().join("g.ron");
    std::fs::write(
        &graph,
        r#"(version: 1, nodes: {
            "model": (stage: "load_mesh", params: (path: "missing.obj")),
            "json": (stage: "write_json", inputs: (value: "model"), params: (path: "out.json")),
        })"#,
    )
    .unwrap();
    let out = exe().arg("run").arg(&graph).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    assert!(err.contains("node `model` (load_mesh) failed") && err.contains("missing.obj"), "{err}");
    assert!(!dir.path().join("out.json").exists());
}

#[test]
fn dot_and_nodes_listings() {
    let out = exe().args(["graph", "--dot", "tests/graphs/small.ron"]).output().unwrap();
    assert!(out.status.success());
    insta::assert_snapshot!(text(&out.stdout));
    let out = exe().arg("nodes").output().unwrap();
    assert!(out.status.success());
    let listing = text(&out.stdout);
    for stage in [
        "load_mesh",
        "procedural",
        "camera",
        "render_buffers",
        "write_png",
        "write_exr",
        "write_json",
        "exec",
        "visualize",
        "load_svg",
        "load_exr",
    ] {
        assert!(listing.contains(&format!("{stage} (version")), "`nodes` lists {stage}");
    }
    let one = exe().args(["nodes", "camera"]).output().unwrap();
    assert!(text(&one.stdout).contains("azimuth = 30.0"));
    let unknown = exe().args(["nodes", "camra"]).output().unwrap();
    assert_eq!(unknown.status.code(), Some(2));
}

#[test]
fn machine_readable_listings_completions_man_page_and_cache_commands() {
    let json = |args: &[&str]| -> serde_json::Value {
        let out = exe().args(args).output().unwrap();
        assert!(out.status.success(), "{args:?}: {}", text(&out.stderr));
        serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{args:?}: {e}"))
    };
    let graph = json(&["graph", "--format", "json", "tests/graphs/small.ron"]);
    let nodes = graph["nodes"].as_array().unwrap();
    assert!(nodes.iter().any(|n| n["stage"] == "render_buffers" && !n["inputs"].as_array().unwrap().is_empty()));
    let stages = json(&["nodes", "--json"]);
    let camera = stages.as_array().unwrap().iter().find(|s| s["name"] == "camera").unwrap();
    let azimuth = camera["parameters"].as_array().unwrap().iter().find(|p| p["name"] == "azimuth").unwrap();
    assert_eq!(azimuth["default"], "30.0");
    assert_eq!(camera["outputs"][0]["kinds"][0], "Camera");

    for shell in ["bash", "zsh", "fish"] {
        let out = exe().args(["completions", shell]).output().unwrap();
        assert!(out.status.success() && text(&out.stdout).contains("allow-exec"), "{shell}");
    }
    let man = exe().arg("manpage").output().unwrap();
    assert!(text(&man.stdout).starts_with(".ie") && text(&man.stdout).contains(".TH regionink 1"));

    // A closed pipe ends the listing quietly, without a panic.
    let mut child =
        exe().arg("nodes").stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::piped()).spawn().unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    assert!(!text(&out.stderr).contains("panicked"), "{}", text(&out.stderr));

    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("cache");
    let out = exe()
        .args(["run", "-q", "tests/graphs/small.ron", "--cache-dir"])
        .arg(&cache)
        .args(["--set", "scene.detail=1"])
        .arg("--target")
        .arg("buffers")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));
    let size = exe().args(["cache", "size", "--cache-dir"]).arg(&cache).output().unwrap();
    assert!(!text(&size.stdout).contains(": 0 records"), "{}", text(&size.stdout));
    std::fs::write(cache.join("keep.txt"), "mine").unwrap();
    let clean = exe().args(["cache", "clean", "--cache-dir"]).arg(&cache).output().unwrap();
    assert!(text(&clean.stdout).contains("deleted"), "{}", text(&clean.stdout));
    let size = exe().args(["cache", "size", "--cache-dir"]).arg(&cache).output().unwrap();
    assert!(text(&size.stdout).contains(": 0 records, 0.0 MB"), "{}", text(&size.stdout));
    assert_eq!(std::fs::read_to_string(cache.join("keep.txt")).unwrap(), "mine", "only records are deleted");
}

/// splitmix64 (Steele, Lea and Flood): a few lines of deterministic pseudo-randomness.
fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A uniform draw in [0, 1).
fn unit(state: &mut u64) -> f64 {
    (splitmix64(state) >> 11) as f64 / (1u64 << 53) as f64
}

fn env_u64(name: &str, default: u64) -> u64 {
    match std::env::var(name) {
        Ok(v) => v.trim().parse().unwrap_or_else(|_| panic!("{name}={v:?} is not a whole number")),
        Err(_) => default,
    }
}

/// The kill moments of the SIGKILL test: `rounds` moments in [0, 1.2 x `full_ms`], one drawn
/// uniformly in each of `rounds` equal slices (so they cover the whole run), in shuffled order.
fn kill_moments(seed: u64, rounds: usize, full_ms: u64) -> Vec<u64> {
    let mut state = seed;
    let span = 1.2 * full_ms as f64;
    let mut moments: Vec<u64> =
        (0..rounds).map(|i| ((i as f64 + unit(&mut state)) / rounds as f64 * span) as u64).collect();
    for i in (1..moments.len()).rev() {
        moments.swap(i, (splitmix64(&mut state) % (i as u64 + 1)) as usize);
    }
    moments
}

#[test]
fn kill_moments_are_seeded_and_spread_over_the_run() {
    let a = kill_moments(7, 8, 1000);
    assert_eq!(a, kill_moments(7, 8, 1000));
    assert_ne!(a, kill_moments(8, 8, 1000));
    let mut sorted = a.clone();
    sorted.sort_unstable();
    for (i, m) in sorted.iter().enumerate() {
        assert!((i as u64 * 150..(i as u64 + 1) * 150).contains(m), "{sorted:?}");
    }
}

/// Kills runs with SIGKILL at random moments; after each kill, every output present is a
/// complete file, and a normal run afterwards finds no corrupt cache record and writes exactly
/// the bytes of an uninterrupted run.
///
/// A full run is timed first; the kill moments are then drawn from a seed over [0, 1.2 x its
/// duration] (see `kill_moments`). The seed is fixed (`REGIONINK_SIGKILL_SEED` picks another)
/// and so is the number of kills (`REGIONINK_SIGKILL_ROUNDS`, default 8); both, and the
/// moments, are printed, so that a failure can be replayed:
///
/// ```text
/// REGIONINK_SIGKILL_SEED=12345 REGIONINK_SIGKILL_ROUNDS=40 cargo test --test cli sigkill -- --nocapture
/// ```
#[test]
fn sigkill_mid_run_leaves_no_corrupt_cache_or_half_written_output() {
    let seed = env_u64("REGIONINK_SIGKILL_SEED", 7);
    let rounds = env_u64("REGIONINK_SIGKILL_ROUNDS", 8) as usize;
    let (clean_dir, clean_graph) = small_graph();
    let t = std::time::Instant::now();
    let (out, _) = run(&clean_graph, &["--no-cache", "--set", "camera.width=960", "--set", "camera.height=540"]);
    let full_ms = (t.elapsed().as_millis() as u64).max(1);
    assert!(out.status.success());
    let moments = kill_moments(seed, rounds, full_ms);
    let replay = format!("REGIONINK_SIGKILL_SEED={seed} REGIONINK_SIGKILL_ROUNDS={rounds}");
    eprintln!("sigkill: {replay}; a full run took {full_ms} ms; kill moments (ms): {moments:?}");
    let (dir, graph) = small_graph();
    for (i, delay) in moments.iter().enumerate() {
        let mut child = exe()
            .arg("run")
            .arg(&graph)
            .args(["--quiet", "--set", "camera.width=960", "--set", "camera.height=540"])
            .args(["--set", &format!("scene.seed={}", 1 + (i % 2))])
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(*delay));
        let _ = child.kill(); // SIGKILL on Unix
        let _ = child.wait();
        let at = format!("a kill at {delay} ms (round {i}; {replay})");
        for f in ["out/depth.png", "out/objects.png"] {
            let p = dir.path().join(f);
            if p.exists() {
                image::open(&p).unwrap_or_else(|e| panic!("{f} is half-written after {at}: {e}"));
            }
        }
        if let Ok(bytes) = std::fs::read(dir.path().join("out/camera.json")) {
            serde_json::from_slice::<serde_json::Value>(&bytes)
                .unwrap_or_else(|e| panic!("camera.json is half-written after {at}: {e}"));
        }
    }
    let (out, report) = run(&graph, &["--set", "camera.width=960", "--set", "camera.height=540"]);
    assert!(out.status.success(), "{replay}: {}", text(&out.stderr));
    assert!(!text(&out.stderr).contains("corrupt"), "{replay}: {}", text(&out.stderr));
    assert_eq!(report["nodes"].as_array().unwrap().len(), 6);
    for f in ["out/depth.png", "out/objects.png", "out/camera.json"] {
        let (got, want) =
            (std::fs::read(dir.path().join(f)).unwrap(), std::fs::read(clean_dir.path().join(f)).unwrap());
        assert!(got == want, "{f} differs from an uninterrupted run's ({replay})");
    }
    // A killed write leaves at most a temp file beside its target, never a partial record:
    // every record in the cache is intact (the run above found none corrupt), and the temp
    // files are swept once they are stale (see `sweep_stale_temp_files`).
    for p in files_under(&dir.path().join(".regionink-cache")) {
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        assert!(name.starts_with(".regionink-tmp-") || name.len() == 64, "unexpected cache file {name} ({replay})");
    }
}

#[test]
fn every_shipped_graph_validates() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs");
    let mut checked = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.to_string_lossy().ends_with(".jobs.ron") {
            // A jobs file: its graph checked for every job.
            let out = exe().args(["batch", "--check"]).arg(&path).output().unwrap();
            assert!(out.status.success(), "{}: {}", path.display(), text(&out.stderr));
            checked += 1;
            continue;
        }
        if path.extension().is_some_and(|e| e == "ron") {
            let holds_job = std::fs::read_to_string(&path).unwrap().contains("{job}");
            let job: &[&str] = if holds_job { &["--job", "check"] } else { &[] };
            let out = exe().arg("check").arg(&path).args(job).output().unwrap();
            let runs_programs = std::fs::read_to_string(&path).unwrap().contains("stage: \"exec\"");
            if runs_programs {
                // Refused until the user allows it, then validated, naming what it runs.
                assert_eq!(out.status.code(), Some(2), "{}: {}", path.display(), text(&out.stderr));
                assert!(text(&out.stderr).contains("--allow-exec"), "{}", text(&out.stderr));
                let out = exe().arg("check").arg("--allow-exec").arg(&path).output().unwrap();
                assert!(out.status.success(), "{}: {}", path.display(), text(&out.stderr));
                assert!(
                    text(&out.stdout).contains("it runs 1 program(s) (allowed by --allow-exec):"),
                    "{}",
                    text(&out.stdout)
                );
            } else {
                assert!(out.status.success(), "{}: {}", path.display(), text(&out.stderr));
                assert!(text(&out.stdout).contains("it runs no programs"), "{}", text(&out.stdout));
            }
            checked += 1;
        }
    }
    assert!(checked >= 3);
}

#[test]
fn exec_plugin_graph_runs_the_python_posterizer() {
    let out_dir = tempfile::tempdir().unwrap();
    let normals = out_dir.path().join("normals.png");
    let posterized = out_dir.path().join("posterized.png");
    let out = exe()
        .args(["run", "--no-cache", "--quiet", "--allow-exec", "graphs/exec_plugin.ron"])
        .args(["--set", &format!("normals_png.path={}", normals.display())])
        .args(["--set", &format!("posterized_png.path={}", posterized.display())])
        .args(["--set", "camera.width=192", "--set", "camera.height=108"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));
    let colours = |p: &Path| {
        let img = image::open(p).unwrap().to_rgba8();
        let mut c: Vec<[u8; 4]> = img.pixels().map(|p| p.0).collect();
        c.sort_unstable();
        c.dedup();
        c.len()
    };
    let (before, after) = (colours(&normals), colours(&posterized));
    assert!(after <= 27, "3 levels per channel leave at most 27 colours, got {after}");
    assert!(before > after, "{before} colours before posterizing");
}
