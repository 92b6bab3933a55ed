//! The live preview in a real browser: headless Chromium (Debian's `chromium`, which `.ci/run`
//! installs; `CHROMIUM` names another) loads the page of `regionink watch --serve`; an edit of
//! the graph file shows the new picture without reloading the page, a broken graph shows its
//! located error inline, the fix clears it, and a click on a node opens it large with its
//! parameters and timing.
//!
//! Without a Chromium the test says so and passes, except under CI (`CI` set), where that is a
//! failure: CI must run it.
//!
//! `REGIONINK_PREVIEW_SCREENSHOT=DIR` keeps screenshots of each step there.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use headless_chrome::protocol::cdp::Page::CaptureScreenshotFormatOption;
use headless_chrome::{Browser, LaunchOptions, Tab};
use serde_json::Value as Json;

mod common;
use common::watch::{Watch, save};

const GRAPH: &str = r#"(
    version: 1,
    nodes: {
        "scene": (stage: "procedural", params: (seed: 1)),
        "camera": (stage: "camera", inputs: (scene: "scene"), params: (azimuth: 30.0, width: 240, height: 135)),
        "buffers": (stage: "render_buffers", inputs: (scene: "scene", camera: "camera"), params: (depth_scale: 1.0)),
        "lines": (stage: "extract_lines", inputs: (scene: "scene", camera: "camera", buffers: "buffers")),
        "normals": (stage: "visualize", inputs: (image: "buffers"), params: (channel: Normal)),
        "lines_png": (stage: "write_png", inputs: (image: "lines"), params: (path: "out/lines.png")),
        "normals_png": (stage: "write_png", inputs: (image: "normals"), params: (path: "out/normals.png")),
    },
)"#;

fn chromium() -> Option<PathBuf> {
    let candidates = std::env::var_os("CHROMIUM")
        .map(PathBuf::from)
        .into_iter()
        .chain(["/usr/bin/chromium", "/usr/bin/chromium-browser", "/usr/bin/google-chrome"].map(PathBuf::from));
    candidates.into_iter().find(|p| p.is_file())
}

/// Evaluates `js` in the page; its value as JSON (`null` for undefined).
fn eval(tab: &Tab, js: &str) -> Json {
    tab.evaluate(js, false).unwrap_or_else(|e| panic!("evaluating {js}: {e}")).value.unwrap_or(Json::Null)
}

/// Polls `js` until it gives something other than `null`/`false`; returns that.
fn wait_for(tab: &Tab, what: &str, js: &str) -> Json {
    let deadline = Instant::now() + Duration::from_secs(90);
    loop {
        let v = eval(tab, js);
        if !(v.is_null() || v == Json::Bool(false)) {
            return v;
        }
        if Instant::now() > deadline {
            let body = eval(tab, "document.body.innerText");
            panic!("the page never showed {what}; it shows:\n{body}");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The address of a node's thumbnail once it is loaded and `pred_js` (on `img`) holds.
fn thumb(tab: &Tab, node: &str, what: &str, pred_js: &str) -> String {
    let js = format!(
        r#"(() => {{ const img = document.querySelector('figure.thumb[data-node="{node}"] img');
            return img && img.complete && img.naturalWidth > 0 && ({pred_js}) ? img.getAttribute('src') : null; }})()"#
    );
    wait_for(tab, what, &js).as_str().unwrap().to_string()
}

fn screenshot(tab: &Tab, name: &str) {
    let Some(dir) = std::env::var_os("REGIONINK_PREVIEW_SCREENSHOT") else { return };
    let png = tab.capture_screenshot(CaptureScreenshotFormatOption::Png, None, None, true).unwrap();
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(PathBuf::from(dir).join(format!("{name}.png")), png).unwrap();
}

#[test]
fn browser_sees_edits_errors_and_fixes_live() {
    let Some(chromium) = chromium() else {
        assert!(std::env::var_os("CI").is_none(), "CI must run the browser test: install Debian's chromium");
        eprintln!("skipped: no Chromium found (install Debian's chromium, or set CHROMIUM)");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let graph = dir.path().join("g.ron");
    std::fs::write(&graph, GRAPH).unwrap();
    let mut w = Watch::start_with(&graph, &["--serve", "--port", "0"]);
    let url = w.expect("[watch] preview: http://").split_whitespace().last().unwrap().to_string();
    w.expect("[watch] run 1: ok");

    let profile = tempfile::tempdir().unwrap();
    let user_data = format!("--user-data-dir={}", profile.path().display());
    // This machine's network is closed: Chromium must not try to reach Google's services.
    let flags = [
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-extensions",
        "--disable-default-apps",
        user_data.as_str(),
    ];
    let browser = Browser::new(
        LaunchOptions::default_builder()
            .path(Some(chromium))
            .headless(true)
            .sandbox(false)
            .window_size(Some((1400, 900)))
            .idle_browser_timeout(Duration::from_secs(300))
            .args(flags.iter().map(std::ffi::OsStr::new).collect())
            .build()
            .unwrap(),
    )
    .expect("Chromium starts");
    let tab = browser.new_tab().unwrap();
    tab.set_default_timeout(Duration::from_secs(60));
    tab.navigate_to(&url).unwrap().wait_until_navigated().unwrap();

    // The first run's pictures and the graph.
    let first_normals = thumb(&tab, "normals", "the normals picture", "img.naturalWidth === 240");
    let first_lines = thumb(&tab, "lines", "the lines picture", "true");
    assert_eq!(eval(&tab, "document.querySelectorAll('#dag g.node').length"), 7);
    assert_eq!(eval(&tab, "document.querySelectorAll('#dag path.edge').length"), 9);
    assert_eq!(eval(&tab, r#"document.querySelector('#dag g.node[data-node="normals"]').dataset.state"#), "computed");
    assert_eq!(eval(&tab, "document.getElementById('error').hidden"), true);
    screenshot(&tab, "1-first-run");
    // A mark that a reload would lose.
    eval(&tab, "window.__sameDocument = 'yes'");

    // An edit: new pictures arrive by themselves.
    save(&graph, &GRAPH.replace("azimuth: 30.0", "azimuth: 80.0"));
    let new_normals =
        thumb(&tab, "normals", "a new normals picture", &format!("img.getAttribute('src') !== '{first_normals}'"));
    thumb(&tab, "lines", "a new lines picture", &format!("img.getAttribute('src') !== '{first_lines}'"));
    assert_ne!(new_normals, first_normals);
    assert_eq!(eval(&tab, "window.__sameDocument"), "yes", "the page was not reloaded");
    assert_eq!(eval(&tab, r#"document.querySelector('#dag g.node[data-node="scene"]').dataset.state"#), "cached");
    screenshot(&tab, "2-edited");

    // A broken graph: the located error inline; the last pictures stay.
    save(&graph, &GRAPH.replace("(stage: \"camera\",", "(stage: \"camera\""));
    let error = wait_for(
        &tab,
        "the graph's error",
        "(() => { const e = document.getElementById('error'); return !e.hidden && e.innerText.includes('g.ron:5:') ? e.innerText : null; })()",
    );
    assert!(error.as_str().unwrap().contains("error:"), "{error}");
    assert_eq!(eval(&tab, "document.body.dataset.phase"), "invalid");
    assert_eq!(thumb(&tab, "normals", "the kept picture", "true"), new_normals);
    screenshot(&tab, "3-broken");

    // Fixed: the error goes; the pictures are the fixed graph's.
    save(&graph, &GRAPH.replace("azimuth: 30.0", "azimuth: 80.0"));
    wait_for(
        &tab,
        "the error cleared",
        "document.getElementById('error').hidden && document.body.dataset.phase === 'ok'",
    );
    assert_eq!(thumb(&tab, "normals", "the picture after the fix", "true"), new_normals);
    assert_eq!(eval(&tab, "window.__sameDocument"), "yes");

    // A click on a node: its output large, its parameters and timing.
    tab.wait_for_element(r#"#dag g.node[data-node="normals"]"#).unwrap().click().unwrap();
    wait_for(&tab, "the node's detail", "document.getElementById('detail').open");
    assert_eq!(eval(&tab, "document.getElementById('detail-name').textContent"), "normals");
    assert_eq!(eval(&tab, "document.querySelector('#detail-params td').textContent"), "Normal");
    let big = wait_for(
        &tab,
        "the large picture",
        "(() => { const i = document.querySelector('#detail-images img'); return i && i.complete && i.naturalWidth > 0 ? i.getBoundingClientRect().width : null; })()",
    );
    let thumb_width =
        eval(&tab, r#"document.querySelector('figure.thumb[data-node="normals"] img').getBoundingClientRect().width"#);
    assert!(big.as_f64().unwrap() > thumb_width.as_f64().unwrap(), "large: {big}, thumbnail: {thumb_width}");
    let timing = eval(&tab, "document.getElementById('detail-timing').textContent");
    assert!(timing.as_str().unwrap().contains(" s") || timing.as_str().unwrap().contains("ms"), "{timing}");
    screenshot(&tab, "4-detail");
    // The camera's parameters, as the fixed graph wrote them.
    eval(&tab, "document.getElementById('detail').close()");
    tab.wait_for_element(r#"#dag g.node[data-node="camera"]"#).unwrap().click().unwrap();
    let params = wait_for(
        &tab,
        "the camera's parameters",
        "(() => { const t = document.getElementById('detail-params').innerText; return t.includes('azimuth') ? t : null; })()",
    );
    assert!(params.as_str().unwrap().contains("80.0"), "{params}");
}
