//! Loader threads: decode requested nodes off the render thread.
//!
//! Requests go to a pool of workers through a crossbeam channel; every
//! request comes back through another as a [`Loaded`] that carries its key,
//! decoded or failed, so a node that cannot be read leaves the in-flight set
//! like any other and the caller learns which one and why. The number of
//! requests in flight is bounded, and the caller issues them in priority
//! order, so the nodes the view needs most arrive first and a fast flight
//! never queues thousands of stale loads.
//!
//! Dropping the loader cancels what is queued: a worker takes no job after
//! the drop began, and the drop waits at most [`SHUTDOWN_WAIT`] for the jobs
//! already running (a remote read may retry for a minute) before leaving
//! those workers to finish on their own, so a viewer closes at once even
//! with a slow server.
//!
//! Hierarchy pages of a paged dataset ([`Dataset::load_page`]) go through the
//! same queue and threads: a [`Job::Page`] comes back as a [`Done::Page`]
//! with the page's nodes (already added to the dataset) or why it failed.

use super::colour::ColorSpec;
use super::decode::{decode, ColorScale, DecodedNode};
use crate::dataset::{Dataset, DatasetError, NodeKey, Page};
use crossbeam::channel::{unbounded, Receiver, RecvTimeoutError, Sender};
use std::collections::HashSet;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Longest a drop of the loader waits for the jobs its workers are running.
pub const SHUTDOWN_WAIT: Duration = Duration::from_millis(250);

/// A node and the colours it is decoded in.
pub type LoadKey = (NodeKey, ColorSpec);

/// A node the loader could not decode, and why.
#[derive(Debug, thiserror::Error)]
#[error("{error}")]
pub struct LoadFailure {
    pub key: LoadKey,
    /// Boxed: a failure is rare, and a `Loaded` stays as small as its success.
    pub error: Box<DatasetError>,
}

/// What one node request came back as.
pub type Loaded = Result<DecodedNode, LoadFailure>;

/// One hierarchy page request come back: its root key and its page, or why not.
pub struct PageLoaded {
    pub key: NodeKey,
    pub page: Result<Page, Box<DatasetError>>,
}

/// Work for a loader thread.
enum Job {
    Node(LoadKey),
    /// The hierarchy page rooted at this node.
    Page(NodeKey),
}

/// What a loader thread sends back.
pub enum Done {
    Node(Loaded),
    Page(PageLoaded),
}

pub struct Loader {
    requests: Option<Sender<Job>>,
    results: Receiver<Done>,
    in_flight: HashSet<LoadKey>,
    pages_in_flight: HashSet<NodeKey>,
    /// Pages that came back while [`Loader::wait`] or [`Loader::poll`] looked for nodes.
    pages_done: Vec<PageLoaded>,
    max_in_flight: usize,
    workers: Vec<JoinHandle<()>>,
    /// Set when the loader is dropped: workers take no further job.
    cancelled: Arc<AtomicBool>,
    /// Closed once every worker has ended (each holds a sender).
    exited: Receiver<()>,
}

impl Loader {
    /// `tags`: decode each point's class and returns too ([`DecodedNode::tags`]).
    pub fn new(ds: Arc<Dataset>, scale: ColorScale, threads: usize, max_in_flight: usize, tags: bool) -> Loader {
        let (req_tx, req_rx) = unbounded::<Job>();
        let (res_tx, res_rx) = unbounded();
        let cancelled = Arc::new(AtomicBool::new(false));
        let (exit_tx, exited) = unbounded::<()>();
        let workers = (0..threads.max(1))
            .map(|i| {
                let (ds, rx, tx, scale) = (ds.clone(), req_rx.clone(), res_tx.clone(), scale.clone());
                let (cancelled, exit_tx) = (cancelled.clone(), exit_tx.clone());
                std::thread::Builder::new()
                    .name(format!("loader-{i}"))
                    .spawn(move || {
                        let _exit = exit_tx;
                        for job in rx {
                            if cancelled.load(Ordering::Relaxed) {
                                break;
                            }
                            let done = match job {
                                Job::Node((key, spec)) => Done::Node(
                                    decode(&ds, key, spec, &scale, tags)
                                        .map_err(|error| LoadFailure { key: (key, spec), error: Box::new(error) }),
                                ),
                                Job::Page(key) => {
                                    Done::Page(PageLoaded { key, page: ds.load_page(key).map_err(Box::new) })
                                }
                            };
                            if tx.send(done).is_err() {
                                break;
                            }
                        }
                    })
                    .expect("spawn a loader thread")
            })
            .collect();
        Loader {
            requests: Some(req_tx),
            results: res_rx,
            in_flight: HashSet::new(),
            pages_in_flight: HashSet::new(),
            pages_done: Vec::new(),
            max_in_flight: max_in_flight.max(1),
            workers,
            cancelled,
            exited,
        }
    }

    /// Asks for a node unless it is already on its way or the pipeline is full;
    /// returns whether the request was taken.
    pub fn request(&mut self, key: NodeKey, spec: impl Into<ColorSpec>) -> bool {
        let spec: ColorSpec = spec.into();
        if self.in_flight.contains(&(key, spec)) {
            return true;
        }
        if self.in_flight() >= self.max_in_flight {
            return false;
        }
        let sent = self.requests.as_ref().is_some_and(|r| r.send(Job::Node((key, spec))).is_ok());
        if sent {
            self.in_flight.insert((key, spec));
        }
        sent
    }

    /// Asks for the hierarchy page rooted at `key`, as [`Loader::request`]
    /// does for a node (pages share the bound on requests in flight).
    pub fn request_page(&mut self, key: NodeKey) -> bool {
        if self.pages_in_flight.contains(&key) {
            return true;
        }
        if self.in_flight() >= self.max_in_flight {
            return false;
        }
        let sent = self.requests.as_ref().is_some_and(|r| r.send(Job::Page(key)).is_ok());
        if sent {
            self.pages_in_flight.insert(key);
        }
        sent
    }

    /// Root keys of the hierarchy pages being loaded.
    pub fn pages_in_flight(&self) -> impl Iterator<Item = NodeKey> + '_ {
        self.pages_in_flight.iter().copied()
    }

    pub fn is_loading(&self, key: NodeKey, spec: impl Into<ColorSpec>) -> bool {
        self.in_flight.contains(&(key, spec.into()))
    }

    /// Node and page requests in flight.
    pub fn in_flight(&self) -> usize {
        self.in_flight.len() + self.pages_in_flight.len()
    }

    fn finish(&mut self, done: Done) -> Done {
        match &done {
            Done::Node(Ok(node)) => self.in_flight.remove(&(node.key, node.spec)),
            Done::Node(Err(failure)) => self.in_flight.remove(&failure.key),
            Done::Page(p) => self.pages_in_flight.remove(&p.key),
        };
        done
    }

    /// The next request come back, node or page, without waiting.
    pub fn poll_any(&mut self) -> Option<Done> {
        if let Some(p) = self.pages_done.pop() {
            return Some(Done::Page(p));
        }
        let done = self.results.try_recv().ok()?;
        Some(self.finish(done))
    }

    /// Waits for the next request to come back, node or page; `None` when nothing is in flight.
    pub fn wait_any(&mut self) -> Option<Done> {
        if let Some(p) = self.pages_done.pop() {
            return Some(Done::Page(p));
        }
        if self.in_flight() == 0 {
            return None;
        }
        let done = self.results.recv().ok()?;
        Some(self.finish(done))
    }

    /// Node requests that came back by now (decoded or failed), without
    /// waiting; pages that come back meanwhile wait for [`Loader::poll_any`].
    pub fn poll(&mut self, max: usize) -> Vec<Loaded> {
        let mut out = Vec::new();
        while out.len() < max {
            match self.results.try_recv() {
                Ok(done) => match self.finish(done) {
                    Done::Node(r) => out.push(r),
                    Done::Page(p) => self.pages_done.push(p),
                },
                Err(_) => break,
            }
        }
        out
    }

    /// Waits for the next node request to come back; `None` when no node is in flight.
    pub fn wait(&mut self) -> Option<Loaded> {
        while !self.in_flight.is_empty() {
            match self.finish(self.results.recv().ok()?) {
                Done::Node(r) => return Some(r),
                Done::Page(p) => self.pages_done.push(p),
            }
        }
        None
    }
}

impl Drop for Loader {
    fn drop(&mut self) {
        self.cancelled.store(true, Ordering::Relaxed);
        drop(self.requests.take());
        let deadline = Instant::now() + SHUTDOWN_WAIT;
        loop {
            match self.exited.recv_deadline(deadline) {
                Ok(()) => continue,
                Err(RecvTimeoutError::Disconnected) => {
                    // Every worker has ended: joining cannot block.
                    for w in self.workers.drain(..) {
                        let _ = w.join();
                    }
                    return;
                }
                // Still running a job: detached, it ends after that job.
                Err(RecvTimeoutError::Timeout) => return,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failure_carries_its_key_and_message() {
        let key = (NodeKey::ROOT, crate::stream::ColorMode::Rgb.into());
        let f =
            LoadFailure { key, error: Box::new(DatasetError::UnknownNode { path: "d".into(), key: NodeKey::ROOT }) };
        assert_eq!(f.key, key);
        assert_eq!(f.to_string(), "d: no level-0 node (0, 0, 0) in the hierarchy");
    }
}
