//! Loader threads: decode requested nodes off the render thread.
//!
//! Requests go to a pool of workers through a crossbeam channel; decoded
//! nodes come back through another. The number of requests in flight is
//! bounded, and the caller issues them in priority order, so the nodes the
//! view needs most arrive first and a fast flight never queues thousands of
//! stale loads.

use super::decode::{decode, ColorMode, ColorScale, DecodedNode};
use crate::dataset::{Dataset, NodeKey};
use crossbeam::channel::{unbounded, Receiver, Sender};
use std::collections::HashSet;
use std::sync::Arc;
use std::thread::JoinHandle;

pub type LoadKey = (NodeKey, ColorMode);

pub struct Loader {
    requests: Option<Sender<LoadKey>>,
    results: Receiver<Option<DecodedNode>>,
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
                            if tx.send(decode(&ds, key, mode, &scale)).is_err() {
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
        self.in_flight.insert((key, mode));
        self.requests.as_ref().expect("loader open").send((key, mode)).is_ok()
    }

    pub fn is_loading(&self, key: NodeKey, mode: ColorMode) -> bool {
        self.in_flight.contains(&(key, mode))
    }

    pub fn in_flight(&self) -> usize {
        self.in_flight.len()
    }

    fn finish(&mut self, r: Option<DecodedNode>) -> Option<DecodedNode> {
        let node = r?;
        self.in_flight.remove(&(node.key, node.mode));
        Some(node)
    }

    /// Decoded nodes that are ready now, without waiting.
    pub fn poll(&mut self, max: usize) -> Vec<DecodedNode> {
        let mut out = Vec::new();
        while out.len() < max {
            match self.results.try_recv() {
                Ok(r) => out.extend(self.finish(r)),
                Err(_) => break,
            }
        }
        out
    }

    /// Waits for the next decoded node; `None` when nothing is in flight.
    pub fn wait(&mut self) -> Option<DecodedNode> {
        while !self.in_flight.is_empty() {
            let r = self.results.recv().ok()?;
            if let Some(n) = self.finish(r) {
                return Some(n);
            }
        }
        None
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
