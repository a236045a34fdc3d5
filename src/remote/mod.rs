//! Datasets and COPC files at a URL: byte ranges of remote objects, read
//! through `object_store` (HTTP(S) and S3), with an on-disk cache of the
//! ranges fetched ([`cache`]).
//!
//! How it works: a [`RemoteStore`] is one `object_store` client for one
//! server or bucket and owns a small tokio runtime (two workers) that drives
//! its connections. Callers stay synchronous: a read blocks the calling
//! thread on the runtime, so the loader threads read remote nodes exactly
//! as they read local ones, the frame loop never waits on the network, and
//! the requests in flight are bounded by the loader threads (themselves
//! under the loader's in-flight limit).
//!
//! [`RemoteStore::open`] reads an object's first byte (`bytes=0-0`): the
//! reply gives its size and version (ETag, Last-Modified) and shows whether
//! the server answers ranges at all (a server that answers 200 with the
//! whole object is refused with one line, as a 404 or a 5xx is). Every later
//! read is a bounded range, checked to be the length asked for and pinned to
//! the version opened: it asks for it (`If-Match` with a strong ETag, else
//! `If-Unmodified-Since`) and checks the version of each answer, so an
//! object rewritten while open is one error ([`RemoteError::Changed`]),
//! never a mix of two versions, never cached under the old one.
//!
//! A URL's query (a presigned URL's signature) goes on every request of its
//! object, and a dataset folder's on each of its files ([`join`]).
//!
//! object_store retries failed requests (5xx, dropped connections, also
//! mid-body, resuming from the last byte) with its backoff; every HTTP
//! attempt passes through [`CountingService`], so [`RemoteTotals`] says how
//! many requests went out and how many of them were retries.
//!
//! Distributed conversion also writes: parts and datasets go to object
//! storage through `write` (upload, list, delete).
//!
//! The client lives in `store` and comes with the `remote` feature (on by
//! default); built without it, URLs are refused in one line saying so
//! (`disabled`), and everything else here (options, errors, counters, URL
//! helpers) stays, so the rest of the crate names one set of types.

#[cfg(feature = "remote")]
pub mod cache;
#[cfg(not(feature = "remote"))]
mod disabled;
#[cfg(feature = "remote")]
mod store;
#[cfg(feature = "remote")]
mod write;

#[cfg(not(feature = "remote"))]
pub use disabled::{RemoteObject, RemoteStore, RemoteWriter};
#[cfg(feature = "remote")]
pub use store::{RemoteObject, RemoteStore};
#[cfg(feature = "remote")]
pub use write::RemoteWriter;

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// URL schemes a dataset may be opened from.
pub const SCHEMES: [&str; 5] = ["http", "https", "s3", "gs", "az"];

/// An object as a listing or a HEAD request describes it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ObjectInfo {
    /// Its name inside its folder (the last part of its path).
    pub name: String,
    pub size: u64,
    pub modified: std::time::SystemTime,
}

/// The client for the server or bucket of `url` (no range cache), one a
/// process for each: a thousand input tiles in one bucket share one client,
/// its connections and its runtime.
pub fn shared_store(url: &str) -> Result<std::sync::Arc<RemoteStore>, RemoteError> {
    type Stores = Vec<(String, std::sync::Arc<RemoteStore>)>;
    static STORES: std::sync::Mutex<Stores> = std::sync::Mutex::new(Vec::new());
    let (scheme, rest) = url.split_once("://").unwrap_or(("", url));
    let key = format!("{scheme}://{}", rest.split(['/', '?']).next().unwrap_or(""));
    let mut stores = STORES.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, store)) = stores.iter().find(|(k, _)| *k == key) {
        return Ok(store.clone());
    }
    let store = RemoteStore::connect(url, &RemoteOptions::default())?;
    stores.push((key, store.clone()));
    Ok(store)
}

/// Whether the object at `url` is a COPC file: its path, not its query or
/// fragment, ends in `.copc.laz`.
pub fn is_copc_url(url: &str) -> bool {
    let Some((_, rest)) = url.split_once("://") else { return false };
    let path = rest.split(['?', '#']).next().unwrap_or("");
    path.contains('/') && path.to_ascii_lowercase().ends_with(".copc.laz")
}

/// Whether `path` names a remote object (`scheme://…`) rather than a local file.
pub fn is_url(path: &Path) -> bool {
    path.to_str().and_then(|s| s.split_once("://")).is_some_and(|(scheme, _)| {
        !scheme.is_empty() && scheme.chars().all(|c| c.is_ascii_alphanumeric() || "+-.".contains(c))
    })
}

/// How remote objects are read.
#[derive(Debug, Clone, PartialEq)]
pub struct RemoteOptions {
    /// Folder of the on-disk range cache; `None`: every read goes to the network.
    pub cache_dir: Option<PathBuf>,
    /// Most bytes the cache keeps; the least recently used ranges go first.
    pub cache_bytes: u64,
    /// Retries of a failed request before it is an error.
    pub max_retries: usize,
    /// Wait before the first retry (doubling each time, at most 8 s).
    pub first_backoff: Duration,
    /// Longest time one request may take, retries included.
    pub timeout: Duration,
}

impl Default for RemoteOptions {
    /// No cache, 3 retries from 100 ms: what a library caller gets; the CLI
    /// adds the user's cache folder.
    fn default() -> Self {
        RemoteOptions {
            cache_dir: None,
            cache_bytes: 1 << 30,
            max_retries: 3,
            first_backoff: Duration::from_millis(100),
            timeout: Duration::from_secs(60),
        }
    }
}

impl RemoteOptions {
    /// The user's cache folder for pointao: `$XDG_CACHE_HOME/pointao`, else `~/.cache/pointao`.
    pub fn default_cache_dir() -> Option<PathBuf> {
        let xdg = std::env::var_os("XDG_CACHE_HOME").filter(|v| !v.is_empty()).map(PathBuf::from);
        let base =
            xdg.or_else(|| std::env::var_os("HOME").filter(|v| !v.is_empty()).map(|h| Path::new(&h).join(".cache")));
        base.map(|b| b.join("pointao"))
    }
}

/// Why a remote object cannot be read. Every message is one line naming the URL.
#[derive(Debug, Clone, thiserror::Error)]
#[non_exhaustive]
pub enum RemoteError {
    #[error("{url}: not a URL pointao reads ({reason})")]
    Url { url: String, reason: String },
    #[error("{url}: not found (HTTP 404)")]
    NotFound { url: String },
    #[error("{url}: server error (HTTP {status}) after {retries} retries")]
    Server { url: String, status: u16, retries: usize },
    #[error("{url}: refused (HTTP {status})")]
    Refused { url: String, status: u16 },
    #[error(
        "{url}: the server ignores Range requests (answered 200 with the whole object); pointao needs HTTP range reads"
    )]
    NoRange { url: String },
    #[error("{url}: {reason} after {retries} retries")]
    Transfer { url: String, reason: String, retries: usize },
    #[error("{url}: asked for bytes {} to {}, got {got} bytes", range.start, range.end)]
    ShortRead { url: String, range: Range<u64>, got: u64 },
    #[error("{url}: cannot start the network client: {reason}")]
    Client { url: String, reason: String },
    #[error(
        "{url}: changed on the server while open (not the ETag or Last-Modified it had when opened); open it again"
    )]
    Changed { url: String },
    #[error(
        "{url}: this pointao was built without the `remote` feature, which reads URLs (cargo build --features remote)"
    )]
    Disabled { url: String },
}

/// What the remote reads of a dataset did so far: what `render --json` and
/// the viewer's HUD report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct RemoteTotals {
    /// Bytes received from the network (object payloads).
    pub remote_bytes_fetched: u64,
    /// Bytes served from the on-disk range cache instead.
    pub remote_bytes_cached: u64,
    /// HTTP requests sent, retries included.
    pub remote_requests: u64,
    /// Requests that repeated a failed one (a 5xx, a dropped connection, a body cut short).
    pub remote_retries: u64,
    /// Reads that failed after their retries.
    pub remote_failures: u64,
}

/// Largest gap between two ranges read as one request: fetching a few KB
/// more costs less than another round trip.
pub const COALESCE_GAP: u64 = 64 << 10;

/// The URL of `name` inside the folder at `url` (`http://h/scan.octree/` +
/// `metadata.json`), with the folder URL's query (`?token=…`) kept.
pub fn join(url: &str, name: &str) -> String {
    let (base, query) = match url.split_once('?') {
        Some((base, query)) => (base, Some(query)),
        None => (url, None),
    };
    let joined = format!("{}/{name}", base.trim_end_matches('/'));
    match query {
        Some(q) => format!("{joined}?{q}"),
        None => joined,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_are_told_from_paths() {
        for url in ["http://h/a", "https://h/a.copc.laz", "s3://bucket/key", "gs://b/k"] {
            assert!(is_url(Path::new(url)), "{url}");
        }
        for path in ["scan.octree", "/tmp/a://b", "a/b", "://x"] {
            assert!(!is_url(Path::new(path)), "{path}");
        }
        assert_eq!(join("http://h/scan.octree/", "metadata.json"), "http://h/scan.octree/metadata.json");
        assert_eq!(join("http://h/scan.octree", "octree.bin"), "http://h/scan.octree/octree.bin");
        assert_eq!(join("http://h/scan.octree/?sig=a/b", "octree.bin"), "http://h/scan.octree/octree.bin?sig=a/b");
    }

    #[test]
    fn a_copc_file_is_told_from_a_folder_by_the_path_of_its_url() {
        assert!(is_copc_url("https://h/scan.copc.laz?X-Amz-Signature=a%2Fb&X-Amz-Expires=60"));
        assert!(is_copc_url("s3://bucket/Scan.COPC.LAZ"));
        assert!(!is_copc_url("https://h/scan.octree/?name=x.copc.laz"));
        assert!(!is_copc_url("https://h/scan.copc.laz/"));
    }
}
