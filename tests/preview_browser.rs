//! The live preview in a real browser: headless Chromium (Debian's `chromium`, which `.ci/run`
//! installs; `CHROMIUM` names another) loads the page of `regionink watch --serve`; an edit of
//! the graph file shows the new picture without reloading the page, a broken graph shows its
//! located error inline, the fix clears it, and a click on a node opens it large with its
//! parameters and timing.
//!
//! Chromium is driven over its DevTools protocol by the few commands this test needs (module
//! [`cdp`]): a page, JavaScript evaluation, a mouse click, a screenshot.
//!
//! Without a Chromium the test says so and passes, except under CI (`CI` set), where that is a
//! failure: CI must run it.
//!
//! The tuning test moves the threshold's tau slider with the mouse, waits for the new kept lines,
//! presses Save and checks the file changed in that value's line alone; then the large picture
//! zooms with the wheel and shows 1:1, and the compare view lists the pictures.
//!
//! The scrubber test draws a three-frame shot and moves the frame slider with the mouse: each
//! picture then shows that frame (the bytes the run wrote for it), and no node is left showing
//! as computing once the shot is drawn.
//!
//! `REGIONINK_PREVIEW_SCREENSHOT=DIR` keeps screenshots of each step there.

use std::path::PathBuf;

mod common;
use common::watch::{TUNE_GRAPH, Watch, changed_lines, save};

use cdp::Tab;

/// A headless Chromium with one page, over the DevTools protocol's WebSocket.
mod cdp {
    use std::io::{BufRead, BufReader};
    use std::net::TcpStream;
    use std::path::Path;
    use std::process::{Child, Command, Stdio};
    use std::time::{Duration, Instant};

    use serde_json::{Value as Json, json};
    use tungstenite::{Message, WebSocket};

    /// The browser process and its page.
    pub struct Tab {
        child: Child,
        socket: WebSocket<TcpStream>,
        session: String,
        next_id: u64,
        _profile: tempfile::TempDir,
    }

    impl Tab {
        /// Starts `chromium` headless with a fresh profile and opens a blank page of `width` x
        /// `height` CSS pixels.
        pub fn launch(chromium: &Path, width: u32, height: u32) -> Self {
            let profile = tempfile::tempdir().unwrap();
            // This machine's network is closed: Chromium must not try to reach Google's services.
            let mut child = Command::new(chromium)
                .args([
                    "--headless",
                    "--no-sandbox",
                    "--disable-gpu",
                    "--disable-quic",
                    "--no-first-run",
                    "--disable-background-networking",
                    "--disable-component-update",
                    "--disable-sync",
                    "--disable-extensions",
                    "--disable-default-apps",
                    "--remote-debugging-port=0",
                    &format!("--window-size={width},{height}"),
                    &format!("--user-data-dir={}", profile.path().display()),
                    "about:blank",
                ])
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap_or_else(|e| panic!("cannot start {}: {e}", chromium.display()));
            // Chromium prints where its DevTools listen; the rest of its log is drained.
            let (tx, rx) = std::sync::mpsc::channel();
            let stderr = child.stderr.take().unwrap();
            std::thread::spawn(move || {
                for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                    if let Some(url) = line.strip_prefix("DevTools listening on ") {
                        let _ = tx.send(url.trim().to_string());
                    }
                }
            });
            let Ok(url) = rx.recv_timeout(Duration::from_secs(60)) else {
                let _ = child.kill();
                panic!("Chromium never said where its DevTools listen");
            };
            let address = url.trim_start_matches("ws://").split('/').next().unwrap().to_string();
            let stream = TcpStream::connect(&address).unwrap();
            stream.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
            let (socket, _) =
                tungstenite::client(url.as_str(), stream).unwrap_or_else(|e| panic!("DevTools WebSocket {url}: {e}"));
            let mut tab = Self { child, socket, session: String::new(), next_id: 0, _profile: profile };
            // The page Chromium opened (the foreground one: a background tab may defer work).
            let deadline = Instant::now() + Duration::from_secs(60);
            let page = loop {
                let targets = tab.call("Target.getTargets", json!({}));
                let page = targets["targetInfos"]
                    .as_array()
                    .and_then(|list| list.iter().find(|t| t["type"] == "page").map(|t| t["targetId"].clone()));
                if let Some(page) = page {
                    break page;
                }
                assert!(Instant::now() < deadline, "Chromium opened no page: {targets}");
                std::thread::sleep(Duration::from_millis(50));
            };
            let attached = tab.call("Target.attachToTarget", json!({ "targetId": page, "flatten": true }));
            tab.session = attached["sessionId"].as_str().expect("a session").to_string();
            tab.call("Page.bringToFront", json!({}));
            let size = json!({ "width": width, "height": height, "deviceScaleFactor": 1, "mobile": false });
            tab.call("Emulation.setDeviceMetricsOverride", size);
            tab
        }

        /// Sends `method` (to the page once attached) and returns its result; events are skipped.
        fn call(&mut self, method: &str, params: Json) -> Json {
            self.next_id += 1;
            let id = self.next_id;
            let mut message = json!({ "id": id, "method": method, "params": params });
            if !self.session.is_empty() {
                message["sessionId"] = json!(self.session);
            }
            self.socket.send(Message::text(message.to_string())).unwrap_or_else(|e| panic!("{method}: {e}"));
            loop {
                let reply = match self.socket.read().unwrap_or_else(|e| panic!("{method}: no reply: {e}")) {
                    Message::Text(text) => serde_json::from_str::<Json>(text.as_str()).unwrap(),
                    Message::Close(frame) => panic!("{method}: Chromium closed the connection: {frame:?}"),
                    _ => continue,
                };
                if reply["id"] != json!(id) {
                    continue;
                }
                if let Some(error) = reply.get("error") {
                    panic!("{method}: {error}");
                }
                return reply["result"].clone();
            }
        }

        /// Loads `url` and waits for the document to be complete.
        pub fn navigate(&mut self, url: &str) {
            let r = self.call("Page.navigate", json!({ "url": url }));
            assert!(r.get("errorText").is_none(), "navigating to {url}: {r}");
            self.wait_for(&format!("{url} loaded"), "document.readyState === 'complete'");
        }

        /// Evaluates `js` in the page; its value as JSON (`null` for undefined).
        pub fn eval(&mut self, js: &str) -> Json {
            let r =
                self.call("Runtime.evaluate", json!({ "expression": js, "returnByValue": true, "awaitPromise": true }));
            if let Some(e) = r.get("exceptionDetails") {
                panic!("evaluating {js}: {e}");
            }
            r["result"].get("value").cloned().unwrap_or(Json::Null)
        }

        /// Polls `js` until it gives something other than `null`/`false`; returns that. After 90 s
        /// it fails with what the page shows.
        pub fn wait_for(&mut self, what: &str, js: &str) -> Json {
            let deadline = Instant::now() + Duration::from_secs(90);
            loop {
                let v = self.eval(js);
                if !(v.is_null() || v == Json::Bool(false)) {
                    return v;
                }
                if Instant::now() > deadline {
                    let body = self.eval("document.body.innerText");
                    let images = self.eval(
                        "[...document.querySelectorAll('img')].map((i) => `${i.getAttribute('src')} \
                         complete=${i.complete} width=${i.naturalWidth}`).join('\\n')",
                    );
                    panic!(
                        "the page never showed {what}; it shows:\n{body}\nimages:\n{}",
                        images.as_str().unwrap_or("")
                    );
                }
                std::thread::sleep(Duration::from_millis(100));
            }
        }

        /// Clicks the middle of the element `selector` names with the mouse, once it exists.
        pub fn click(&mut self, selector: &str) {
            self.click_at_fraction(selector, 0.5);
        }

        /// Clicks at `fraction` (0 to 1) of the width of the element `selector` names, at its
        /// middle height: where a slider's value is that fraction of its range.
        pub fn click_at_fraction(&mut self, selector: &str, fraction: f64) {
            let js = format!(
                "(() => {{ const e = document.querySelector({}); if (!e) return null; \
                 e.scrollIntoView({{block: 'center'}}); const r = e.getBoundingClientRect(); \
                 return [r.x + r.width * {fraction}, r.y + r.height / 2]; }})()",
                json!(selector)
            );
            let at = self.wait_for(&format!("an element {selector}"), &js);
            let (x, y) = (at[0].as_f64().unwrap(), at[1].as_f64().unwrap());
            for kind in ["mouseMoved", "mousePressed", "mouseReleased"] {
                self.call(
                    "Input.dispatchMouseEvent",
                    json!({ "type": kind, "x": x, "y": y, "button": "left", "clickCount": 1 }),
                );
            }
        }

        /// Turns the mouse wheel (`delta_y` < 0: away from the user) over the middle of `selector`.
        pub fn wheel(&mut self, selector: &str, delta_y: f64) {
            let js = format!(
                "(() => {{ const e = document.querySelector({}); if (!e) return null; \
                 const r = e.getBoundingClientRect(); return [r.x + r.width / 2, r.y + r.height / 2]; }})()",
                json!(selector)
            );
            let at = self.wait_for(&format!("an element {selector}"), &js);
            let (x, y) = (at[0].as_f64().unwrap(), at[1].as_f64().unwrap());
            self.call(
                "Input.dispatchMouseEvent",
                json!({ "type": "mouseWheel", "x": x, "y": y, "deltaX": 0, "deltaY": delta_y }),
            );
        }

        /// The page as a PNG.
        pub fn screenshot(&mut self) -> Vec<u8> {
            let r = self.call("Page.captureScreenshot", json!({ "format": "png" }));
            data_encoding::BASE64.decode(r["data"].as_str().unwrap().as_bytes()).unwrap()
        }
    }

    impl Drop for Tab {
        fn drop(&mut self) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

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

/// `regionink watch --serve` on a graph file in a new folder, and its page in a headless Chromium.
struct Preview {
    tab: Tab,
    _watch: Watch,
    graph: PathBuf,
    dir: tempfile::TempDir,
}

/// The watch of graph file `name` holding `text` in a new folder, its page open once the watch
/// printed `ready`; `None` (the test then passes) without a Chromium, except under CI.
fn open_preview(name: &str, text: &str, ready: &str) -> Option<Preview> {
    let chromium = chromium();
    let why = "no Chromium found (install Debian's chromium, or set CHROMIUM)";
    if common::skip("browser", chromium.is_none().then(|| why.to_string())) {
        return None;
    }
    let dir = tempfile::tempdir().unwrap();
    let graph = dir.path().join(name);
    std::fs::write(&graph, text).unwrap();
    let mut watch = Watch::start_with(&graph, &["--serve", "--port", "0"]);
    let url = watch.expect("[watch] preview: http://").split_whitespace().last().unwrap().to_string();
    watch.expect(ready);
    let mut tab = Tab::launch(&chromium?, 1400, 900);
    tab.navigate(&url);
    Some(Preview { tab, _watch: watch, graph, dir })
}

/// The address of a node's thumbnail once it is loaded and `pred_js` (on `img`) holds.
fn thumb(tab: &mut Tab, node: &str, what: &str, pred_js: &str) -> String {
    let js = format!(
        r#"(() => {{ const img = document.querySelector('figure.thumb[data-node="{node}"] img');
            return img && img.complete && img.naturalWidth > 0 && ({pred_js}) ? img.getAttribute('src') : null; }})()"#
    );
    tab.wait_for(what, &js).as_str().unwrap().to_string()
}

fn screenshot(tab: &mut Tab, name: &str) {
    let Some(dir) = std::env::var_os("REGIONINK_PREVIEW_SCREENSHOT") else { return };
    let png = tab.screenshot();
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(PathBuf::from(dir).join(format!("{name}.png")), png).unwrap();
}

#[test]
fn browser_sees_edits_errors_and_fixes_live() {
    let Some(mut preview) = open_preview("g.ron", GRAPH, "[watch] run 1: ok") else { return };
    let Preview { graph, tab, .. } = &mut preview;

    // The first run's pictures and the graph.
    let first_normals = thumb(tab, "normals", "the normals picture", "img.naturalWidth === 240");
    let first_lines = thumb(tab, "lines", "the lines picture", "true");
    assert_eq!(tab.eval("document.querySelectorAll('#dag g.node').length"), 7);
    assert_eq!(tab.eval("document.querySelectorAll('#dag path.edge').length"), 9);
    assert_eq!(tab.eval(r#"document.querySelector('#dag g.node[data-node="normals"]').dataset.state"#), "computed");
    assert_eq!(tab.eval("document.getElementById('error').hidden"), true);
    screenshot(tab, "1-first-run");
    // A mark that a reload would lose.
    tab.eval("window.__sameDocument = 'yes'");

    // An edit: new pictures arrive by themselves.
    save(graph, &GRAPH.replace("azimuth: 30.0", "azimuth: 80.0"));
    let new_normals =
        thumb(tab, "normals", "a new normals picture", &format!("img.getAttribute('src') !== '{first_normals}'"));
    thumb(tab, "lines", "a new lines picture", &format!("img.getAttribute('src') !== '{first_lines}'"));
    assert_ne!(new_normals, first_normals);
    assert_eq!(tab.eval("window.__sameDocument"), "yes", "the page was not reloaded");
    assert_eq!(tab.eval(r#"document.querySelector('#dag g.node[data-node="scene"]').dataset.state"#), "cached");
    screenshot(tab, "2-edited");

    // A broken graph: the located error inline; the last pictures stay.
    save(graph, &GRAPH.replace("(stage: \"camera\",", "(stage: \"camera\""));
    let error = tab.wait_for(
        "the graph's error",
        "(() => { const e = document.getElementById('error'); return !e.hidden && e.innerText.includes('g.ron:5:') ? e.innerText : null; })()",
    );
    assert!(error.as_str().unwrap().contains("error:"), "{error}");
    assert_eq!(tab.eval("document.body.dataset.phase"), "invalid");
    assert_eq!(thumb(tab, "normals", "the kept picture", "true"), new_normals);
    screenshot(tab, "3-broken");

    // Fixed: the error goes; the pictures are the fixed graph's.
    save(graph, &GRAPH.replace("azimuth: 30.0", "azimuth: 80.0"));
    tab.wait_for(
        "the error cleared",
        "document.getElementById('error').hidden && document.body.dataset.phase === 'ok'",
    );
    assert_eq!(thumb(tab, "normals", "the picture after the fix", "true"), new_normals);
    assert_eq!(tab.eval("window.__sameDocument"), "yes");

    // A click on a node: its output large, its parameters and timing.
    tab.click(r#"#dag g.node[data-node="normals"]"#);
    tab.wait_for("the node's detail", "document.getElementById('detail').open");
    assert_eq!(tab.eval("document.getElementById('detail-name').textContent"), "normals");
    assert_eq!(tab.eval("document.querySelector('#detail-params td').textContent"), "Normal");
    let big = tab.wait_for(
        "the large picture",
        "(() => { const i = document.querySelector('#detail-images img'); return i && i.complete && i.naturalWidth > 0 ? i.getBoundingClientRect().width : null; })()",
    );
    let thumb_width =
        tab.eval(r#"document.querySelector('figure.thumb[data-node="normals"] img').getBoundingClientRect().width"#);
    assert!(big.as_f64().unwrap() > thumb_width.as_f64().unwrap(), "large: {big}, thumbnail: {thumb_width}");
    let timing = tab.eval("document.getElementById('detail-timing').textContent");
    assert!(timing.as_str().unwrap().contains(" s") || timing.as_str().unwrap().contains("ms"), "{timing}");
    screenshot(tab, "4-detail");
    // The camera's parameters, as the fixed graph wrote them.
    tab.eval("document.getElementById('detail').close()");
    tab.click(r#"#dag g.node[data-node="camera"]"#);
    let params = tab.wait_for(
        "the camera's parameters",
        "(() => { const t = document.getElementById('detail-params').innerText; return t.includes('azimuth') ? t : null; })()",
    );
    assert!(params.as_str().unwrap().contains("80.0"), "{params}");
}

/// The bytes at `url`, fetched by the page, as a comma-separated string.
fn fetched(tab: &mut Tab, url: &str) -> String {
    let js = format!(
        "fetch({}).then((r) => r.arrayBuffer()).then((b) => Array.from(new Uint8Array(b)).join(','))",
        serde_json::json!(url)
    );
    tab.eval(&js).as_str().unwrap().to_string()
}

/// The tuning workflow in the browser: a node's controls, the tau slider moved with the mouse,
/// the new kept lines shown, Save writing that one value into the file.
#[test]
fn browser_tunes_tau_with_a_slider_and_saves() {
    let Some(mut preview) = open_preview("g.ron", TUNE_GRAPH, "[watch] run 1: ok") else { return };
    let Preview { graph, tab, .. } = &mut preview;
    let first = thumb(tab, "kept", "the kept lines", "true");
    let first_bytes = fetched(tab, &first);

    // The threshold's controls: tau is a slider over its declared range.
    tab.click(r#"#dag g.node[data-node="threshold"]"#);
    let slider = r#"#detail-controls tr[data-param="tau"] input[type="range"]"#;
    tab.wait_for("the tau slider", &format!("document.querySelector({}) !== null", serde_json::json!(slider)));
    assert_eq!(tab.eval(&format!("document.querySelector({}).max", serde_json::json!(slider))), "1");
    // An enum parameter is a menu of its variants.
    assert_eq!(
        tab.eval(r#"document.querySelector('#detail-controls tr[data-param="colours"] select') !== null"#),
        true,
        "an enum is a menu"
    );
    screenshot(tab, "5-controls");

    // The mouse moves tau to about 0.95: new kept lines arrive, other bytes.
    tab.click_at_fraction(slider, 0.95);
    let second = thumb(tab, "kept", "new kept lines", &format!("img.getAttribute('src') !== '{first}'"));
    assert_ne!(fetched(tab, &second), first_bytes, "the picture changed");
    tab.wait_for("the pending change", "!document.getElementById('detail-tuning').hidden");
    assert_eq!(std::fs::read_to_string(&graph).unwrap(), TUNE_GRAPH, "the file stays until Save");
    screenshot(tab, "6-tuned");

    // Save (in the node's view, which is modal): the file differs in that value alone.
    tab.click("#detail-save");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    let saved = loop {
        let text = std::fs::read_to_string(&graph).unwrap();
        if text != TUNE_GRAPH {
            break text;
        }
        assert!(std::time::Instant::now() < deadline, "Save did not write the file");
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    let changed = changed_lines(TUNE_GRAPH, &saved);
    assert_eq!(changed.len(), 1, "{changed:?}");
    let (before, after) = &changed[0];
    assert_eq!(before, "            params: (tau: 0.1, colour_seed: 1),");
    let tau: f64 = after
        .strip_prefix("            params: (tau: ")
        .and_then(|r| r.strip_suffix(", colour_seed: 1),"))
        .unwrap_or_else(|| panic!("{after}"))
        .parse()
        .unwrap();
    // Near the right end of the range (the thumb's width shifts the exact value).
    assert!(tau > 0.85 && tau <= 1.0, "{after}");
    tab.wait_for("no pending change after saving", "document.getElementById('detail-tuning').hidden");

    // Looking: the kept lines large, zoomed in by the wheel, then 1:1 and fit.
    tab.eval("document.getElementById('detail').close()");
    tab.click(r#"figure.thumb[data-node="kept"]"#);
    tab.wait_for(
        "the large kept lines",
        "(() => { const i = document.querySelector('#detail-images .viewport img'); return i && i.complete && i.naturalWidth > 0; })()",
    );
    tab.wheel("#detail-images .viewport", -120.0);
    let zoomed = tab.wait_for(
        "the zoomed picture",
        "(() => { const t = document.querySelector('#detail-images .viewport img').style.transform; return t.includes('scale(') ? t : null; })()",
    );
    assert!(!zoomed.as_str().unwrap().contains("scale(1)"), "{zoomed}");
    tab.click("#zoom-1");
    let one = tab.eval("document.querySelector('#detail-images .viewport img').style.transform");
    assert!(one.as_str().unwrap().contains("scale(1)"), "{one}");
    screenshot(tab, "7-zoomed");
    tab.click("#zoom-fit");
    assert_eq!(tab.eval("document.querySelector('#detail-images .viewport img').style.transform"), "");
    // Compare: every picture listed with its size; the two shown are of the same size.
    tab.eval("document.getElementById('detail').close()");
    let listed = tab.eval("[...document.querySelectorAll('#compare-a option')].map((o) => o.textContent).join('|')");
    assert!(listed.as_str().unwrap().contains("kept.image (160×90)"), "{listed}");
    let sizes = tab.eval(
        "(() => { const a = document.getElementById('compare-a').selectedOptions[0].textContent; \
         const b = document.getElementById('compare-b').selectedOptions[0].textContent; \
         return [a, b, a.slice(a.lastIndexOf('(')) === b.slice(b.lastIndexOf('('))]; })()",
    );
    assert_eq!(sizes[2], true, "{sizes}");
}

/// A shot of three frames, the camera turning 25 degrees a frame.
const SHOT: &str = r#"(
    version: 1,
    frames: "0..3",
    nodes: {
        "scene": (stage: "procedural", params: (seed: 1)),
        "camera": (
            stage: "camera",
            inputs: (scene: "scene"),
            params: (azimuth: Expr("30 + 25 * frame"), width: 240, height: 135),
        ),
        "buffers": (stage: "render_buffers", inputs: (scene: "scene", camera: "camera"), params: (depth_scale: 1.0)),
        "lines": (stage: "extract_lines", inputs: (scene: "scene", camera: "camera", buffers: "buffers")),
        "lines_png": (stage: "write_png", inputs: (image: "lines"), params: (path: "out/lines_{frame:04}.png")),
    },
)"#;

/// The frame scrubber of a range: once the shot is drawn it lists every frame, and moving it with
/// the mouse shows each picture at that frame: the bytes the run wrote for that frame, different
/// from the first frame's.
#[test]
fn browser_scrubs_through_the_frames_of_a_shot() {
    let Some(mut preview) = open_preview("shot.ron", SHOT, "[watch] run 1: frames 0..3: ok; 3 of 3") else { return };
    let Preview { dir, tab, .. } = &mut preview;
    let shown = tab.wait_for(
        "the scrubber over three frames",
        "(() => { const b = document.getElementById('scrubber'); const v = document.getElementById('frame-value').textContent; \
         return !b.hidden && v.includes('3 drawn') ? v : null; })()",
    );
    assert!(shown.as_str().unwrap().starts_with("frame 0"), "{shown}");
    // Every node is done with the shot: none still shows as computing.
    let states = tab.wait_for(
        "every node done",
        "(() => { const s = [...document.querySelectorAll('#dag g.node')].map((g) => g.dataset.state); \
         return s.length === 5 && !s.includes('computing') ? s.join(',') : null; })()",
    );
    assert!(states.as_str().unwrap().contains("computed"), "{states}");
    let first = thumb(tab, "lines", "the first frame's lines", "true");
    screenshot(tab, "scrub-1-first");

    // To the last frame, with the mouse at the slider's right end.
    tab.click_at_fraction("#frame", 0.99);
    let last = thumb(tab, "lines", "the lines at frame 2", "img.getAttribute('src').includes('frame=2')");
    assert_eq!(tab.eval("document.getElementById('frame-value').textContent"), "frame 2 (3 drawn)");
    screenshot(tab, "scrub-2-last");
    let on_disk = |f: u32| {
        std::fs::read(dir.path().join(format!("out/lines_{f:04}.png")))
            .unwrap()
            .iter()
            .map(u8::to_string)
            .collect::<Vec<_>>()
            .join(",")
    };
    let (shown_first, shown_last) = (fetched(tab, &first), fetched(tab, &last));
    assert_ne!(shown_first, shown_last, "frame 2's picture is not frame 0's");
    // The page shows what the run wrote for those frames (the PNG the sink wrote is the same
    // picture, encoded by the same code).
    assert_eq!(shown_last, on_disk(2), "the picture at frame 2 is frame 2's");
    assert_eq!(shown_first, on_disk(0), "the first picture is frame 0's");
    // And back to the middle frame.
    tab.click_at_fraction("#frame", 0.5);
    thumb(tab, "lines", "the lines at frame 1", "img.getAttribute('src').includes('frame=1')");
}
