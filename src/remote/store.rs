//! The `object_store` client behind [`RemoteStore`]: one client and a small
//! tokio runtime a server or bucket, the counting HTTP service, version
//! pinning and the mapping of failures to [`RemoteError`] (see the module
//! docs of `remote`).

use super::cache::RangeCache;
use super::{RemoteError, RemoteOptions, RemoteTotals, COALESCE_GAP, SCHEMES};
use object_store::client::{HttpClient, HttpConnector, HttpError, HttpRequest, HttpResponse, HttpService};
use object_store::{BackoffConfig, ClientOptions, GetOptions, GetRange, ObjectStore, RetryConfig};
use std::ops::Range;
use std::sync::atomic::{AtomicU16, AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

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

/// The HTTP attempts of one read, carried in its request's extensions: how
/// many, and the status of the last answer (what an error is classified by).
#[derive(Debug, Clone, Default)]
pub(super) struct Attempts {
    count: Arc<AtomicUsize>,
    status: Arc<AtomicU16>,
}

impl Attempts {
    fn retries(&self) -> usize {
        self.count.load(Ordering::Relaxed).saturating_sub(1)
    }

    /// The last answer's status, if it was an error (4xx, 5xx).
    fn error_status(&self) -> Option<u16> {
        Some(self.status.load(Ordering::Relaxed)).filter(|&s| s >= 400)
    }
}

/// The query of an object's URL, carried in each of its requests' extensions:
/// object_store builds request URLs from the path alone.
#[derive(Debug, Clone)]
struct UrlQuery(Arc<str>);

/// The reqwest client behind every store, counting each HTTP attempt
/// (object_store retries below the read, so only the service sees them).
#[derive(Debug)]
struct CountingService {
    client: reqwest::Client,
    counters: Arc<Counters>,
}

#[async_trait::async_trait]
impl HttpService for CountingService {
    async fn call(&self, mut req: HttpRequest) -> Result<HttpResponse, HttpError> {
        self.counters.requests.fetch_add(1, Ordering::Relaxed);
        let attempts = req.extensions().get::<Attempts>().cloned();
        if let Some(a) = &attempts {
            a.count.fetch_add(1, Ordering::Relaxed);
        }
        if let Some(UrlQuery(query)) = req.extensions().get::<UrlQuery>().cloned() {
            // Checked to make a valid URI when the object was opened.
            if let Ok(uri) = with_query(req.uri(), &query) {
                *req.uri_mut() = uri;
            }
        }
        let response = HttpService::call(&self.client, req).await;
        if let (Some(a), Ok(r)) = (&attempts, &response) {
            a.status.store(r.status().as_u16(), Ordering::Relaxed);
        }
        response
    }
}

/// A kept-alive connection idle this long is not reused: servers close idle
/// connections after their own timeout (`pointao serve` 10 s, Apache 5 s), and
/// a request written as the server's close arrives fails and is retried
/// (reqwest's default keeps them 90 s).
const POOL_IDLE: Duration = Duration::from_secs(4);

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
            .pool_idle_timeout(POOL_IDLE)
            .build()
            .map_err(|e| object_store::Error::Generic { store: "HTTP", source: Box::new(e) })?;
        Ok(HttpClient::new(CountingService { client, counters: self.counters.clone() }))
    }
}

/// `uri` with `query` as its query.
fn with_query(uri: &http::Uri, query: &str) -> Result<http::Uri, http::Error> {
    let mut parts = uri.clone().into_parts();
    parts.path_and_query = Some(format!("{}?{query}", uri.path()).try_into()?);
    Ok(http::Uri::from_parts(parts)?)
}

/// One server or bucket, its runtime, cache and counters.
pub struct RemoteStore {
    pub(super) store: Box<dyn ObjectStore>,
    /// An HTTP(S) server rather than a cloud store: only its URLs keep their query.
    pub(super) http: bool,
    pub(super) runtime: tokio::runtime::Runtime,
    cache: Option<RangeCache>,
    counters: Arc<Counters>,
}

/// One object of a [`RemoteStore`]: its URL, size and version.
pub struct RemoteObject {
    store: Arc<RemoteStore>,
    url: String,
    path: object_store::path::Path,
    query: Option<UrlQuery>,
    len: u64,
    /// The version opened: every read is pinned to it, and it is part of every cache key.
    version: Version,
}

/// What tells one version of an object from another: its ETag, its
/// Last-Modified (HTTP dates are whole seconds) and its size.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Version {
    etag: Option<String>,
    modified: Option<chrono::DateTime<chrono::Utc>>,
    size: u64,
}

impl Version {
    fn of(meta: &object_store::ObjectMeta) -> Version {
        // object_store gives the epoch for a missing Last-Modified.
        let modified = Some(meta.last_modified).filter(|m| m.timestamp() != 0 || m.timestamp_subsec_nanos() != 0);
        Version { etag: meta.e_tag.clone(), modified, size: meta.size }
    }

    /// The version's part of a cache key; `None` where the server sends
    /// neither an ETag nor a Last-Modified: nothing tells a rewrite at the same
    /// size from the old object, so nothing of it is cached.
    fn cache_key(&self) -> Option<String> {
        match (&self.etag, self.modified) {
            (Some(etag), _) => Some(format!("etag {etag} size {}", self.size)),
            (None, Some(m)) => Some(format!("modified {} size {}", m.timestamp(), self.size)),
            (None, None) => None,
        }
    }

    /// Asks the server for this version only: `If-Match` with a strong ETag
    /// (a weak one never matches), else `If-Unmodified-Since`. A server that
    /// ignores both is caught by the check of each answer's version.
    fn pin(&self, options: &mut GetOptions) {
        match (&self.etag, self.modified) {
            (Some(etag), _) if !etag.starts_with("W/") => options.if_match = Some(etag.clone()),
            (_, Some(m)) => options.if_unmodified_since = Some(m),
            _ => {}
        }
    }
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
        let http = matches!(parsed.scheme(), "http" | "https");
        Ok(Arc::new(RemoteStore { store, http, runtime, cache, counters }))
    }

    /// Opens the object at `url` (on this store's server): its size and
    /// version, from a read of its first byte (which also shows the server
    /// answers ranges). Each open asks the server anew.
    pub fn open(self: &Arc<Self>, url: &str) -> Result<RemoteObject, RemoteError> {
        let (path, query) = object_path(url)?;
        let query = match query {
            Some(_) if !self.http => {
                let reason = "a query (?…) is kept only on http(s) URLs".to_string();
                return Err(RemoteError::Url { url: url.to_string(), reason });
            }
            Some(q) => Some(UrlQuery(q.into())),
            None => None,
        };
        let object = RemoteObject {
            store: self.clone(),
            url: url.to_string(),
            path,
            query,
            len: 0,
            version: Version { etag: None, modified: None, size: 0 },
        };
        let (attempts, options) = object.options(0..1);
        let meta = self.run(url, &attempts, async {
            let result = self.store.get_opts(&object.path, options).await?;
            let meta = result.meta.clone();
            result.bytes().await.map(|_| meta)
        })?;
        Ok(RemoteObject { len: meta.size, version: Version::of(&meta), ..object })
    }

    /// Runs one request on the runtime, counting it and turning its failure into a [`RemoteError`].
    pub(super) fn run<T>(
        &self,
        url: &str,
        attempts: &Attempts,
        read: impl std::future::Future<Output = object_store::Result<T>>,
    ) -> Result<T, RemoteError> {
        self.counters.reads.fetch_add(1, Ordering::Relaxed);
        self.runtime.block_on(read).map_err(|e| {
            self.counters.failures.fetch_add(1, Ordering::Relaxed);
            classify(url, &e, attempts)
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

    /// A request for `range` of this object: counted, with the URL's query,
    /// pinned to the version opened (none yet while opening).
    fn options(&self, range: Range<u64>) -> (Attempts, GetOptions) {
        let attempts = Attempts::default();
        let mut options = GetOptions { range: Some(GetRange::Bounded(range)), ..GetOptions::default() };
        self.version.pin(&mut options);
        options.extensions.insert(attempts.clone());
        if let Some(q) = &self.query {
            options.extensions.insert(q.clone());
        }
        (attempts, options)
    }

    /// Fills `buf` with the bytes from `offset`: from the cache where it has
    /// them, else one range request of the version opened (then cached).
    pub fn read_exact_at(&self, buf: &mut [u8], offset: u64) -> Result<(), RemoteError> {
        let range = offset..offset + buf.len() as u64;
        if buf.is_empty() {
            return Ok(());
        }
        let store = &self.store;
        let key = self.version.cache_key();
        let cache = store.cache.as_ref().zip(key.as_deref());
        if let Some(bytes) = cache.and_then(|(c, key)| c.get(&self.url, key, &range)) {
            if bytes.len() == buf.len() {
                buf.copy_from_slice(&bytes);
                store.counters.bytes_cached.fetch_add(bytes.len() as u64, Ordering::Relaxed);
                return Ok(());
            }
        }
        let (attempts, options) = self.options(range.clone());
        let bytes = store.run(&self.url, &attempts, async {
            let result = store.store.get_opts(&self.path, options).await?;
            // An answer of another version (a server that ignores the conditions): its body is not read.
            if Version::of(&result.meta) != self.version {
                return Ok(None);
            }
            result.bytes().await.map(Some)
        })?;
        let Some(bytes) = bytes else {
            store.counters.failures.fetch_add(1, Ordering::Relaxed);
            return Err(RemoteError::Changed { url: self.url.clone() });
        };
        if bytes.len() != buf.len() {
            store.counters.failures.fetch_add(1, Ordering::Relaxed);
            return Err(RemoteError::ShortRead { url: self.url.clone(), range, got: bytes.len() as u64 });
        }
        store.counters.bytes_fetched.fetch_add(bytes.len() as u64, Ordering::Relaxed);
        buf.copy_from_slice(&bytes);
        if let Some((c, key)) = cache {
            c.put(&self.url, key, &range, &bytes);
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

/// The object path of `url` on its server (percent-decoded) and its query, if it has one.
pub(super) fn object_path(url: &str) -> Result<(object_store::path::Path, Option<String>), RemoteError> {
    let bad = |reason: String| RemoteError::Url { url: url.to_string(), reason };
    let parsed = url::Url::parse(url).map_err(|e| bad(e.to_string()))?;
    let path = object_store::path::Path::from_url_path(parsed.path()).map_err(|e| bad(e.to_string()))?;
    let query = parsed.query().filter(|q| !q.is_empty()).map(str::to_string);
    if let Some(q) = &query {
        with_query(&http::Uri::from_static("/"), q).map_err(|e| bad(format!("its query: {e}")))?;
    }
    Ok((path, query))
}

/// One line for an object_store failure: by its typed error (object_store's
/// variant, here or among its causes, as a resumed body wraps it), else by
/// the status of the last answer the HTTP client got.
fn classify(url: &str, e: &object_store::Error, attempts: &Attempts) -> RemoteError {
    use object_store::Error as E;
    let url = url.to_string();
    let (retries, status) = (attempts.retries(), attempts.error_status());
    let mut typed = Some(e as &(dyn std::error::Error + 'static));
    while let Some(t) = typed {
        match t.downcast_ref::<E>() {
            Some(E::NotFound { .. }) => return RemoteError::NotFound { url },
            Some(E::NotSupported { .. }) => return RemoteError::NoRange { url },
            Some(E::Precondition { .. }) => return RemoteError::Changed { url },
            Some(E::PermissionDenied { .. }) => return RemoteError::Refused { url, status: status.unwrap_or(403) },
            Some(E::Unauthenticated { .. }) => return RemoteError::Refused { url, status: status.unwrap_or(401) },
            _ => typed = t.source(),
        }
    }
    match status {
        Some(status) if status >= 500 || status == 429 => RemoteError::Server { url, status, retries },
        Some(status) => RemoteError::Refused { url, status },
        None => RemoteError::Transfer { url, reason: innermost(e), retries },
    }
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
    fn a_query_goes_on_the_request_uri() {
        let uri: http::Uri = "http://h:8/a/scan.copc.laz".parse().unwrap();
        let with = with_query(&uri, "X-Amz-Signature=a%2Fb").unwrap();
        assert_eq!(with.to_string(), "http://h:8/a/scan.copc.laz?X-Amz-Signature=a%2Fb");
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
