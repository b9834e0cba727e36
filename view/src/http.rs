//! A small HTTP/1.1 server for the viewer: `GET` only, one short-lived connection per request
//! (`Connection: close`), bounded request heads, read timeouts and a bounded number of
//! connections at once. It listens on one explicit address and refuses all interfaces
//! (`0.0.0.0`, `[::]`), like every listener of Arena.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, ToSocketAddrs};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::{anyhow, bail, Context, Result};

/// Where `arena view` listens unless `--http` says otherwise.
pub const DEFAULT_HTTP: &str = "127.0.0.1:7480";

/// Largest request head (request line and headers) read; longer requests get 431.
const MAX_HEAD_BYTES: usize = 8 * 1024;
/// Connections served at once; more are answered 503 and closed.
const MAX_CONNECTIONS: usize = 32;
/// How long a client may take to send its request head, and to take the answer.
const IO_TIMEOUT: Duration = Duration::from_secs(5);

/// A parsed request: its path and query parameters (percent-decoding is not needed: every
/// parameter of the viewer is a number or a plain word).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Request {
    /// `GET` or `HEAD`.
    pub method: String,
    /// The path, without the query.
    pub path: String,
    /// `key=value` pairs of the query, in order.
    pub query: Vec<(String, String)>,
}

impl Request {
    /// The value of query parameter `key`, if given.
    pub fn param(&self, key: &str) -> Option<&str> {
        self.query
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }
}

/// An answer.
#[derive(Debug)]
pub struct Response {
    /// HTTP status code.
    pub status: u16,
    /// `Content-Type`.
    pub content_type: &'static str,
    /// The body.
    pub body: Vec<u8>,
}

impl Response {
    /// 200 with `body`.
    pub fn ok(content_type: &'static str, body: impl Into<Vec<u8>>) -> Response {
        Response {
            status: 200,
            content_type,
            body: body.into(),
        }
    }

    /// An error status with a plain-text reason.
    pub fn error(status: u16, reason: &str) -> Response {
        Response {
            status,
            content_type: "text/plain; charset=utf-8",
            body: format!("{reason}\n").into_bytes(),
        }
    }
}

/// Parses a request head (everything before the blank line).
pub fn parse_request(head: &[u8]) -> Result<Request, Response> {
    let text = std::str::from_utf8(head).map_err(|_| Response::error(400, "not UTF-8"))?;
    let line = text.lines().next().unwrap_or_default();
    let mut parts = line.split(' ');
    let (Some(method), Some(target), Some(version), None) =
        (parts.next(), parts.next(), parts.next(), parts.next())
    else {
        return Err(Response::error(400, "malformed request line"));
    };
    if !version.starts_with("HTTP/1.") {
        return Err(Response::error(505, "HTTP/1.x only"));
    }
    if method != "GET" && method != "HEAD" {
        return Err(Response::error(405, "GET only"));
    }
    let (path, query) = target.split_once('?').unwrap_or((target, ""));
    if !path.starts_with('/') {
        return Err(Response::error(400, "the target must be a path"));
    }
    let query = query
        .split('&')
        .filter(|p| !p.is_empty())
        .map(|p| {
            let (k, v) = p.split_once('=').unwrap_or((p, ""));
            (k.to_string(), v.to_string())
        })
        .collect();
    Ok(Request {
        method: method.to_string(),
        path: path.to_string(),
        query,
    })
}

/// Resolves `addr` (`HOST:PORT`) and refuses an unspecified address (all interfaces).
pub fn resolve(addr: &str) -> Result<SocketAddr> {
    let socket = addr
        .to_socket_addrs()
        .with_context(|| format!("--http {addr}: expected HOST:PORT, e.g. {DEFAULT_HTTP}"))?
        .next()
        .ok_or_else(|| anyhow!("--http {addr}: the address resolves to nothing"))?;
    if socket.ip().is_unspecified() {
        bail!(
            "--http {addr}: the viewer never listens on all interfaces; \
             give an address such as {DEFAULT_HTTP}"
        );
    }
    Ok(socket)
}

/// A listening HTTP server; it stops when dropped.
pub struct HttpServer {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl HttpServer {
    /// Binds `addr` (port 0: a free port, see [`HttpServer::url`]) and serves every request
    /// with `handler` on a thread of its own.
    pub fn start(
        addr: &str,
        handler: impl Fn(&Request) -> Response + Send + Sync + 'static,
    ) -> Result<HttpServer> {
        let socket = resolve(addr)?;
        let listener =
            TcpListener::bind(socket).with_context(|| format!("cannot listen on {socket}"))?;
        let addr = listener.local_addr()?;
        listener.set_nonblocking(true)?;
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let handler = Arc::new(handler);
        let thread = std::thread::Builder::new()
            .name("arena-view-http".into())
            .spawn(move || accept_loop(listener, handler, flag))?;
        Ok(HttpServer {
            addr,
            stop,
            thread: Some(thread),
        })
    }

    /// The address it listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The page's URL.
    pub fn url(&self) -> String {
        format!("http://{}/", self.addr)
    }
}

impl Drop for HttpServer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

fn accept_loop<H>(listener: TcpListener, handler: Arc<H>, stop: Arc<AtomicBool>)
where
    H: Fn(&Request) -> Response + Send + Sync + 'static,
{
    let active = Arc::new(AtomicUsize::new(0));
    while !stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, _)) => {
                if active.fetch_add(1, Ordering::AcqRel) >= MAX_CONNECTIONS {
                    active.fetch_sub(1, Ordering::AcqRel);
                    let _ = answer(stream, &Response::error(503, "too many connections"), false);
                    continue;
                }
                let handler = handler.clone();
                let active = active.clone();
                let spawned = std::thread::Builder::new()
                    .name("arena-view-conn".into())
                    .spawn(move || {
                        serve_connection(stream, &*handler);
                        active.fetch_sub(1, Ordering::AcqRel);
                    });
                if spawned.is_err() {
                    tracing::warn!("viewer: cannot start a connection thread");
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(10));
            }
            Err(e) => {
                tracing::warn!("viewer: accept failed: {e}");
                std::thread::sleep(Duration::from_millis(50));
            }
        }
    }
}

fn serve_connection(mut stream: TcpStream, handler: &dyn Fn(&Request) -> Response) {
    if stream.set_nonblocking(false).is_err()
        || stream.set_read_timeout(Some(IO_TIMEOUT)).is_err()
        || stream.set_write_timeout(Some(IO_TIMEOUT)).is_err()
    {
        return;
    }
    let response = match read_head(&mut stream) {
        Ok(head) => match parse_request(&head) {
            Ok(request) => {
                let response = handler(&request);
                let _ = answer(stream, &response, request.method == "HEAD");
                return;
            }
            Err(response) => response,
        },
        Err(response) => response,
    };
    let _ = answer(stream, &response, false);
}

/// Reads up to the blank line that ends the head; the body (a GET has none) is ignored.
fn read_head(stream: &mut TcpStream) -> Result<Vec<u8>, Response> {
    let mut head = Vec::with_capacity(1024);
    let mut buf = [0u8; 1024];
    loop {
        if let Some(end) = find_blank_line(&head) {
            head.truncate(end);
            return Ok(head);
        }
        if head.len() > MAX_HEAD_BYTES {
            return Err(Response::error(431, "request head too large"));
        }
        match stream.read(&mut buf) {
            Ok(0) => return Err(Response::error(400, "connection closed mid-request")),
            Ok(n) => head.extend_from_slice(&buf[..n]),
            Err(_) => return Err(Response::error(408, "request timeout")),
        }
    }
}

fn find_blank_line(bytes: &[u8]) -> Option<usize> {
    bytes.windows(4).position(|w| w == b"\r\n\r\n")
}

fn answer(mut stream: TcpStream, response: &Response, head_only: bool) -> std::io::Result<()> {
    let reason = match response.status {
        200 => "OK",
        204 => "No Content",
        400 => "Bad Request",
        404 => "Not Found",
        405 => "Method Not Allowed",
        408 => "Request Timeout",
        431 => "Request Header Fields Too Large",
        503 => "Service Unavailable",
        505 => "HTTP Version Not Supported",
        _ => "Error",
    };
    let head = format!(
        "HTTP/1.1 {} {reason}\r\nContent-Type: {}\r\nContent-Length: {}\r\n\
         Cache-Control: no-store\r\nX-Content-Type-Options: nosniff\r\nConnection: close\r\n\r\n",
        response.status,
        response.content_type,
        response.body.len()
    );
    stream.write_all(head.as_bytes())?;
    if !head_only {
        stream.write_all(&response.body)?;
    }
    stream.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn get(addr: SocketAddr, raw: &[u8]) -> String {
        let mut stream = TcpStream::connect(addr).unwrap();
        stream.set_read_timeout(Some(IO_TIMEOUT)).unwrap();
        stream.write_all(raw).unwrap();
        let mut out = String::new();
        let _ = stream.read_to_string(&mut out);
        out
    }

    #[test]
    fn parses_requests_and_refuses_the_rest() {
        let r = parse_request(b"GET /api/state?tick=12&robot=1&flag HTTP/1.1\r\nHost: x").unwrap();
        assert_eq!(r.path, "/api/state");
        assert_eq!(r.param("tick"), Some("12"));
        assert_eq!(r.param("robot"), Some("1"));
        assert_eq!(r.param("flag"), Some(""));
        assert_eq!(r.param("none"), None);
        let status = |raw: &[u8]| parse_request(raw).err().map(|r| r.status);
        assert_eq!(status(b"POST / HTTP/1.1"), Some(405));
        assert_eq!(status(b"GET / HTTP/2"), Some(505));
        assert_eq!(status(b"GET http://x/ HTTP/1.1"), Some(400));
        assert_eq!(status(b"GET /"), Some(400));
        assert_eq!(status(b"GET / HTTP/1.1 extra"), Some(400));
        assert_eq!(status(b"\xff\xfe"), Some(400));
        assert_eq!(status(b""), Some(400));
    }

    #[test]
    fn never_listens_on_all_interfaces() {
        for addr in ["0.0.0.0:7480", "[::]:7480"] {
            let err = resolve(addr).unwrap_err().to_string();
            assert!(err.contains("all interfaces"), "{err}");
        }
        assert!(resolve("127.0.0.1").is_err());
        assert!(resolve("127.0.0.1:0").is_ok());
    }

    #[test]
    fn serves_over_a_real_socket_and_survives_garbage() {
        let server = HttpServer::start("127.0.0.1:0", |r| {
            Response::ok("text/plain", format!("path {}", r.path))
        })
        .unwrap();
        let addr = server.addr();
        let ok = get(addr, b"GET /hello?x=1 HTTP/1.1\r\nHost: a\r\n\r\n");
        assert!(ok.starts_with("HTTP/1.1 200 OK\r\n"), "{ok}");
        assert!(ok.ends_with("path /hello"), "{ok}");
        assert!(get(addr, b"BREW /pot HTTP/1.1\r\n\r\n").starts_with("HTTP/1.1 405"));
        let huge = vec![b'a'; MAX_HEAD_BYTES + 2048];
        assert!(get(addr, &huge).starts_with("HTTP/1.1 431"));
        // A client that connects and says nothing does not stop the others.
        let _silent = TcpStream::connect(addr).unwrap();
        let head = get(addr, b"HEAD / HTTP/1.1\r\n\r\n");
        assert!(
            head.contains("Content-Length: 6") && !head.ends_with("path /"),
            "{head}"
        );
    }
}
