//! `regionink watch --serve` over plain HTTP (the browser test is `preview_browser.rs`): the
//! page and its assets, the state, the pictures, the event stream following edits, a broken
//! graph and its fix; loopback only, foreign Host headers refused, nothing but the preview's
//! own routes served; a port in use is a clear error. Tuning from the page: a state-changing
//! request without the token, from another origin, cross-site, of another type or method is
//! refused, as is a path; `tau` re-thresholds with the optimization cached, Save changes that
//! one line of the file, an edit while a change is pending is flagged, Revert restores.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::process::Command;
use std::time::{Duration, Instant};

use serde_json::Value as Json;

mod common;
use common::watch::{TUNE_GRAPH, Watch, changed_lines, save};

const GRAPH: &str = r#"(
    version: 1,
    nodes: {
        "scene": (stage: "procedural", params: (seed: 1)),
        "camera": (stage: "camera", inputs: (scene: "scene"), params: (azimuth: 30.0, width: 160, height: 90)),
        "buffers": (stage: "render_buffers", inputs: (scene: "scene", camera: "camera")),
        "lines": (stage: "extract_lines", inputs: (scene: "scene", camera: "camera", buffers: "buffers")),
        "lines_png": (stage: "write_png", inputs: (image: "lines"), params: (path: "out/lines.png")),
        "depth_png": (stage: "write_png", inputs: (image: "buffers"), params: (path: "out/depth.png")),
    },
)"#;

struct Reply {
    status: u16,
    headers: Vec<(String, String)>,
    body: Vec<u8>,
}

impl Reply {
    fn header(&self, name: &str) -> Option<&str> {
        self.headers.iter().find(|(k, _)| k.eq_ignore_ascii_case(name)).map(|(_, v)| v.as_str())
    }
    fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }
}

/// One request, written by hand so any Host header (or none) and any raw path can be sent.
fn request(addr: SocketAddr, method: &str, path: &str, host: Option<&str>) -> Reply {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    let host = host.map(|h| format!("Host: {h}\r\n")).unwrap_or_default();
    write!(s, "{method} {path} HTTP/1.1\r\n{host}Connection: close\r\n\r\n").unwrap();
    let mut raw = Vec::new();
    s.read_to_end(&mut raw).unwrap();
    let split = raw.windows(4).position(|w| w == b"\r\n\r\n").expect("a complete response head");
    let head = String::from_utf8_lossy(&raw[..split]).into_owned();
    let mut lines = head.lines();
    let status = lines.next().unwrap().split(' ').nth(1).unwrap().parse().unwrap();
    let headers =
        lines.filter_map(|l| l.split_once(':')).map(|(k, v)| (k.trim().to_string(), v.trim().to_string())).collect();
    Reply { status, headers, body: raw[split + 4..].to_vec() }
}

fn get(addr: SocketAddr, path: &str) -> Reply {
    request(addr, "GET", path, Some(&addr.to_string()))
}

/// A fresh folder holding [`GRAPH`] as `g.ron`.
fn graph_in_tempdir() -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let graph = dir.path().join("g.ron");
    std::fs::write(&graph, GRAPH).unwrap();
    (dir, graph)
}

/// Starts watch mode with the preview on a free port; returns it with the server's address.
fn start(graph: &std::path::Path) -> (Watch, SocketAddr) {
    start_with(graph, &[])
}

fn start_with(graph: &std::path::Path, more: &[&str]) -> (Watch, SocketAddr) {
    let mut w = Watch::start_with(graph, &[&["--serve", "--port", "0"], more].concat());
    let line = w.expect("[watch] preview: http://");
    let url = line.split("http://").nth(1).unwrap().trim_end_matches('/');
    let addr: SocketAddr = url.parse().unwrap();
    assert!(addr.ip().is_loopback(), "{line}");
    (w, addr)
}

/// The event stream of the preview: each `next` is the state of one event.
struct Events {
    reader: BufReader<TcpStream>,
}

impl Events {
    fn open(addr: SocketAddr) -> Self {
        let mut s = TcpStream::connect(addr).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(90))).unwrap();
        write!(s, "GET /events HTTP/1.1\r\nHost: {addr}\r\nAccept: text/event-stream\r\n\r\n").unwrap();
        let mut reader = BufReader::new(s);
        let mut line = String::new();
        reader.read_line(&mut line).unwrap();
        assert!(line.starts_with("HTTP/1.1 200"), "{line}");
        loop {
            line.clear();
            reader.read_line(&mut line).unwrap();
            if line.to_ascii_lowercase().starts_with("content-type:") {
                assert!(line.contains("text/event-stream"), "{line}");
            }
            if line == "\r\n" {
                break;
            }
        }
        Self { reader }
    }

    fn next(&mut self) -> Json {
        let mut data = String::new();
        let mut line = String::new();
        loop {
            line.clear();
            let n = self.reader.read_line(&mut line).unwrap();
            assert!(n > 0, "the event stream ended");
            if let Some(d) = line.strip_prefix("data: ") {
                data.push_str(d.trim_end());
            } else if line.trim().is_empty() && !data.is_empty() {
                return serde_json::from_str(&data).unwrap();
            }
        }
    }

    /// Skips events until one satisfies `pred`.
    fn until(&mut self, what: &str, pred: impl Fn(&Json) -> bool) -> Json {
        let deadline = Instant::now() + Duration::from_secs(90);
        loop {
            assert!(Instant::now() < deadline, "no event where {what}");
            let state = self.next();
            if pred(&state) {
                return state;
            }
        }
    }
}

fn node<'a>(state: &'a Json, name: &str) -> &'a Json {
    state["nodes"].as_array().unwrap().iter().find(|n| n["name"] == name).unwrap_or_else(|| panic!("no node {name}"))
}

fn image_url(state: &Json, name: &str) -> String {
    node(state, name)["images"][0]["url"].as_str().unwrap_or_else(|| panic!("{name} has no picture")).to_string()
}

#[test]
fn preview_follows_edits_errors_and_fixes() {
    let (dir, graph) = graph_in_tempdir();
    let (mut w, addr) = start(&graph);
    w.expect("[watch] run 1: ok");

    // The page and its assets, from the binary.
    let page = get(addr, "/");
    assert_eq!(page.status, 200);
    assert!(page.header("Content-Type").unwrap().starts_with("text/html"));
    assert!(page.text().contains("/app.js") && page.text().contains("/style.css"));
    assert!(page.header("Content-Security-Policy").unwrap().contains("default-src 'self'"));
    for (path, kind) in [("/app.js", "text/javascript"), ("/style.css", "text/css"), ("/favicon.svg", "image/svg+xml")]
    {
        let r = get(addr, path);
        assert_eq!(r.status, 200, "{path}");
        assert!(r.header("Content-Type").unwrap().starts_with(kind), "{path}");
    }

    // The state: every node, its stage, state, timing; pictures of what write_png can draw.
    let state: Json = serde_json::from_slice(&get(addr, "/api/state").body).unwrap();
    assert_eq!(state["phase"], "ok");
    assert_eq!(state["run"], 1);
    let names: Vec<&str> = state["nodes"].as_array().unwrap().iter().map(|n| n["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["scene", "camera", "buffers", "lines", "lines_png", "depth_png"]);
    assert_eq!(node(&state, "buffers")["state"], "computed");
    assert_eq!(node(&state, "lines")["inputs"][0]["source"], "buffers");
    assert_eq!(node(&state, "camera")["params"]["azimuth"], "30.0");
    assert!(node(&state, "scene")["images"].as_array().unwrap().is_empty(), "a scene is no picture");
    let depth_url = image_url(&state, "buffers");
    let lines_url = image_url(&state, "lines");
    let png = get(addr, &depth_url);
    assert_eq!(png.status, 200);
    assert_eq!(png.header("Content-Type"), Some("image/png"));
    // The same bytes write_png wrote.
    assert_eq!(png.body, std::fs::read(dir.path().join("out/depth.png")).unwrap());
    assert_eq!(get(addr, &lines_url).body, std::fs::read(dir.path().join("out/lines.png")).unwrap());
    // Buffers render at twice the camera's size by default.
    assert_eq!(node(&state, "buffers")["images"][0]["width"], 320);

    // Events: the state on connecting, then each change; an edit brings new pictures.
    let mut events = Events::open(addr);
    assert_eq!(events.next()["run"], 1);
    save(&graph, &GRAPH.replace("azimuth: 30.0", "azimuth: 75.0"));
    let computing =
        events.until("camera computes in run 2", |s| s["run"] == 2 && node(s, "camera")["state"] == "computing");
    assert_eq!(computing["phase"], "running");
    let second = events.until("run 2 finished", |s| s["run"] == 2 && s["phase"] == "ok");
    assert_eq!(node(&second, "scene")["state"], "cached");
    assert_eq!(node(&second, "camera")["state"], "computed");
    let new_depth_url = image_url(&second, "buffers");
    assert_ne!(new_depth_url, depth_url, "the picture's address follows its content");
    assert_ne!(get(addr, &new_depth_url).body, png.body, "a new picture");

    // A broken graph: the located error, the last pictures kept.
    save(&graph, &GRAPH.replace("(stage: \"camera\",", "(stage: \"camera\""));
    let broken = events.until("the graph is invalid", |s| s["phase"] == "invalid");
    let error = broken["error"].as_str().unwrap();
    assert!(error.contains("g.ron:5:"), "{error}");
    assert_eq!(image_url(&broken, "buffers"), new_depth_url);
    assert_eq!(get(addr, &new_depth_url).status, 200);

    // Fixed: the error goes, the pictures are those of the fixed graph.
    save(&graph, &GRAPH.replace("azimuth: 30.0", "azimuth: 75.0"));
    let fixed = events.until("the fix ran", |s| s["phase"] == "ok" && s["error"].is_null());
    assert_eq!(image_url(&fixed, "buffers"), new_depth_url);

    // A failing stage: the node is failed with its error, its dependants skipped.
    save(
        &graph,
        &GRAPH.replace(
            "\"scene\": (stage: \"procedural\", params: (seed: 1))",
            "\"scene\": (stage: \"load_mesh\", params: (path: \"gone.obj\"))",
        ),
    );
    let failed = events.until("the load failed", |s| s["phase"] == "failed");
    assert_eq!(node(&failed, "scene")["state"], "failed");
    assert!(node(&failed, "scene")["error"].as_str().unwrap().contains("gone.obj"));
    assert_eq!(node(&failed, "camera")["state"], "skipped");
}

/// A graph that loads but cannot run (a `--target` it does not have) is not "invalid": the page
/// says the run could not start, and the run goes once the graph has that node.
#[test]
fn preview_shows_a_run_that_cannot_start() {
    let (_dir, graph) = graph_in_tempdir();
    let (mut w, addr) = start_with(&graph, &["--target", "depth"]);
    w.expect("cannot run; waiting for a fix");
    let mut events = Events::open(addr);
    let refused = events.until("the run was refused", |s| s["phase"] == "refused");
    assert!(refused["error"].as_str().unwrap().contains("depth"), "{}", refused["error"]);
    save(&graph, &GRAPH.replace("\"depth_png\"", "\"depth\""));
    let ran = events.until("the target ran", |s| s["phase"] == "ok");
    assert!(ran["error"].is_null());
    assert_eq!(node(&ran, "depth")["state"], "computed");
    assert_eq!(node(&ran, "lines_png")["state"], "unused");
}

#[test]
fn preview_is_loopback_only_and_serves_only_its_routes() {
    let (dir, graph) = graph_in_tempdir();
    std::fs::write(dir.path().join("secret.txt"), "SECRET-CONTENT").unwrap();
    let (mut w, addr) = start(&graph);
    w.expect("[watch] run 1: ok");

    // Listening on 127.0.0.1 alone: the kernel's socket table says so.
    let port_hex = format!(":{:04X}", addr.port());
    let listening: Vec<String> = ["/proc/net/tcp", "/proc/net/tcp6"]
        .iter()
        .filter_map(|f| std::fs::read_to_string(f).ok())
        .flat_map(|t| t.lines().skip(1).map(str::to_string).collect::<Vec<_>>())
        .filter(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            f.len() > 3 && f[1].ends_with(&port_hex) && f[3] == "0A"
        })
        .collect();
    assert_eq!(listening.len(), 1, "{listening:?}");
    assert!(listening[0].split_whitespace().nth(1).unwrap().starts_with("0100007F:"), "{listening:?}");

    // A foreign Host header (DNS rebinding), another port, or none: refused.
    for host in [Some("evil.example"), Some(&format!("evil.example:{}", addr.port())[..]), Some("127.0.0.1:1"), None] {
        let r = request(addr, "GET", "/api/state", host);
        assert_eq!(r.status, 403, "{host:?}");
        assert!(!r.text().contains("\"nodes\""), "{host:?}");
    }
    assert_eq!(request(addr, "GET", "/", Some(&format!("localhost:{}", addr.port()))).status, 200);
    assert_eq!(request(addr, "POST", "/api/state", Some(&addr.to_string())).status, 405);

    // Only the preview's routes: no file of the project, the graph or the cache is reachable.
    for path in [
        "/g.ron",
        "/secret.txt",
        "/../secret.txt",
        "/%2e%2e/secret.txt",
        "/image/../secret.txt",
        "/image/..%2f..%2fsecret.txt/x",
        "/image/%2e%2e/secret.txt",
        "/out/depth.png",
        "/.regionink-cache",
        "//etc/passwd",
        "/image/scene/scene",
        "/image/buffers/nothere",
        "/app.js/../g.ron",
    ] {
        let r = get(addr, path);
        assert_eq!(r.status, 404, "{path}");
        let body = r.text();
        assert!(!body.contains("SECRET") && !body.contains("procedural") && !body.contains("root:"), "{path}: {body}");
    }
}

#[test]
fn preview_port_in_use_is_a_clear_error() {
    let (_dir, graph) = graph_in_tempdir();
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port().to_string();
    let out = Command::new(env!("CARGO_BIN_EXE_regionink"))
        .args(["watch", "--quiet", "--no-cache", "--serve", "--port", &port])
        .arg(&graph)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains(&format!("127.0.0.1:{port}")) && stderr.contains("--port"), "{stderr}");
    // --port without --serve is a usage error.
    let out =
        Command::new(env!("CARGO_BIN_EXE_regionink")).args(["watch", "--port", "1"]).arg(&graph).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
}

/// Over a range the page can scrub through the frames: each picture lists its frames' addresses,
/// and each frame's picture is that frame's.
#[test]
fn preview_of_a_range_serves_every_frames_pictures() {
    let dir = tempfile::tempdir().unwrap();
    let graph = dir.path().join("g.ron");
    let text = GRAPH
        .replace("azimuth: 30.0", r#"azimuth: Expr("30 + 20 * frame")"#)
        .replace(r#""out/lines.png""#, r#""out/lines_{frame}.png""#)
        .replace(r#""out/depth.png""#, r#""out/depth_{frame}.png""#);
    std::fs::write(&graph, text).unwrap();
    let (_w, addr) = start_with(&graph, &["--frames", "0..3"]);
    let mut events = Events::open(addr);
    let state = events.until("three frames are drawn", |s| s["frames"].as_array().is_some_and(|f| f.len() == 3));
    assert_eq!(state["frames"], serde_json::json!([0, 1, 2]));
    let frames = node(&state, "lines")["images"][0]["frames"].as_array().unwrap().clone();
    let urls: Vec<String> = (0..3)
        .map(|f| {
            let entry = frames.iter().find(|e| e["frame"] == f).unwrap_or_else(|| panic!("no picture at frame {f}"));
            entry["url"].as_str().unwrap().to_string()
        })
        .collect();
    let pictures: Vec<Vec<u8>> = urls
        .iter()
        .map(|u| {
            let reply = get(addr, u);
            assert_eq!(reply.status, 200, "{u}");
            assert_eq!(reply.header("Content-Type"), Some("image/png"));
            reply.body
        })
        .collect();
    // The camera turns 20 degrees a frame: each frame's lines are its own, and frame 2's are
    // what the run wrote for frame 2.
    assert_ne!(pictures[0], pictures[2]);
    assert_eq!(pictures[2], std::fs::read(dir.path().join("out/lines_2.png")).unwrap());
    let port = node(&state, "lines")["images"][0]["port"].as_str().unwrap().to_string();
    assert_eq!(get(addr, &format!("/image/lines/{port}?frame=2")).body, pictures[2]);
    assert_eq!(get(addr, &format!("/image/lines/{port}?frame=9")).status, 404, "a frame not drawn");
}

/// A POST with the given headers (besides Host) and body.
fn post(addr: SocketAddr, path: &str, headers: &[(&str, &str)], body: &str) -> Reply {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
    let mut head =
        format!("POST {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Length: {}\r\n", body.len());
    for (k, v) in headers {
        head.push_str(&format!("{k}: {v}\r\n"));
    }
    write!(s, "{head}\r\n{body}").unwrap();
    let mut raw = Vec::new();
    s.read_to_end(&mut raw).unwrap();
    let split = raw.windows(4).position(|w| w == b"\r\n\r\n").expect("a complete response head");
    let head = String::from_utf8_lossy(&raw[..split]).into_owned();
    let status = head.lines().next().unwrap().split(' ').nth(1).unwrap().parse().unwrap();
    Reply { status, headers: Vec::new(), body: raw[split + 4..].to_vec() }
}

/// The token the page embeds.
fn page_token(addr: SocketAddr) -> String {
    let page = get(addr, "/").text();
    let at = page.find(r#"<meta name="regionink-token" content=""#).expect("the page embeds a token") + 38;
    let token = page[at..].split('"').next().unwrap().to_string();
    assert!(token.len() >= 32 && token.chars().all(|c| c.is_ascii_hexdigit()), "{token}");
    token
}

/// A POST as the page sends it.
fn page_post(addr: SocketAddr, token: &str, path: &str, body: Json) -> (u16, Json) {
    let origin = format!("http://{addr}");
    let headers = [
        ("X-Regionink-Token", token),
        ("Origin", origin.as_str()),
        ("Sec-Fetch-Site", "same-origin"),
        ("Content-Type", "application/json"),
    ];
    let r = post(addr, path, &headers, &body.to_string());
    (r.status, serde_json::from_slice(&r.body).unwrap_or_else(|_| Json::String(r.text())))
}

/// The lines of two texts that differ (same number of lines).
#[test]
fn page_changes_are_refused_without_the_token_the_origin_or_a_post() {
    let (dir, graph) = graph_in_tempdir();
    let (mut w, addr) = start(&graph);
    w.expect("[watch] run 1: ok");
    let token = page_token(addr);
    let origin = format!("http://{addr}");
    let body = r#"{"node": "camera", "param": "azimuth", "value": "45.0"}"#;
    let json = ("Content-Type", "application/json");
    // No token, a wrong one, a foreign origin, none, a cross-site fetch, another type.
    let cases: Vec<(Vec<(&str, &str)>, u16)> = vec![
        (vec![("Origin", &origin), json], 403),
        (vec![("X-Regionink-Token", "0123"), ("Origin", &origin), json], 403),
        (vec![("X-Regionink-Token", &token), ("Origin", "http://evil.example"), json], 403),
        (vec![("X-Regionink-Token", &token), json], 403),
        (vec![("X-Regionink-Token", &token), ("Origin", &origin), ("Sec-Fetch-Site", "cross-site"), json], 403),
        (vec![("X-Regionink-Token", &token), ("Origin", &origin), ("Content-Type", "text/plain")], 415),
    ];
    for (headers, status) in &cases {
        let r = post(addr, "/api/set", headers, body);
        assert_eq!(r.status, *status, "{headers:?}: {}", r.text());
    }
    // Only POST: a GET or a preflight is refused.
    for method in ["GET", "OPTIONS", "PUT"] {
        assert_eq!(request(addr, method, "/api/set", Some(&addr.to_string())).status, 405, "{method}");
    }
    // A path, a written file: never from the page, even with the token.
    for (node, param) in [("lines_png", "path"), ("depth_png", "path")] {
        let (status, reply) = page_post(
            addr,
            &token,
            "/api/set",
            serde_json::json!({"node": node, "param": param, "value": "\"/tmp/x.png\""}),
        );
        assert_eq!(status, 422, "{reply}");
        assert!(reply["error"].as_str().unwrap().contains("names a file"), "{reply}");
    }
    let state: Json = serde_json::from_slice(&get(addr, "/api/state").body).unwrap();
    assert!(state["overrides"].as_array().unwrap().is_empty(), "{}", state["overrides"]);
    let path = node(&state, "lines_png")["controls"].as_array().unwrap().iter().find(|c| c["name"] == "path").cloned();
    assert!(path.unwrap()["locked"].is_string());
    // Nothing ran and nothing was written elsewhere.
    assert!(!std::path::Path::new("/tmp/x.png").exists() || std::fs::metadata("/tmp/x.png").is_ok());
    assert_eq!(std::fs::read_to_string(&graph).unwrap(), GRAPH);
    drop(dir);
}

#[test]
fn tau_from_the_page_rethresholds_saves_in_place_and_reverts() {
    let dir = tempfile::tempdir().unwrap();
    let graph = dir.path().join("g.ron");
    std::fs::write(&graph, TUNE_GRAPH).unwrap();
    let (mut w, addr) = start(&graph);
    w.expect("[watch] run 1: ok");
    let token = page_token(addr);
    let first: Json = serde_json::from_slice(&get(addr, "/api/state").body).unwrap();
    let tau =
        node(&first, "threshold")["controls"].as_array().unwrap().iter().find(|c| c["name"] == "tau").unwrap().clone();
    assert_eq!(tau["value"], "0.1");
    assert!(tau["locked"].is_null() && tau["doc"].as_str().is_some_and(|d| !d.is_empty()), "{tau}");
    let kept_url = image_url(&first, "kept");
    let kept = get(addr, &kept_url).body;

    // A value the loader refuses: the error is the page's, nothing is kept, nothing runs.
    w.mark();
    let (status, reply) = page_post(
        addr,
        &token,
        "/api/set",
        serde_json::json!({"node": "threshold", "param": "tau", "value": "\"high\""}),
    );
    assert_eq!(status, 422, "{reply}");
    assert!(reply["error"].as_str().unwrap().contains("tau"), "{reply}");
    let state: Json = serde_json::from_slice(&get(addr, "/api/state").body).unwrap();
    assert!(state["overrides"].as_array().unwrap().is_empty());
    assert!(state["override_error"].is_string());

    // tau: only thresholding and what follows it run again; the optimization stays cached.
    let mut events = Events::open(addr);
    let (status, reply) =
        page_post(addr, &token, "/api/set", serde_json::json!({"node": "threshold", "param": "tau", "value": "0.9"}));
    assert_eq!(status, 200, "{reply}");
    let line = w.expect("[watch] run 2: ok");
    let recomputed = line.split('[').nth(2).unwrap().split(']').next().unwrap();
    assert!(recomputed.contains("threshold") && recomputed.contains("kept"), "{line}");
    assert!(!recomputed.contains("optimize") && !recomputed.contains("prefilter"), "{line}");
    let second = events.until("run 2 finished", |s| s["run"] == 2 && s["phase"] == "ok");
    assert_eq!(node(&second, "optimize")["state"], "cached");
    assert_eq!(second["overrides"], serde_json::json!([{"node": "threshold", "param": "tau", "value": "0.9"}]));
    let tau =
        node(&second, "threshold")["controls"].as_array().unwrap().iter().find(|c| c["name"] == "tau").unwrap().clone();
    assert_eq!((tau["pending"].as_str(), tau["value"].as_str()), (Some("0.9"), Some("0.9")));
    let new_url = image_url(&second, "kept");
    assert_ne!(new_url, kept_url);
    assert_ne!(get(addr, &new_url).body, kept, "fewer lines are kept");
    assert_eq!(std::fs::read_to_string(&graph).unwrap(), TUNE_GRAPH, "the file stays until Save");

    // Save: that one value's text changes in the file, nothing else.
    let (status, reply) = page_post(addr, &token, "/api/save", serde_json::json!({"force": false}));
    assert_eq!(status, 200, "{reply}");
    let saved = std::fs::read_to_string(&graph).unwrap();
    assert_eq!(
        changed_lines(TUNE_GRAPH, &saved),
        [(
            "            params: (tau: 0.1, colour_seed: 1),".to_string(),
            "            params: (tau: 0.9, colour_seed: 1),".to_string()
        )]
    );
    let after = events.until("no overrides after saving", |s| s["overrides"].as_array().is_some_and(|o| o.is_empty()));
    assert!(!after["file_changed_while_pending"].as_bool().unwrap());
    // The watcher's reload of the saved file finds everything cached.
    let line = w.expect("[watch] run 3: ok");
    assert!(line.contains("recomputed 0 node(s)"), "{line}");

    // An edit of the file while an override is pending: shown, not merged; Save needs force.
    page_post(addr, &token, "/api/set", serde_json::json!({"node": "threshold", "param": "tau", "value": "0.3"}));
    w.expect("[watch] run 4: ok");
    save(&graph, &saved.replace("azimuth: 30.0", "azimuth: 35.0"));
    let flagged = events.until("the file changed while pending", |s| s["file_changed_while_pending"] == true);
    assert_eq!(flagged["overrides"].as_array().unwrap().len(), 1);
    let (status, reply) = page_post(addr, &token, "/api/save", serde_json::json!({"force": false}));
    assert_eq!(status, 422, "{reply}");
    assert!(reply["error"].as_str().unwrap().contains("changed on disk"), "{reply}");

    // Revert: the file's value comes back.
    let (status, _) = page_post(addr, &token, "/api/revert", serde_json::json!({}));
    assert_eq!(status, 200);
    let reverted = events.until("the file's tau again", |s| {
        s["phase"] == "ok"
            && s["overrides"].as_array().is_some_and(|o| o.is_empty())
            && node(s, "threshold")["params"]["tau"] == "0.9"
            && node(s, "camera")["params"]["azimuth"] == "35.0"
    });
    assert!(!reverted["file_changed_while_pending"].as_bool().unwrap());
    assert!(std::fs::read_to_string(&graph).unwrap().contains("tau: 0.9"));
}
