//! Loader threads: decode requested nodes off the render thread.
//!
//! Requests go to a pool of workers through a crossbeam channel; every
//! request comes back through another as a [`Loaded`] that carries its key,
//! decoded or failed, so a node that cannot be read leaves the in-flight set
//! like any other and the caller learns which one and why. The number of
//! requests in flight is bounded, and the caller issues them in priority
//! order, so the nodes the view needs most arrive first and a fast flight
//! never queues thousands of stale loads.

use super::decode::{decode, ColorMode, ColorScale, DecodedNode};
use crate::dataset::{Dataset, DatasetError, NodeKey};
use crossbeam::channel::{unbounded, Receiver, Sender};
use std::collections::HashSet;
use std::sync::Arc;
use std::thread::JoinHandle;

pub type LoadKey = (NodeKey, ColorMode);

/// A node the loader could not decode, and why.
#[derive(Debug, thiserror::Error)]
#[error("{error}")]
pub struct LoadFailure {
    pub key: LoadKey,
    /// Boxed: a failure is rare, and a `Loaded` stays as small as its success.
    pub error: Box<DatasetError>,
}

/// What one request came back as.
pub type Loaded = Result<DecodedNode, LoadFailure>;

pub struct Loader {
    requests: Option<Sender<LoadKey>>,
    results: Receiver<Loaded>,
    in_flight: HashSet<LoadKey>,
    max_in_flight: usize,
    workers: Vec<JoinHandle<()>>,
}

impl Loader {
    pub fn new(ds: Arc<Dataset>, scale: ColorScale, threads: usize, max_in_flight: usize) -> Loader {
        let (req_tx, req_rx) = unbounded::<LoadKey>();
        let (res_tx, res_rx) = unbounded();
        let workers = (0..threads.max(1))
            .map(|i| {
                let (ds, rx, tx) = (ds.clone(), req_rx.clone(), res_tx.clone());
                std::thread::Builder::new()
                    .name(format!("loader-{i}"))
                    .spawn(move || {
                        for (key, mode) in rx {
                            let loaded = decode(&ds, key, mode, &scale)
                                .map_err(|error| LoadFailure { key: (key, mode), error: Box::new(error) });
                            if tx.send(loaded).is_err() {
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
            max_in_flight: max_in_flight.max(1),
            workers,
        }
    }

    /// Asks for a node unless it is already on its way or the pipeline is full;
    /// returns whether the request was taken.
    pub fn request(&mut self, key: NodeKey, mode: ColorMode) -> bool {
        if self.in_flight.contains(&(key, mode)) {
            return true;
        }
        if self.in_flight.len() >= self.max_in_flight {
            return false;
        }
        let sent = self.requests.as_ref().is_some_and(|r| r.send((key, mode)).is_ok());
        if sent {
            self.in_flight.insert((key, mode));
        }
        sent
    }

    pub fn is_loading(&self, key: NodeKey, mode: ColorMode) -> bool {
        self.in_flight.contains(&(key, mode))
    }

    pub fn in_flight(&self) -> usize {
        self.in_flight.len()
    }

    fn finish(&mut self, r: Loaded) -> Loaded {
        let key = match &r {
            Ok(node) => (node.key, node.mode),
            Err(failure) => failure.key,
        };
        self.in_flight.remove(&key);
        r
    }

    /// Requests that came back by now (decoded or failed), without waiting.
    pub fn poll(&mut self, max: usize) -> Vec<Loaded> {
        let mut out = Vec::new();
        while out.len() < max {
            match self.results.try_recv() {
                Ok(r) => out.push(self.finish(r)),
                Err(_) => break,
            }
        }
        out
    }

    /// Waits for the next request to come back; `None` when nothing is in flight.
    pub fn wait(&mut self) -> Option<Loaded> {
        if self.in_flight.is_empty() {
            return None;
        }
        let r = self.results.recv().ok()?;
        Some(self.finish(r))
    }
}

impl Drop for Loader {
    fn drop(&mut self) {
        drop(self.requests.take());
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failure_carries_its_key_and_message() {
        let key = (NodeKey::ROOT, ColorMode::Rgb);
        let f =
            LoadFailure { key, error: Box::new(DatasetError::UnknownNode { path: "d".into(), key: NodeKey::ROOT }) };
        assert_eq!(f.key, key);
        assert_eq!(f.to_string(), "d: no level-0 node (0, 0, 0) in the hierarchy");
    }
}
