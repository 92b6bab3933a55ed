//! Trust, through the binary: a graph file runs no program and writes nowhere outside its
//! folder unless the user said so (`--allow-exec`, a trusted folder, `--allow-outside`, a path
//! given on the command line), and a cache authenticated with `REGIONINK_CACHE_KEY` ignores
//! records written without that key. Watch mode checks every reloaded graph the same way.

use std::path::Path;
use std::process::Output;

mod common;
use common::regionink;

fn text(o: &[u8]) -> String {
    String::from_utf8_lossy(o).into_owned()
}

/// A graph file holding these nodes (RON entries, each ending in a comma).
fn graph_of(nodes: &str) -> String {
    format!("(\n    version: 1,\n    nodes: {{\n{nodes}\n    }},\n)\n")
}

/// A graph whose `exec` node runs `sh -c "echo ran > MARKER"`.
fn exec_graph(marker: &Path) -> String {
    graph_of(&format!(
        r#"        "scene": (stage: "procedural", params: (detail: 1, bolts: 0)),
        "hook": (
            stage: "exec",
            params: (program: "sh", args: ["-c", "echo ran > {}"]),
        ),"#,
        marker.display()
    ))
}

/// A small graph writing the object-id picture to `path`.
fn writing_graph(path: &str) -> String {
    graph_of(&format!(
        r#"        "scene": (stage: "procedural", params: (detail: 1, bolts: 0)),
        "camera": (stage: "camera", inputs: (scene: "scene"), params: (width: 64, height: 48)),
        "buffers": (stage: "render_buffers", inputs: (scene: "scene", camera: "camera")),
        "ids": (stage: "write_png", inputs: (image: "buffers"), params: (channel: Object, path: "{path}")),"#
    ))
}

fn run(graph: &Path, args: &[&str]) -> Output {
    regionink().arg("run").arg("--quiet").arg("--no-cache").args(args).arg(graph).output().unwrap()
}

#[test]
fn an_exec_node_runs_only_when_the_user_allowed_it() {
    let dir = tempfile::tempdir().unwrap();
    let shot = dir.path().join("shows/shot");
    std::fs::create_dir_all(&shot).unwrap();
    let marker = dir.path().join("marker");
    let graph = shot.join("g.ron");
    std::fs::write(&graph, exec_graph(&marker)).unwrap();

    // Untrusted: refused before anything ran, located at the node, naming both ways to allow it.
    for command in ["run", "check"] {
        let out = regionink().arg(command).arg(&graph).output().unwrap();
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{command}: {err}");
        assert!(err.contains("node `hook` would run a program"), "{err}");
        assert!(err.contains("g.ron:5:9"), "located at the node: {err}");
        assert!(err.contains("it runs: sh -c \"echo ran > "), "names the program: {err}");
        assert!(err.contains("--allow-exec") && err.contains("regionink trust") && err.contains("REGIONINK_TRUSTED"));
        assert!(!marker.exists(), "{command}: the program ran");
    }

    // `check --allow-exec` says what it would run, and still runs nothing.
    let out = regionink().args(["check", "--allow-exec"]).arg(&graph).output().unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));
    let said = text(&out.stdout);
    assert!(said.contains("it runs 1 program(s) (allowed by --allow-exec):\n  hook: sh -c \"echo ran > "), "{said}");
    assert!(!marker.exists());

    // --allow-exec: it runs.
    let out = run(&graph, &["--allow-exec"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert_eq!(std::fs::read_to_string(&marker).unwrap(), "ran\n");
    std::fs::remove_file(&marker).unwrap();

    // A trusted parent folder in REGIONINK_TRUSTED; a sibling of it is not trusted.
    let sibling = dir.path().join("sho");
    let out = regionink()
        .args(["run", "--quiet", "--no-cache"])
        .arg(&graph)
        .env("REGIONINK_TRUSTED", format!("{}:{}", sibling.display(), dir.path().join("shows").display()))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(marker.exists());
    std::fs::remove_file(&marker).unwrap();
    let out = regionink().args(["run", "--no-cache"]).arg(&graph).env("REGIONINK_TRUSTED", &sibling).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(!marker.exists());

    // The trust file, written by `regionink trust`.
    let config = dir.path().join("config");
    let trust = |args: &[&str]| regionink().arg("trust").args(args).env("XDG_CONFIG_HOME", &config).output().unwrap();
    let out = trust(&[dir.path().join("shows").to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let file = std::fs::read_to_string(config.join("regionink/trusted")).unwrap();
    assert_eq!(file.trim(), std::fs::canonicalize(dir.path().join("shows")).unwrap().to_str().unwrap());
    let listed = text(&trust(&[]).stdout);
    assert!(listed.contains("regionink/trusted:1"), "{listed}");
    let out = regionink().args(["check"]).arg(&graph).env("XDG_CONFIG_HOME", &config).output().unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("is trusted"), "{}", text(&out.stdout));
    let out = regionink()
        .args(["run", "--quiet", "--no-cache"])
        .arg(&graph)
        .env("XDG_CONFIG_HOME", &config)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(marker.exists());
}

#[test]
fn a_graph_file_writes_outside_its_folder_only_when_the_user_allowed_it() {
    let dir = tempfile::tempdir().unwrap();
    let home = dir.path().join("home");
    let away = dir.path().join("away");
    std::fs::create_dir_all(&home).unwrap();
    std::fs::create_dir_all(&away).unwrap();
    std::os::unix::fs::symlink(&away, home.join("link")).unwrap();
    let target = away.join("x.png");
    let absolute = target.to_str().unwrap().to_string();

    // An absolute path, `..`, and a link out of the folder: refused, located, nothing written.
    for (path, line) in [(absolute.as_str(), 7), ("../away/x.png", 7), ("link/x.png", 7)] {
        let graph = home.join("g.ron");
        std::fs::write(&graph, writing_graph(path)).unwrap();
        let out = run(&graph, &[]);
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{path}: {err}");
        assert!(err.contains(&format!("node `ids`: parameter `path` would write `{path}`")), "{err}");
        assert!(err.contains("outside the graph's folder"), "{err}");
        assert!(err.contains(&format!("g.ron:{line}:")), "located: {err}");
        assert!(err.contains("--allow-outside") && err.contains("--set ids.path="), "{err}");
        assert!(std::fs::read_dir(&away).unwrap().next().is_none(), "{path}: something was written");
    }

    // --allow-outside: written.
    let graph = home.join("g.ron");
    std::fs::write(&graph, writing_graph(&absolute)).unwrap();
    let out = run(&graph, &["--allow-outside"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(image::open(&target).is_ok());
    std::fs::remove_file(&target).unwrap();

    // The same path given on the command line is the user's own: written without the flag.
    std::fs::write(&graph, writing_graph("out/ids.png")).unwrap();
    let out = run(&graph, &["--set", &format!("ids.path={absolute}")]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(image::open(&target).is_ok());
    assert!(!home.join("out").exists());

    // Inside the folder (even through `..` that comes back in) needs nothing.
    std::fs::write(&graph, writing_graph("out/../pictures/ids.png")).unwrap();
    let out = run(&graph, &[]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(home.join("pictures/ids.png").is_file());
}

#[test]
fn a_cache_authenticated_with_a_key_ignores_records_written_without_it() {
    let dir = tempfile::tempdir().unwrap();
    let graph = dir.path().join("g.ron");
    std::fs::write(&graph, writing_graph("out/ids.png")).unwrap();
    let cache = dir.path().join("cache");
    let run = |key: Option<&str>| {
        let mut c = regionink();
        c.args(["run", "--quiet", "--cache-dir"])
            .arg(&cache)
            .arg("--report")
            .arg(dir.path().join("r.json"))
            .arg(&graph);
        if let Some(k) = key {
            c.env("REGIONINK_CACHE_KEY", k);
        }
        let out = c.output().unwrap();
        assert!(out.status.success(), "{}", text(&out.stderr));
        let report: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.path().join("r.json")).unwrap()).unwrap();
        let statuses: Vec<String> =
            report["nodes"].as_array().unwrap().iter().map(|n| n["status"].as_str().unwrap().to_string()).collect();
        (statuses, text(&out.stderr))
    };
    let all = |s: &str| vec![s.to_string(); 4];
    assert_eq!(run(None).0, all("ran"));
    assert_eq!(run(None).0, all("cached"));
    // With the key, the records written without it are not used: everything runs again.
    let (statuses, err) = run(Some("farm secret"));
    assert_eq!(statuses, all("ran"), "{err}");
    assert!(err.contains("not authenticated: written without REGIONINK_CACHE_KEY"), "{err}");
    assert_eq!(run(Some("farm secret")).0, all("cached"));
    // Another key is as good as none.
    assert_eq!(run(Some("another secret")).0, all("ran"));

    // A key that is set but empty is refused rather than taken for protection.
    let out = regionink().args(["run", "--quiet"]).arg(&graph).env("REGIONINK_CACHE_KEY", "").output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("REGIONINK_CACHE_KEY is set but empty"));
}

#[test]
fn watch_mode_refuses_an_exec_node_until_the_graph_no_longer_has_one() {
    let dir = tempfile::tempdir().unwrap();
    let marker = dir.path().join("marker");
    let graph = dir.path().join("g.ron");
    std::fs::write(&graph, exec_graph(&marker)).unwrap();
    let mut w = common::watch::Watch::start(&graph);
    w.expect("node `hook` would run a program");
    w.expect("[watch] run 1: the graph is invalid");
    assert!(!marker.exists());
    // An edit that drops the exec node runs.
    w.mark();
    common::watch::save(&graph, &writing_graph("out/ids.png"));
    w.expect("[watch] run 2: ok");
    assert!(dir.path().join("out/ids.png").is_file());
    assert!(!marker.exists());
}
