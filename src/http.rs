//! The small blocking HTTP/1.1 server under the live preview and the batch status page: requests
//! parsed by `httparse`, one thread per connection (at most [`MAX_CONNECTIONS`]), keep-alive
//! with an idle timeout, bodies by `Content-Length` only, and a streamed reply (server-sent
//! events) that owns its connection until it ends. A client that stops reading is dropped after
//! 30 s (`STALLED`).
//!
//! It replaced tiny_http 0.12, whose connection pool could leave a new connection queued behind
//! kept-alive ones when several arrived at once on a busy machine: a picture of the preview
//! then never loaded. Here no connection waits for another.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Duration;

/// At most this many connections at once; more are answered 503 and closed.
pub const MAX_CONNECTIONS: usize = 64;
/// A kept-alive connection with no new request for this long is closed.
const IDLE: Duration = Duration::from_secs(10);
/// A client that takes no bytes for this long (a stalled tab) is dropped.
const STALLED: Duration = Duration::from_secs(30);
/// The largest request head (request line and headers).
const MAX_HEAD: usize = 16 * 1024;
/// The most headers a request may have.
const MAX_HEADERS: usize = 64;

/// A request, its body read whole.
pub struct Request {
    /// `GET`, `POST`, ... as sent.
    pub method: String,
    /// The request target as sent: path and query, not decoded.
    pub url: String,
    headers: Vec<(String, String)>,
    /// The body (empty without a `Content-Length`).
    pub body: Vec<u8>,
}

impl Request {
    /// The value of header `name` (any case), if present.
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers.iter().find(|(k, _)| k.eq_ignore_ascii_case(name)).map(|(_, v)| v.as_str())
    }

    /// The target's path, without its query.
    pub fn path(&self) -> &str {
        self.url.split('?').next().unwrap_or("")
    }

    /// Whether the method is `m`.
    pub fn is(&self, m: &str) -> bool {
        self.method == m
    }
}

/// A whole response.
pub struct Response {
    status: u16,
    headers: Vec<(String, String)>,
    body: Vec<u8>,
}

impl Response {
    /// A response of `status` with `body`.
    pub fn new(status: u16, body: impl Into<Vec<u8>>) -> Self {
        Self { status, headers: Vec::new(), body: body.into() }
    }

    /// The same with header `name: value` added.
    pub fn with_header(mut self, name: &str, value: &str) -> Self {
        self.headers.push((name.to_string(), value.to_string()));
        self
    }

    /// Its status code.
    pub fn status(&self) -> u16 {
        self.status
    }
}

/// Writes a streamed reply's body to the connection until it returns (or a write fails).
pub type StreamBody = Box<dyn FnOnce(&mut dyn Write) + Send>;

/// What a handler answers.
pub enum Reply {
    Full(Response),
    /// A `200` with these headers and no length; the connection closes when `body` returns.
    Stream {
        headers: Vec<(String, String)>,
        body: StreamBody,
    },
}

impl From<Response> for Reply {
    fn from(r: Response) -> Self {
        Reply::Full(r)
    }
}

/// Answers every request of a server (on that connection's thread).
pub type Handler = Arc<dyn Fn(Request) -> Reply + Send + Sync>;

/// A bound listening socket, not yet serving: its port is known before the handler is made.
pub struct Listener {
    listener: TcpListener,
    addr: SocketAddr,
}

impl Listener {
    /// Binds `127.0.0.1:port` (0: any free port).
    pub fn bind(port: u16) -> Result<Self, String> {
        let listener =
            TcpListener::bind(("127.0.0.1", port)).map_err(|e| format!("cannot serve on 127.0.0.1:{port}: {e}"))?;
        let addr = listener.local_addr().map_err(|e| format!("the server has no address: {e}"))?;
        Ok(Self { listener, addr })
    }

    /// The address it listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Serves every connection with `handler`, in the background, until the server is dropped.
    /// `max_body` bounds a request's body; a larger one is answered 413.
    pub fn serve(self, max_body: usize, handler: Handler) -> Result<Server, String> {
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let stop = stop.clone();
            let listener = self.listener;
            std::thread::Builder::new()
                .name("regionink-http".into())
                .spawn(move || accept(&listener, &stop, max_body, &handler))
                .map_err(|e| format!("cannot start the server: {e}"))?
        };
        Ok(Server { addr: self.addr, stop, thread: Some(thread) })
    }
}

/// A running server; dropping it stops accepting (open connections end by themselves).
pub struct Server {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Server {
    /// The address it listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        // Wakes the blocking accept, which then sees the flag.
        let _ = TcpStream::connect_timeout(&self.addr, Duration::from_secs(1));
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn accept(listener: &TcpListener, stop: &AtomicBool, max_body: usize, handler: &Handler) {
    let open = Arc::new(AtomicUsize::new(0));
    for stream in listener.incoming() {
        if stop.load(Ordering::SeqCst) {
            break;
        }
        let Ok(mut stream) = stream else { continue };
        if open.fetch_add(1, Ordering::SeqCst) >= MAX_CONNECTIONS {
            open.fetch_sub(1, Ordering::SeqCst);
            let _ = write_response(&mut stream, &Response::new(503, "too many connections"), false, false);
            continue;
        }
        let (handler, slot) = (handler.clone(), Slot(open.clone()));
        // The slot is given back when the thread ends, a panic included, or when it cannot start.
        let _ = std::thread::Builder::new().name("regionink-http-connection".into()).spawn(move || {
            let _slot = slot;
            connection(stream, max_body, &handler);
        });
    }
}

/// One taken place of a bounded count, given back when dropped.
pub struct Slot(pub Arc<AtomicUsize>);

impl Drop for Slot {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

/// Why a request could not be read.
enum ReadFailure {
    /// The client went away or stayed idle: close without a word.
    Gone,
    /// Answer this and close.
    Refuse(Response),
}

/// Serves the requests of one connection until it closes, idles out or asks to close.
fn connection(stream: TcpStream, max_body: usize, handler: &Handler) {
    let _ = stream.set_read_timeout(Some(IDLE));
    let _ = stream.set_write_timeout(Some(STALLED));
    let _ = stream.set_nodelay(true);
    let Ok(mut writer) = stream.try_clone() else { return };
    let mut reader = BufReader::new(stream);
    loop {
        let (request, keep_alive) = match read_request(&mut reader, &mut writer, max_body) {
            Ok(r) => r,
            Err(ReadFailure::Gone) => return,
            Err(ReadFailure::Refuse(response)) => {
                let _ = write_response(&mut writer, &response, false, false);
                return;
            }
        };
        let head_only = request.is("HEAD");
        match handler(request) {
            Reply::Full(response) => {
                if write_response(&mut writer, &response, keep_alive, head_only).is_err() || !keep_alive {
                    return;
                }
            }
            Reply::Stream { headers, body } => {
                let mut head = String::from("HTTP/1.1 200 OK\r\n");
                for (k, v) in &headers {
                    head.push_str(&format!("{k}: {v}\r\n"));
                }
                head.push_str("Connection: close\r\n\r\n");
                if writer.write_all(head.as_bytes()).and_then(|()| writer.flush()).is_ok() && !head_only {
                    body(&mut writer);
                }
                return;
            }
        }
    }
}

/// Reads one request (head and body) and whether the connection stays open after its answer.
fn read_request(
    reader: &mut BufReader<TcpStream>,
    writer: &mut TcpStream,
    max_body: usize,
) -> Result<(Request, bool), ReadFailure> {
    let refuse = |status: u16, why: &str| ReadFailure::Refuse(Response::new(status, why.to_string()));
    let mut head = Vec::new();
    loop {
        let before = head.len();
        let read = reader.by_ref().take((MAX_HEAD + 1 - before) as u64).read_until(b'\n', &mut head);
        match read {
            Ok(0) => return Err(ReadFailure::Gone),
            Ok(_) => {}
            Err(_) => return Err(ReadFailure::Gone),
        }
        if head.len() > MAX_HEAD {
            return Err(refuse(431, "the request head is too large"));
        }
        // Blank lines before a request line are allowed (RFC 9112 2.2).
        if head == b"\r\n" || head == b"\n" {
            head.clear();
            continue;
        }
        if head.ends_with(b"\r\n\r\n") || head.ends_with(b"\n\n") {
            break;
        }
    }
    let mut slots = [httparse::EMPTY_HEADER; MAX_HEADERS];
    let mut parsed = httparse::Request::new(&mut slots);
    match parsed.parse(&head) {
        Ok(httparse::Status::Complete(_)) => {}
        Ok(httparse::Status::Partial) | Err(_) => return Err(refuse(400, "bad request")),
    }
    let (Some(method), Some(url), Some(version)) = (parsed.method, parsed.path, parsed.version) else {
        return Err(refuse(400, "bad request"));
    };
    let headers: Vec<(String, String)> = parsed
        .headers
        .iter()
        .map(|h| (h.name.to_string(), String::from_utf8_lossy(h.value).trim().to_string()))
        .collect();
    let mut request = Request { method: method.to_string(), url: url.to_string(), headers, body: Vec::new() };
    let connection = request.header("Connection").map(str::to_ascii_lowercase).unwrap_or_default();
    let keep_alive = if version == 0 { connection.contains("keep-alive") } else { !connection.contains("close") };
    if request.header("Transfer-Encoding").is_some() {
        return Err(refuse(501, "a body must come with a Content-Length"));
    }
    let length = match request.header("Content-Length") {
        None => 0,
        Some(v) => v.parse::<usize>().map_err(|_| refuse(400, "the Content-Length is not a number"))?,
    };
    if length > max_body {
        return Err(refuse(413, "the request body is too large"));
    }
    if length > 0 {
        if request.header("Expect").is_some_and(|e| e.eq_ignore_ascii_case("100-continue")) {
            writer.write_all(b"HTTP/1.1 100 Continue\r\n\r\n").map_err(|_| ReadFailure::Gone)?;
        }
        request.body = vec![0; length];
        reader.read_exact(&mut request.body).map_err(|_| ReadFailure::Gone)?;
    }
    Ok((request, keep_alive))
}

fn reason(status: u16) -> &'static str {
    match status {
        100 => "Continue",
        200 => "OK",
        400 => "Bad Request",
        403 => "Forbidden",
        404 => "Not Found",
        405 => "Method Not Allowed",
        413 => "Content Too Large",
        415 => "Unsupported Media Type",
        422 => "Unprocessable Content",
        431 => "Request Header Fields Too Large",
        500 => "Internal Server Error",
        501 => "Not Implemented",
        503 => "Service Unavailable",
        _ => "",
    }
}

fn write_response(w: &mut TcpStream, r: &Response, keep_alive: bool, head_only: bool) -> std::io::Result<()> {
    let mut head = format!("HTTP/1.1 {} {}\r\n", r.status, reason(r.status));
    for (k, v) in &r.headers {
        head.push_str(&format!("{k}: {v}\r\n"));
    }
    head.push_str(&format!(
        "Content-Length: {}\r\nConnection: {}\r\n\r\n",
        r.body.len(),
        if keep_alive { "keep-alive" } else { "close" }
    ));
    w.write_all(head.as_bytes())?;
    if !head_only {
        w.write_all(&r.body)?;
    }
    w.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn echo_server() -> Server {
        let listener = Listener::bind(0).unwrap();
        let handler: Handler = Arc::new(|r: Request| {
            if r.path() == "/stream" {
                return Reply::Stream {
                    headers: vec![("Content-Type".into(), "text/event-stream".into())],
                    body: Box::new(|w: &mut dyn Write| {
                        let _ = w.write_all(b"data: one\n\n");
                    }),
                };
            }
            Response::new(200, format!("{} {} {}", r.method, r.url, String::from_utf8_lossy(&r.body))).into()
        });
        listener.serve(1024, handler).unwrap()
    }

    /// Reads one response with a `Content-Length` from `s`: (status, body).
    fn read_one(s: &mut BufReader<TcpStream>) -> (u16, String) {
        let mut status = String::new();
        s.read_line(&mut status).unwrap();
        let mut length = 0;
        loop {
            let mut line = String::new();
            s.read_line(&mut line).unwrap();
            if line == "\r\n" {
                break;
            }
            if let Some(v) = line.to_ascii_lowercase().strip_prefix("content-length:") {
                length = v.trim().parse().unwrap();
            }
        }
        let mut body = vec![0; length];
        s.read_exact(&mut body).unwrap();
        (status.split(' ').nth(1).unwrap().parse().unwrap(), String::from_utf8(body).unwrap())
    }

    fn connect(addr: SocketAddr) -> BufReader<TcpStream> {
        let s = TcpStream::connect(addr).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
        BufReader::new(s)
    }

    #[test]
    fn a_new_connection_is_answered_while_many_others_are_kept_alive() {
        let server = echo_server();
        // Connections opened all at once, each kept open after its answer: none waits for another.
        let mut held: Vec<_> = (0..24).map(|_| connect(server.addr())).collect();
        for (i, s) in held.iter_mut().enumerate() {
            write!(s.get_mut(), "GET /{i} HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
        }
        for (i, s) in held.iter_mut().enumerate() {
            assert_eq!(read_one(s), (200, format!("GET /{i} ")));
        }
        // The same connections serve a second request each, a body included.
        for s in &mut held {
            write!(s.get_mut(), "POST /b HTTP/1.1\r\nHost: x\r\nContent-Length: 3\r\n\r\nabc").unwrap();
            assert_eq!(read_one(s), (200, "POST /b abc".to_string()));
        }
        let mut late = connect(server.addr());
        write!(late.get_mut(), "GET /late HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
        assert_eq!(read_one(&mut late), (200, "GET /late ".to_string()));
    }

    #[test]
    fn a_body_over_the_limit_is_refused_and_a_close_is_honoured() {
        let server = echo_server();
        let mut s = connect(server.addr());
        write!(s.get_mut(), "POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 5000\r\n\r\n").unwrap();
        assert_eq!(read_one(&mut s).0, 413);
        let mut rest = Vec::new();
        assert_eq!(s.read_to_end(&mut rest).unwrap(), 0, "the connection is closed");

        let mut s = connect(server.addr());
        write!(s.get_mut(), "GET /c HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n").unwrap();
        let mut all = String::new();
        s.read_to_string(&mut all).unwrap();
        assert!(all.starts_with("HTTP/1.1 200 OK\r\n") && all.ends_with("GET /c "), "{all}");
        assert!(all.contains("Connection: close"), "{all}");
    }

    #[test]
    fn garbage_is_a_bad_request_and_a_stream_ends_its_connection() {
        let server = echo_server();
        let mut s = connect(server.addr());
        s.get_mut().write_all(b"\x01\x02 nonsense\r\n\r\n").unwrap();
        assert_eq!(read_one(&mut s).0, 400);

        let mut s = connect(server.addr());
        write!(s.get_mut(), "GET /stream HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
        let mut all = String::new();
        s.read_to_string(&mut all).unwrap();
        assert!(all.contains("text/event-stream") && all.ends_with("data: one\n\n"), "{all}");
        assert!(!all.contains("Content-Length"), "{all}");
    }

    #[test]
    fn head_gets_the_length_without_the_body() {
        let server = echo_server();
        let mut s = connect(server.addr());
        write!(s.get_mut(), "HEAD /h HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n").unwrap();
        let mut all = String::new();
        s.read_to_string(&mut all).unwrap();
        assert!(all.contains("Content-Length: 8\r\n") && all.ends_with("\r\n\r\n"), "{all}");
    }
}
