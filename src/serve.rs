//! `pointao serve DIR`: a static HTTP/1.1 file server with byte ranges, to
//! open a scan over HTTP without a web server (Python's `http.server`
//! answers no `Range`), and the real server of the remote tests.
//!
//! One thread a connection, keep-alive, `GET` and `HEAD`; `Range: bytes=a-b`
//! (also `a-` and `-n`) answers 206 with `Content-Range`, an ETag made of
//! the file's size and mtime. [`Fault`] makes it misbehave the ways real
//! servers do (a 404, a 500, no range support, connections dropped in the
//! middle of a body), so a test sees what a client does against each.

use std::fs::File;
use std::io::{self, BufRead, BufReader, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::os::unix::fs::FileExt;
use std::path::{Component, Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

/// How the server misbehaves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Fault {
    /// Serves files as asked.
    #[default]
    None,
    /// Every request answers 500.
    ServerError,
    /// Ignores `Range`: answers 200 with the whole file, as a plain static server does.
    NoRange,
    /// The next this many bodies of 2 bytes or more go half-way, then the connection closes.
    DropMidBody(usize),
    /// Every answer waits this long before its first byte (a slow or distant server).
    Slow(std::time::Duration),
}

/// A running server; stops when dropped.
pub struct Server {
    addr: SocketAddr,
    shared: Arc<Shared>,
    accept: Option<JoinHandle<()>>,
}

struct Shared {
    root: PathBuf,
    fault: Mutex<Fault>,
    stop: AtomicBool,
    /// Requests answered, whatever the answer.
    requests: AtomicUsize,
}

impl Server {
    /// Serves the files under `root` on `addr` (`127.0.0.1:0` picks a free port).
    pub fn start(root: &Path, addr: &str, fault: Fault) -> io::Result<Server> {
        let listener = TcpListener::bind(addr)?;
        let addr = listener.local_addr()?;
        let shared = Arc::new(Shared {
            root: root.to_path_buf(),
            fault: Mutex::new(fault),
            stop: AtomicBool::new(false),
            requests: AtomicUsize::new(0),
        });
        let s = shared.clone();
        let accept = std::thread::Builder::new().name("serve".into()).spawn(move || {
            for stream in listener.incoming() {
                if s.stop.load(Ordering::Relaxed) {
                    break;
                }
                let Ok(stream) = stream else { continue };
                let s = s.clone();
                // A connection that fails is the client's to see; the server goes on.
                let _ = std::thread::Builder::new().name("serve-conn".into()).spawn(move || {
                    let _ = s.connection(stream);
                });
            }
        })?;
        Ok(Server { addr, shared, accept: Some(accept) })
    }

    /// `http://127.0.0.1:PORT`, without a trailing slash.
    pub fn url(&self) -> String {
        format!("http://{}", self.addr)
    }

    pub fn set_fault(&self, fault: Fault) {
        *self.shared.fault.lock().unwrap_or_else(|e| e.into_inner()) = fault;
    }

    /// Requests answered so far.
    pub fn requests(&self) -> usize {
        self.shared.requests.load(Ordering::Relaxed)
    }

    /// Serves until the process ends.
    pub fn wait(mut self) {
        if let Some(a) = self.accept.take() {
            let _ = a.join();
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        // Wakes the accept loop so it sees the flag.
        let _ = TcpStream::connect(self.addr);
        if let Some(a) = self.accept.take() {
            let _ = a.join();
        }
    }
}

/// What a request asked for.
struct Request {
    head: bool,
    path: String,
    range: Option<String>,
    close: bool,
}

impl Shared {
    /// Answers the requests of one connection until it closes.
    fn connection(&self, stream: TcpStream) -> io::Result<()> {
        let mut reader = BufReader::new(stream.try_clone()?);
        let mut out = stream;
        while let Some(req) = read_request(&mut reader)? {
            if self.stop.load(Ordering::Relaxed) {
                return Ok(());
            }
            self.requests.fetch_add(1, Ordering::Relaxed);
            let keep = self.answer(&req, &mut out)?;
            if req.close || !keep {
                return Ok(());
            }
        }
        Ok(())
    }

    /// Writes the answer to `req`; returns whether the connection stays open.
    fn answer(&self, req: &Request, out: &mut TcpStream) -> io::Result<bool> {
        let fault = *self.fault.lock().unwrap_or_else(|e| e.into_inner());
        if let Fault::Slow(wait) = fault {
            std::thread::sleep(wait);
        }
        if fault == Fault::ServerError {
            return status(out, "500 Internal Server Error", "injected failure\n");
        }
        let Some(file) = self.file(&req.path) else { return status(out, "404 Not Found", "not found\n") };
        let (f, len, etag) = match File::open(&file).and_then(|f| {
            let m = f.metadata()?;
            let mtime = m.modified()?.duration_since(std::time::UNIX_EPOCH).unwrap_or_default().as_nanos();
            Ok((f, m.len(), format!("\"{:x}-{mtime:x}\"", m.len())))
        }) {
            Ok(opened) => opened,
            Err(_) => return status(out, "404 Not Found", "not found\n"),
        };
        let range = match (&req.range, fault) {
            (Some(r), f) if f != Fault::NoRange => match parse_range(r, len) {
                Some(r) => Some(r),
                None => {
                    let head = format!(
                        "HTTP/1.1 416 Range Not Satisfiable\r\nContent-Range: bytes */{len}\r\nContent-Length: 0\r\n\r\n"
                    );
                    out.write_all(head.as_bytes())?;
                    return Ok(true);
                }
            },
            _ => None,
        };
        let (start, end) = range.unwrap_or((0, len));
        let mut head = match range {
            Some(_) => format!("HTTP/1.1 206 Partial Content\r\nContent-Range: bytes {start}-{}/{len}\r\n", end - 1),
            None => "HTTP/1.1 200 OK\r\n".to_string(),
        };
        if fault != Fault::NoRange {
            head.push_str("Accept-Ranges: bytes\r\n");
        }
        head.push_str(&format!(
            "Content-Length: {}\r\nETag: {etag}\r\nContent-Type: application/octet-stream\r\n\r\n",
            end - start
        ));
        out.write_all(head.as_bytes())?;
        if req.head {
            return Ok(true);
        }
        let cut = (end - start >= 2 && self.take_drop()).then_some(start + (end - start) / 2);
        let mut buf = vec![0; 1 << 20];
        let mut at = start;
        let stop = cut.unwrap_or(end);
        while at < stop {
            let n = (stop - at).min(buf.len() as u64) as usize;
            f.read_exact_at(&mut buf[..n], at)?;
            out.write_all(&buf[..n])?;
            at += n as u64;
        }
        out.flush()?;
        if cut.is_some() {
            out.shutdown(std::net::Shutdown::Both)?;
            return Ok(false);
        }
        Ok(true)
    }

    /// Whether this body is one of those [`Fault::DropMidBody`] cuts (counting it).
    fn take_drop(&self) -> bool {
        let mut f = self.fault.lock().unwrap_or_else(|e| e.into_inner());
        let Fault::DropMidBody(n) = *f else { return false };
        *f = if n > 1 { Fault::DropMidBody(n - 1) } else { Fault::None };
        true
    }

    /// The file a URL path names under the root; `None` outside it or for a folder.
    fn file(&self, url_path: &str) -> Option<PathBuf> {
        let path = url_path.split(['?', '#']).next().unwrap_or("");
        let decoded = percent_decode(path)?;
        let rel = Path::new(decoded.trim_start_matches('/'));
        if rel.components().any(|c| !matches!(c, Component::Normal(_))) {
            return None;
        }
        let file = self.root.join(rel);
        file.is_file().then_some(file)
    }
}

/// A status line with a short text body.
fn status(out: &mut TcpStream, line: &str, body: &str) -> io::Result<bool> {
    let text = format!("HTTP/1.1 {line}\r\nContent-Length: {}\r\nContent-Type: text/plain\r\n\r\n{body}", body.len());
    out.write_all(text.as_bytes())?;
    Ok(true)
}

/// Reads one request's line and headers; `None` when the client closed the connection.
fn read_request(r: &mut impl BufRead) -> io::Result<Option<Request>> {
    let mut line = String::new();
    if r.read_line(&mut line)? == 0 {
        return Ok(None);
    }
    let mut parts = line.split_whitespace();
    let (method, path) = (parts.next().unwrap_or(""), parts.next().unwrap_or("/"));
    let mut req = Request { head: method == "HEAD", path: path.to_string(), range: None, close: false };
    loop {
        let mut h = String::new();
        if r.read_line(&mut h)? == 0 || h.trim().is_empty() {
            break;
        }
        if let Some((name, value)) = h.split_once(':') {
            let (name, value) = (name.trim().to_ascii_lowercase(), value.trim());
            match name.as_str() {
                "range" => req.range = Some(value.to_string()),
                "connection" => req.close = value.eq_ignore_ascii_case("close"),
                _ => {}
            }
        }
    }
    Ok(Some(req))
}

/// `bytes=a-b`, `bytes=a-` or `bytes=-n` of a `len`-byte file as `start..end`; `None` when unsatisfiable.
fn parse_range(value: &str, len: u64) -> Option<(u64, u64)> {
    let spec = value.trim().strip_prefix("bytes=")?;
    let (a, b) = spec.split_once('-')?;
    let (start, end) = match (a.trim(), b.trim()) {
        ("", n) => {
            let n: u64 = n.parse().ok()?;
            (len.saturating_sub(n), len)
        }
        (a, "") => (a.parse().ok()?, len),
        (a, b) => (a.parse().ok()?, b.parse::<u64>().ok()?.saturating_add(1).min(len)),
    };
    (start < end && start < len).then_some((start, end))
}

/// `%XX` escapes decoded; `None` for a malformed escape or bytes that are not UTF-8.
fn percent_decode(s: &str) -> Option<String> {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = std::str::from_utf8(bytes.get(i + 1..i + 3)?).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_parse_as_http_says() {
        assert_eq!(parse_range("bytes=0-9", 100), Some((0, 10)));
        assert_eq!(parse_range("bytes=90-", 100), Some((90, 100)));
        assert_eq!(parse_range("bytes=-5", 100), Some((95, 100)));
        assert_eq!(parse_range("bytes=50-500", 100), Some((50, 100)));
        assert_eq!(parse_range("bytes=100-", 100), None);
        assert_eq!(parse_range("items=0-1", 100), None);
        assert_eq!(percent_decode("a%20b/c.laz").as_deref(), Some("a b/c.laz"));
        assert_eq!(percent_decode("bad%2"), None);
    }
}
