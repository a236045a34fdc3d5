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
//! reply gives its size and ETag and shows whether the server answers
//! ranges at all (a server that answers 200 with the whole object is
//! refused with one line, as a 404 or a 5xx is). Every later read is a
//! bounded range, checked to be the length asked for.
//!
//! object_store retries failed requests (5xx, dropped connections, also
//! mid-body, resuming from the last byte) with its backoff; every HTTP
//! attempt passes through [`CountingService`], so [`RemoteTotals`] says how
//! many requests went out and how many of them were retries.

pub mod cache;

use cache::RangeCache;
use object_store::client::{HttpClient, HttpConnector, HttpError, HttpRequest, HttpResponse, HttpService};
use object_store::{BackoffConfig, ClientOptions, GetOptions, GetRange, ObjectStore, RetryConfig};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// URL schemes a dataset may be opened from.
pub const SCHEMES: [&str; 5] = ["http", "https", "s3", "gs", "az"];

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

/// Counters shared by a store's reads and its HTTP service.
#[derive(Debug, Default)]
struct Counters {
    bytes_fetched: AtomicU64,
    bytes_cached: AtomicU64,
    /// HTTP attempts.
    requests: AtomicU64,
    /// Reads asked of object_store; each is one first attempt, the rest of `requests` are retries.
    reads: AtomicU64,
    failures: AtomicU64,
}

/// The HTTP attempts of one read, carried in its request's extensions.
#[derive(Debug, Clone, Default)]
struct Attempts(Arc<AtomicUsize>);

/// The reqwest client behind every store, counting each HTTP attempt
/// (object_store retries below the read, so only the service sees them).
#[derive(Debug)]
struct CountingService {
    client: reqwest::Client,
    counters: Arc<Counters>,
}

#[async_trait::async_trait]
impl HttpService for CountingService {
    async fn call(&self, req: HttpRequest) -> Result<HttpResponse, HttpError> {
        self.counters.requests.fetch_add(1, Ordering::Relaxed);
        if let Some(a) = req.extensions().get::<Attempts>() {
            a.0.fetch_add(1, Ordering::Relaxed);
        }
        HttpService::call(&self.client, req).await
    }
}

#[derive(Debug)]
struct CountingConnector {
    counters: Arc<Counters>,
    timeout: Duration,
}

impl HttpConnector for CountingConnector {
    fn connect(&self, _: &ClientOptions) -> object_store::Result<HttpClient> {
        let client = reqwest::Client::builder()
            .connect_timeout(Duration::from_secs(5))
            .read_timeout(self.timeout)
            .build()
            .map_err(|e| object_store::Error::Generic { store: "HTTP", source: Box::new(e) })?;
        Ok(HttpClient::new(CountingService { client, counters: self.counters.clone() }))
    }
}

/// One server or bucket, its runtime, cache and counters.
pub struct RemoteStore {
    store: Box<dyn ObjectStore>,
    runtime: tokio::runtime::Runtime,
    cache: Option<RangeCache>,
    counters: Arc<Counters>,
}

/// One object of a [`RemoteStore`]: its URL, size and version.
pub struct RemoteObject {
    store: Arc<RemoteStore>,
    url: String,
    path: object_store::path::Path,
    len: u64,
    /// The ETag, or the size where the server sends none: part of every cache key,
    /// so a changed object never serves the old one's bytes.
    version: String,
}

impl RemoteStore {
    /// A client for the server or bucket of `url` (`http(s)://host/…`, `s3://bucket/…`).
    pub fn connect(url: &str, options: &RemoteOptions) -> Result<Arc<RemoteStore>, RemoteError> {
        let bad = |reason: String| RemoteError::Url { url: url.to_string(), reason };
        let parsed = url::Url::parse(url).map_err(|e| bad(e.to_string()))?;
        if !SCHEMES.contains(&parsed.scheme()) {
            return Err(bad(format!("scheme {}:// is not one of {}", parsed.scheme(), SCHEMES.join(", "))));
        }
        install_crypto_provider();
        let counters = Arc::new(Counters::default());
        let connector = CountingConnector { counters: counters.clone(), timeout: options.timeout };
        let retry = RetryConfig {
            backoff: BackoffConfig {
                init_backoff: options.first_backoff,
                max_backoff: Duration::from_secs(8),
                base: 2.0,
            },
            max_retries: options.max_retries,
            retry_timeout: options.timeout,
        };
        let client_err = |e: object_store::Error| RemoteError::Client { url: url.to_string(), reason: one_line(&e) };
        // The cloud stores' builders share no trait: one macro builds each the same way,
        // credentials from their own variables (AWS_*, GOOGLE_*, AZURE_*).
        macro_rules! cloud {
            ($builder:ty) => {
                Box::new(
                    <$builder>::from_env()
                        .with_url(url)
                        .with_retry(retry)
                        .with_http_connector(connector)
                        .build()
                        .map_err(client_err)?,
                )
            };
        }
        let store: Box<dyn ObjectStore> = match parsed.scheme() {
            "s3" => cloud!(object_store::aws::AmazonS3Builder),
            "gs" => cloud!(object_store::gcp::GoogleCloudStorageBuilder),
            "az" => cloud!(object_store::azure::MicrosoftAzureBuilder),
            _ => {
                let base =
                    format!("{}://{}", parsed.scheme(), &parsed[url::Position::BeforeHost..url::Position::AfterPort]);
                Box::new(
                    object_store::http::HttpBuilder::new()
                        .with_url(base)
                        .with_retry(retry)
                        .with_http_connector(connector)
                        .build()
                        .map_err(client_err)?,
                )
            }
        };
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .thread_name("pointao-net")
            .enable_all()
            .build()
            .map_err(|e| RemoteError::Client { url: url.to_string(), reason: e.to_string() })?;
        let cache = options.cache_dir.as_deref().map(|dir| RangeCache::open(dir, options.cache_bytes));
        Ok(Arc::new(RemoteStore { store, runtime, cache, counters }))
    }

    /// Opens the object at `url` (on this store's server): its size and ETag,
    /// from a read of its first byte (which also shows the server answers ranges).
    pub fn open(self: &Arc<Self>, url: &str) -> Result<RemoteObject, RemoteError> {
        let path = object_path(url)?;
        let attempts = Attempts::default();
        let mut options = GetOptions { range: Some(GetRange::Bounded(0..1)), ..GetOptions::default() };
        options.extensions.insert(attempts.clone());
        let meta = self.run(url, &attempts, async {
            let result = self.store.get_opts(&path, options).await?;
            let meta = result.meta.clone();
            result.bytes().await.map(|_| meta)
        })?;
        let version = meta.e_tag.unwrap_or_else(|| format!("size {}", meta.size));
        Ok(RemoteObject { store: self.clone(), url: url.to_string(), path, len: meta.size, version })
    }

    /// Runs one read on the runtime, counting it and turning its failure into a [`RemoteError`].
    fn run<T>(
        &self,
        url: &str,
        attempts: &Attempts,
        read: impl std::future::Future<Output = object_store::Result<T>>,
    ) -> Result<T, RemoteError> {
        self.counters.reads.fetch_add(1, Ordering::Relaxed);
        self.runtime.block_on(read).map_err(|e| {
            self.counters.failures.fetch_add(1, Ordering::Relaxed);
            let retries = attempts.0.load(Ordering::Relaxed).saturating_sub(1);
            classify(url, &e, retries)
        })
    }

    /// What this store's reads did so far.
    pub fn totals(&self) -> RemoteTotals {
        let c = &self.counters;
        let requests = c.requests.load(Ordering::Relaxed);
        RemoteTotals {
            remote_bytes_fetched: c.bytes_fetched.load(Ordering::Relaxed),
            remote_bytes_cached: c.bytes_cached.load(Ordering::Relaxed),
            remote_requests: requests,
            remote_retries: requests.saturating_sub(c.reads.load(Ordering::Relaxed)),
            remote_failures: c.failures.load(Ordering::Relaxed),
        }
    }
}

impl RemoteObject {
    pub fn len(&self) -> u64 {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn url(&self) -> &str {
        &self.url
    }

    /// The store this object is read through (its counters).
    pub fn store(&self) -> &Arc<RemoteStore> {
        &self.store
    }

    /// Fills `buf` with the bytes from `offset`: from the cache where it has
    /// them, else one range request (then cached).
    pub fn read_exact_at(&self, buf: &mut [u8], offset: u64) -> Result<(), RemoteError> {
        let range = offset..offset + buf.len() as u64;
        if buf.is_empty() {
            return Ok(());
        }
        let store = &self.store;
        if let Some(bytes) = store.cache.as_ref().and_then(|c| c.get(&self.url, &self.version, &range)) {
            if bytes.len() == buf.len() {
                buf.copy_from_slice(&bytes);
                store.counters.bytes_cached.fetch_add(bytes.len() as u64, Ordering::Relaxed);
                return Ok(());
            }
        }
        let attempts = Attempts::default();
        let mut options = GetOptions { range: Some(GetRange::Bounded(range.clone())), ..GetOptions::default() };
        options.extensions.insert(attempts.clone());
        let bytes = store.run(&self.url, &attempts, async {
            let result = store.store.get_opts(&self.path, options).await?;
            result.bytes().await
        })?;
        if bytes.len() != buf.len() {
            store.counters.failures.fetch_add(1, Ordering::Relaxed);
            return Err(RemoteError::ShortRead { url: self.url.clone(), range, got: bytes.len() as u64 });
        }
        store.counters.bytes_fetched.fetch_add(bytes.len() as u64, Ordering::Relaxed);
        buf.copy_from_slice(&bytes);
        if let Some(c) = &store.cache {
            c.put(&self.url, &self.version, &range, &bytes);
        }
        Ok(())
    }

    /// Reads several ranges, each range's bytes in order. Ranges that touch
    /// or lie within [`COALESCE_GAP`] of each other go as one request (a
    /// node's attribute blocks are neighbours in `octree.bin`).
    pub fn read_ranges(&self, ranges: &[Range<u64>]) -> Result<Vec<Vec<u8>>, RemoteError> {
        let mut order: Vec<usize> = (0..ranges.len()).collect();
        order.sort_by_key(|&i| ranges[i].start);
        let mut out = vec![Vec::new(); ranges.len()];
        let mut run: Vec<usize> = Vec::new();
        let mut flush = |run: &mut Vec<usize>| -> Result<(), RemoteError> {
            let (Some(&first), Some(end)) = (run.first(), run.iter().map(|&i| ranges[i].end).max()) else {
                return Ok(());
            };
            let start = ranges[first].start;
            let mut span = vec![0; (end - start) as usize];
            self.read_exact_at(&mut span, start)?;
            for &i in run.iter() {
                out[i] = span[(ranges[i].start - start) as usize..(ranges[i].end - start) as usize].to_vec();
            }
            run.clear();
            Ok(())
        };
        let mut run_end = 0;
        for i in order {
            if !run.is_empty() && ranges[i].start > run_end + COALESCE_GAP {
                flush(&mut run)?;
            }
            run_end = if run.is_empty() { ranges[i].end } else { run_end.max(ranges[i].end) };
            run.push(i);
        }
        flush(&mut run)?;
        Ok(out)
    }

    /// The whole object.
    pub fn read_all(&self) -> Result<Vec<u8>, RemoteError> {
        let mut buf = vec![0; self.len as usize];
        self.read_exact_at(&mut buf, 0)?;
        Ok(buf)
    }
}

/// Largest gap between two ranges read as one request: fetching a few KB
/// more costs less than another round trip.
pub const COALESCE_GAP: u64 = 64 << 10;

/// The object path of `url` on its server (percent-decoded).
fn object_path(url: &str) -> Result<object_store::path::Path, RemoteError> {
    let bad = |reason: String| RemoteError::Url { url: url.to_string(), reason };
    let parsed = url::Url::parse(url).map_err(|e| bad(e.to_string()))?;
    object_store::path::Path::from_url_path(parsed.path()).map_err(|e| bad(e.to_string()))
}

/// The URL of `name` inside the folder at `url` (`http://h/scan.octree/` + `metadata.json`).
pub fn join(url: &str, name: &str) -> String {
    format!("{}/{name}", url.trim_end_matches('/'))
}

/// One line for an object_store failure, naming the status where there is one.
fn classify(url: &str, e: &object_store::Error, retries: usize) -> RemoteError {
    let url = url.to_string();
    match e {
        object_store::Error::NotFound { .. } => return RemoteError::NotFound { url },
        object_store::Error::NotSupported { .. } => return RemoteError::NoRange { url },
        _ => {}
    }
    let text = one_line(e);
    match status_in(&text) {
        Some(status) if status >= 500 || status == 429 => RemoteError::Server { url, status, retries },
        Some(status) => RemoteError::Refused { url, status },
        None => RemoteError::Transfer { url, reason: innermost(e), retries },
    }
}

/// The HTTP status object_store's message quotes ("non-2xx status code: 500 …").
fn status_in(text: &str) -> Option<u16> {
    let at = text.find("status code: ")? + "status code: ".len();
    text[at..].split(|c: char| !c.is_ascii_digit()).next()?.parse().ok()
}

/// An error and its causes on one line.
fn one_line(e: &dyn std::error::Error) -> String {
    let mut line = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        let text = s.to_string();
        if !line.contains(&text) {
            line = format!("{line}: {text}");
        }
        source = s.source();
    }
    line.replace('\n', " ")
}

/// The root cause of a transfer failure ("connection refused"), what a user can act on.
fn innermost(e: &dyn std::error::Error) -> String {
    let mut last = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        last = s.to_string();
        source = s.source();
    }
    last.replace('\n', " ")
}

/// TLS through rustls with ring (no cmake, no OpenSSL: aws-lc-rs would add
/// minutes to a cold build): installed once for the process; a provider
/// already installed stays. rustls deprecates ring's provider only for its
/// lack of post-quantum key exchange.
#[allow(deprecated)]
fn install_crypto_provider() {
    let _ = rustls::crypto::ring::default_provider().install_default();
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
    }

    #[test]
    fn statuses_are_read_from_messages() {
        assert_eq!(status_in("Server returned non-2xx status code: 500 Internal Server Error: x"), Some(500));
        assert_eq!(status_in("error sending request"), None);
    }

    #[test]
    fn unsupported_schemes_are_one_line() {
        let e = RemoteStore::connect("ftp://host/scan.copc.laz", &RemoteOptions::default()).err().unwrap();
        assert_eq!(
            e.to_string(),
            "ftp://host/scan.copc.laz: not a URL pointao reads (scheme ftp:// is not one of http, https, s3, gs, az)"
        );
    }

    #[test]
    fn cloud_schemes_build_a_client_or_say_in_one_line_what_is_missing() {
        for url in ["s3://bucket/scan.copc.laz", "gs://bucket/scan.copc.laz", "az://container/scan.copc.laz"] {
            match RemoteStore::connect(url, &RemoteOptions::default()) {
                Ok(_) => {}
                Err(e) => {
                    let line = e.to_string();
                    assert!(line.starts_with(url) && !line.contains('\n'), "{line}");
                    assert!(!line.contains("not a URL pointao reads"), "{line}");
                }
            }
        }
    }
}
