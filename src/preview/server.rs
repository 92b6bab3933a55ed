//! The preview's routes on the HTTP server of [`crate::http`], on 127.0.0.1 only.
//!
//! Routes: `/` (the page), `/app.js`, `/style.css`, `/favicon.svg` (assets compiled into the
//! binary: the page needs no network), `/api/state` (the [`State`](super::State) as JSON),
//! `/events` (server-sent events: the state on connecting and after every change, a comment
//! every 15 s to keep the stream alive), `/image/NODE/PORT` (a node's current picture, `?frame=F`
//! its picture at frame F of the range, from memory). Nothing else exists: there is no route to a file, so no path can reach one.
//!
//! A request whose `Host` header is not this server's loopback address (`127.0.0.1:PORT`,
//! `localhost:PORT`, `[::1]:PORT`) is refused with 403: a page on another site cannot read the
//! preview through DNS rebinding. Only GET and HEAD are answered, except on the three routes
//! that change something, which take only POST.
//!
//! **Changing something** (the page's tuning, [`super::tune`]): `POST /api/set`
//! `{"node", "param", "value"}` (value: RON text as a `--set` takes it; `null` or empty removes
//! the override), `POST /api/revert`, `POST /api/save` `{"force": bool}`; each answers
//! `{"ok": bool, "error"?: string}`. Such a request must carry the per-run token the page
//! embeds (`<meta name="regionink-token">`, random at every server start, from the OS) in
//! `X-Regionink-Token`, an `Origin` that is this server's own loopback origin, no
//! `Sec-Fetch-Site` but `same-origin`, `Content-Type: application/json` and a body of at most
//! [`MAX_BODY`] bytes; otherwise 403 (415 for the type; the server answers 413 for the size),
//! with the reason. No
//! CORS header is ever sent and OPTIONS is refused, so a page on another site can neither
//! read the token nor send the request.

use std::io::Write;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use crate::http::{self, Reply, Request, Response};

use super::Preview;

const INDEX_HTML: &str = include_str!("page/index.html");
const APP_JS: &str = include_str!("page/app.js");
const STYLE_CSS: &str = include_str!("page/style.css");
const FAVICON_SVG: &str = include_str!("page/favicon.svg");

/// At most this many event streams at once; more are answered 503 (each holds a connection).
const MAX_STREAMS: usize = 32;
/// A keep-alive comment this often on a quiet stream (a closed tab is noticed by then).
const KEEP_ALIVE: Duration = Duration::from_secs(15);
/// The largest body a state-changing request may have.
pub const MAX_BODY: usize = 64 * 1024;
/// The routes that change something: POST only, token and origin checked.
const ACTION_ROUTES: [&str; 3] = ["/api/set", "/api/revert", "/api/save"];
/// The placeholder of the page's token in `index.html`.
const TOKEN_META: &str = r#"<meta name="regionink-token" content="">"#;

/// A fresh random token (32 bytes from the OS, hex).
fn new_token() -> Result<String, String> {
    use std::io::Read;
    let mut bytes = [0u8; 32];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut bytes))
        .map_err(|e| format!("cannot read the OS's randomness for the preview's token: {e}"))?;
    Ok(regionink_core::hex(&bytes))
}

/// A running server; dropping it stops it and ends its event streams.
pub struct PreviewServer {
    server: Option<http::Server>,
    preview: Preview,
    addr: SocketAddr,
}

impl PreviewServer {
    /// Serves `preview` on `127.0.0.1:port` (0: any free port).
    pub fn start(preview: Preview, port: u16) -> Result<Self, String> {
        let listener = http::Listener::bind(port)?;
        let addr = listener.addr();
        let site = Arc::new(Site::new(preview.clone(), addr.port(), new_token()?));
        let server = listener.serve(MAX_BODY, Arc::new(move |request| site.answer(request)))?;
        Ok(Self { server: Some(server), preview, addr })
    }

    /// The address it listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The page's address.
    pub fn url(&self) -> String {
        format!("http://{}/", self.addr)
    }
}

impl Drop for PreviewServer {
    fn drop(&mut self) {
        self.preview.close();
        drop(self.server.take());
    }
}

/// What every request is answered from: the preview, this server's port and token, the page.
struct Site {
    preview: Preview,
    port: u16,
    token: String,
    index: String,
    streams: Arc<AtomicUsize>,
}

impl Site {
    fn new(preview: Preview, port: u16, token: String) -> Self {
        let index = INDEX_HTML.replace(TOKEN_META, &format!(r#"<meta name="regionink-token" content="{token}">"#));
        Self { preview, port, token, index, streams: Arc::new(AtomicUsize::new(0)) }
    }

    fn answer(&self, request: Request) -> Reply {
        let path = request.path().to_string();
        if !host_allowed(&request, self.port) {
            return text(403, "forbidden: this preview answers only requests addressed to its loopback address").into();
        }
        if ACTION_ROUTES.contains(&path.as_str()) {
            return action(&request, &path, &self.preview, self.port, &self.token).into();
        }
        if !(request.is("GET") || request.is("HEAD")) {
            return text(405, "method not allowed").into();
        }
        if path == "/events" {
            if self.streams.fetch_add(1, Ordering::SeqCst) >= MAX_STREAMS {
                self.streams.fetch_sub(1, Ordering::SeqCst);
                return text(503, "too many event streams").into();
            }
            // Given back when the stream ends, or when its body is never written (HEAD).
            let (preview, slot) = (self.preview.clone(), http::Slot(self.streams.clone()));
            let headers = [
                ("Content-Type", "text/event-stream"),
                ("Cache-Control", "no-cache"),
                ("X-Content-Type-Options", "nosniff"),
            ];
            return Reply::Stream {
                headers: headers.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect(),
                body: Box::new(move |w: &mut dyn Write| {
                    let _slot = slot;
                    stream_events(w, &preview);
                }),
            };
        }
        route(&path, frame_query(&request.url), &self.preview, &self.index).into()
    }
}

/// Whether the `Host` header names this server: anything else may be a rebinding attack.
pub(crate) fn host_allowed(request: &Request, port: u16) -> bool {
    let Some(host) = request.header("Host") else { return false };
    let host = host.to_ascii_lowercase();
    [format!("127.0.0.1:{port}"), format!("localhost:{port}"), format!("[::1]:{port}")].contains(&host)
}

pub(crate) fn with_common_headers(response: Response) -> Response {
    response.with_header("X-Content-Type-Options", "nosniff").with_header("Cache-Control", "no-cache").with_header(
        "Content-Security-Policy",
        "default-src 'self'; img-src 'self'; style-src 'self'; script-src 'self'; connect-src 'self'",
    )
}

pub(crate) fn text(status: u16, body: &str) -> Response {
    with_common_headers(Response::new(status, body).with_header("Content-Type", "text/plain; charset=utf-8"))
}

pub(crate) fn asset(body: &str, content_type: &str) -> Response {
    with_common_headers(Response::new(200, body).with_header("Content-Type", content_type))
}

/// The `frame=F` of a URL's query, if any.
fn frame_query(url: &str) -> Option<i64> {
    let (_, query) = url.split_once('?')?;
    query.split('&').find_map(|kv| kv.strip_prefix("frame=")?.parse().ok())
}

fn route(path: &str, frame: Option<i64>, preview: &Preview, index: &str) -> Response {
    match path {
        "/" | "/index.html" => asset(index, "text/html; charset=utf-8"),
        "/app.js" => asset(APP_JS, "text/javascript; charset=utf-8"),
        "/style.css" => asset(STYLE_CSS, "text/css; charset=utf-8"),
        "/favicon.svg" => asset(FAVICON_SVG, "image/svg+xml"),
        "/api/state" => {
            let json = serde_json::to_string(&preview.snapshot()).unwrap_or_else(|_| "{}".into());
            asset(&json, "application/json; charset=utf-8")
        }
        _ => match image_route(path).and_then(|(node, port)| match frame {
            Some(f) => preview.frame_image(&node, &port, f),
            None => preview.image(&node, &port),
        }) {
            Some(png) => with_common_headers(
                Response::new(200, png.bytes.as_ref().clone()).with_header("Content-Type", "image/png"),
            ),
            None => text(404, "not found"),
        },
    }
}

/// Why a state-changing request is refused (status, reason), or `None` when it may go on. (Its
/// body's size is bounded by the server, [`MAX_BODY`].)
fn action_refusal(request: &Request, port: u16, token: &str) -> Option<(u16, &'static str)> {
    if !request.is("POST") {
        return Some((405, "method not allowed: this route takes only a same-origin POST"));
    }
    match request.header("X-Regionink-Token") {
        Some(t) if constant_time_eq(t.as_bytes(), token.as_bytes()) => {}
        _ => return Some((403, "forbidden: the request lacks this preview's token")),
    }
    let origins =
        [format!("http://127.0.0.1:{port}"), format!("http://localhost:{port}"), format!("http://[::1]:{port}")];
    match request.header("Origin") {
        Some(o) if origins.contains(&o.to_ascii_lowercase()) => {}
        _ => return Some((403, "forbidden: the request does not come from this preview's page (Origin)")),
    }
    if request.header("Sec-Fetch-Site").is_some_and(|s| s != "same-origin") {
        return Some((403, "forbidden: the request does not come from this preview's page (Sec-Fetch-Site)"));
    }
    let json = request
        .header("Content-Type")
        .is_some_and(|t| t.split(';').next().unwrap_or("").trim().eq_ignore_ascii_case("application/json"));
    if !json {
        return Some((415, "unsupported media type: send application/json"));
    }
    None
}

fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

fn json_reply(status: u16, result: Result<serde_json::Value, String>) -> Response {
    let body = match result {
        Ok(mut v) => {
            v["ok"] = true.into();
            v
        }
        Err(e) => serde_json::json!({ "ok": false, "error": e }),
    };
    with_common_headers(
        Response::new(status, body.to_string()).with_header("Content-Type", "application/json; charset=utf-8"),
    )
}

/// A state-changing request: checked ([`action_refusal`]), then done.
fn action(request: &Request, path: &str, preview: &Preview, port: u16, token: &str) -> Response {
    if let Some((status, why)) = action_refusal(request, port, token) {
        return text(status, why);
    }
    let body = &request.body;
    let parsed: Result<serde_json::Value, String> = if body.iter().all(u8::is_ascii_whitespace) {
        Ok(serde_json::json!({}))
    } else {
        serde_json::from_slice(body).map_err(|e| format!("the request is not JSON: {e}"))
    };
    let result = parsed.and_then(|v| match path {
        "/api/set" => {
            let field = |k: &str| v.get(k).and_then(|x| x.as_str()).map(str::to_string);
            let (Some(node), Some(param)) = (field("node"), field("param")) else {
                return Err("`node` and `param` are required strings".to_string());
            };
            let value = match v.get("value") {
                None | Some(serde_json::Value::Null) => None,
                Some(serde_json::Value::String(s)) => Some(s.clone()),
                Some(other) => Some(other.to_string()),
            };
            preview.set_override(&node, &param, value.as_deref()).map(|()| serde_json::json!({}))
        }
        "/api/revert" => {
            preview.revert();
            Ok(serde_json::json!({}))
        }
        _ => {
            let force = v.get("force").and_then(serde_json::Value::as_bool).unwrap_or(false);
            preview.save(force).map(|n| serde_json::json!({ "saved": n }))
        }
    });
    let status = if result.is_ok() { 200 } else { 422 };
    json_reply(status, result)
}

/// `/image/NODE/PORT` with both segments percent-decoded; `None` for any other shape.
fn image_route(path: &str) -> Option<(String, String)> {
    let rest = path.strip_prefix("/image/")?;
    let (node, port) = rest.split_once('/')?;
    let decode = |s: &str| percent_encoding::percent_decode_str(s).decode_utf8().ok().map(|c| c.into_owned());
    let (node, port) = (decode(node)?, decode(port)?);
    (!node.is_empty() && !port.is_empty() && !port.contains('/')).then_some((node, port))
}

/// Streams the state as server-sent events until the client goes away or the preview closes.
fn stream_events(writer: &mut dyn Write, preview: &Preview) {
    let mut state = preview.snapshot();
    let send = |w: &mut dyn Write, state: &super::State| -> std::io::Result<()> {
        let json = serde_json::to_string(state).unwrap_or_else(|_| "{}".into());
        write!(w, "event: state\nid: {}\ndata: {json}\n\n", state.version)?;
        w.flush()
    };
    if send(writer, &state).is_err() {
        return;
    }
    loop {
        if preview.is_closed() {
            return;
        }
        let sent = match preview.wait_newer(state.version, KEEP_ALIVE) {
            Some(newer) => {
                state = newer;
                send(writer, &state)
            }
            None => writer.write_all(b": keep-alive\n\n").and_then(|()| writer.flush()),
        };
        if sent.is_err() {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn head_requests_on_the_event_stream_give_their_place_back() {
        use std::io::Read;
        let server = PreviewServer::start(Preview::new(std::path::Path::new("g.ron")), 0).unwrap();
        let addr = server.addr();
        for _ in 0..MAX_STREAMS + 8 {
            let mut s = std::net::TcpStream::connect(addr).unwrap();
            s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
            write!(s, "HEAD /events HTTP/1.1\r\nHost: {addr}\r\n\r\n").unwrap();
            let mut all = String::new();
            s.read_to_string(&mut all).unwrap();
            assert!(all.starts_with("HTTP/1.1 200 OK\r\n") && all.contains("text/event-stream"), "{all}");
        }
    }

    #[test]
    fn a_frame_is_read_from_the_query() {
        assert_eq!(frame_query("/image/a/b?v=12&frame=7"), Some(7));
        assert_eq!(frame_query("/image/a/b?frame=-3"), Some(-3));
        assert_eq!(frame_query("/image/a/b?v=12"), None);
        assert_eq!(frame_query("/image/a/b?frame=x"), None);
    }

    #[test]
    fn only_the_image_shape_routes_to_a_picture() {
        assert_eq!(image_route("/image/look/image"), Some(("look".into(), "image".into())));
        assert_eq!(image_route("/image/my%20node/image"), Some(("my node".into(), "image".into())));
        for bad in ["/image/", "/image/look", "/image//image", "/image/look/", "/image/a/b/c", "/images/a/b", "/a/b"] {
            assert_eq!(image_route(bad), None, "{bad}");
        }
        // Decoded dots are only a name to look up in memory, never a path.
        assert_eq!(image_route("/image/..%2f..%2fetc/passwd"), Some(("../../etc".into(), "passwd".into())));
    }

    #[test]
    fn the_page_holds_the_tokens_placeholder_and_tokens_are_random() {
        assert_eq!(INDEX_HTML.matches(TOKEN_META).count(), 1);
        let (a, b) = (new_token().unwrap(), new_token().unwrap());
        assert_eq!(a.len(), 64);
        assert_ne!(a, b);
    }

    #[test]
    fn the_page_loads_nothing_from_elsewhere() {
        for (name, text) in [("index.html", INDEX_HTML), ("app.js", APP_JS), ("style.css", STYLE_CSS)] {
            // The SVG namespace is a name, not an address that is fetched.
            let text = text.replace("http://www.w3.org/2000/svg", "");
            for pattern in ["http://", "https://", "//cdn", "@import"] {
                assert!(!text.contains(pattern), "{name} mentions {pattern}");
            }
        }
    }
}
