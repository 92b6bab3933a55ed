//! Watch-mode soak: a seeded driver keeps editing for `REGIONINK_SOAK_SECS` seconds (20 by
//! default; the benchmark suite runs an hour, see BENCHMARKS.md) while `regionink watch` runs:
//! valid edits, the graph broken and fixed, the graph replaced while it is being read (written in
//! two halves), the model deleted and re-created, a stage made to fail. After every action the
//! watch reports the expected outcome; at the end it is alive, its memory has not grown without
//! bound, and Ctrl-C stops it cleanly.
//!
//!   REGIONINK_SOAK_SECS=3600 cargo test --release --test watch_soak -- --nocapture

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

mod common;
use common::watch::{Watch, save};

const GRAPH: &str = r#"(
    version: 1,
    nodes: {
        "model": (stage: "load_mesh", params: (path: "m.obj")),
        "camera": (stage: "camera", inputs: (scene: "model"), params: (azimuth: AZ, width: 240, height: 136)),
        "buffers": (stage: "render_buffers", inputs: (scene: "model", camera: "camera")),
        "lines": (stage: "extract_lines", inputs: (scene: "model", camera: "camera", buffers: "buffers")),
        "png": (stage: "write_png", inputs: (image: "lines"), params: (path: "out/lines.png")),
    },
)"#;

const MESH: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";

fn graph(azimuth: u32) -> String {
    GRAPH.replace("AZ", &format!("{azimuth}.0"))
}

fn rss_kb(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmRSS")).and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
        })
        .unwrap_or(0)
}

/// The next "[watch] run N:" line with N above `after`, and N.
fn next_run(w: &mut Watch, after: u64) -> (u64, String) {
    loop {
        let line = w.next_containing("[watch] run ");
        let n: u64 = line
            .split("[watch] run ")
            .nth(1)
            .and_then(|r| r.split(':').next())
            .and_then(|n| n.trim().parse().ok())
            .unwrap_or(0);
        if n > after {
            return (n, line);
        }
    }
}

/// Waits for runs until one satisfies `ok` (edits may coalesce or pass through a half-written
/// state first); returns its number.
fn until(w: &mut Watch, after: u64, what: &str, ok: impl Fn(&str) -> bool) -> u64 {
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut last = after;
    loop {
        let (n, line) = next_run(w, last);
        if ok(&line) {
            return n;
        }
        assert!(Instant::now() < deadline, "no run {what} after run {after}; last: {line}");
        last = n;
    }
}

#[test]
fn watch_mode_survives_a_soak_of_edits_breakage_and_deleted_files() {
    let secs: u64 = std::env::var("REGIONINK_SOAK_SECS").ok().and_then(|s| s.parse().ok()).unwrap_or(20);
    let dir = tempfile::tempdir().unwrap();
    let g = dir.path().join("g.ron");
    let model = dir.path().join("m.obj");
    std::fs::write(&g, graph(30)).unwrap();
    std::fs::write(&model, MESH).unwrap();
    let mut w = Watch::start(&g);
    let mut run = until(&mut w, 0, "ok", |l| l.contains("ok;"));
    let pid = w.child.id();
    let start = Instant::now();
    let mut rng = 0x2545_F491_4F6C_DD1Du64;
    let mut next = || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    let mut actions = 0u64;
    let mut baseline_rss = 0;
    let mut azimuth = 30;
    while start.elapsed() < Duration::from_secs(secs) {
        match next() % 5 {
            0 => {
                azimuth = 10 + (next() % 300) as u32;
                save(&g, &graph(azimuth));
                run = until(&mut w, run, "ok after an edit", |l| l.contains("ok;"));
            }
            1 => {
                save(&g, &graph(azimuth).replace("(stage: \"camera\",", "(stage: \"camera\""));
                run = until(&mut w, run, "invalid after breaking the graph", |l| l.contains("invalid"));
                save(&g, &graph(azimuth));
                run = until(&mut w, run, "ok after the fix", |l| l.contains("ok;"));
            }
            2 => {
                // Replaced in place while the watcher may be reading it: two halves, a pause between.
                azimuth = 10 + (next() % 300) as u32;
                let text = graph(azimuth);
                let (a, b) = text.split_at(text.len() / 2);
                std::fs::write(&g, a).unwrap();
                std::thread::sleep(Duration::from_millis(20 + next() % 60));
                let mut f = std::fs::OpenOptions::new().append(true).open(&g).unwrap();
                std::io::Write::write_all(&mut f, b.as_bytes()).unwrap();
                drop(f);
                run = until(&mut w, run, "ok after a torn write", |l| l.contains("ok;"));
            }
            3 => {
                std::fs::remove_file(&model).unwrap();
                run = until(&mut w, run, "FAILED with the model gone", |l| l.contains("FAILED"));
                let z = 1 + next() % 3;
                std::fs::write(&model, MESH.replace("v 0 0 1", &format!("v 0 0 {z}"))).unwrap();
                run = until(&mut w, run, "ok with the model back", |l| l.contains("ok;"));
            }
            _ => {
                // A stage error: a parameter the stage rejects when it runs (a model that does not exist).
                save(&g, &graph(azimuth).replace("m.obj", "missing.obj"));
                run = until(&mut w, run, "FAILED with a bad path", |l| l.contains("FAILED"));
                save(&g, &graph(azimuth));
                run = until(&mut w, run, "ok after the path is fixed", |l| l.contains("ok;"));
            }
        }
        actions += 1;
        assert!(Path::new(&dir.path().join("out/lines.png")).exists());
        if actions == 10 {
            baseline_rss = rss_kb(pid);
        }
    }
    let end_rss = rss_kb(pid);
    eprintln!(
        "soak: {secs} s, {actions} actions, {run} runs, RSS {baseline_rss} kB after 10 actions, {end_rss} kB at the end"
    );
    assert!(actions >= 5, "only {actions} actions in {secs} s");
    if baseline_rss > 0 {
        assert!(end_rss < baseline_rss * 2 + 50_000, "the watch grew from {baseline_rss} kB to {end_rss} kB");
    }
    let status = Command::new("kill").args(["-INT", &pid.to_string()]).status().unwrap();
    assert!(status.success());
    w.expect("[watch] stopped");
    assert_eq!(w.child.wait().unwrap().code(), Some(0));
}
