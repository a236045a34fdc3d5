//! The octree writer: one thread appends finished nodes to `octree.bin`.
//!
//! Indexing workers send encoded nodes through a bounded channel, so when the
//! disk falls behind the workers block instead of piling nodes up in memory
//! (back-pressure). The writer records where each attribute block landed; the
//! hierarchy is written from those records at the end.

use super::ConvertError;
use crate::dataset::{NodeKey, NodeRecord};
use crossbeam::channel::{bounded, Receiver, Sender};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;

/// A finished node: one byte block per stored attribute, and its checksum.
pub struct EncodedNode {
    pub key: NodeKey,
    pub child_mask: u8,
    pub points: u32,
    pub blocks: Vec<Vec<u8>>,
    /// CRC-32 of each block, as the hierarchy record stores it.
    pub checksums: Vec<u32>,
}

/// The records of every written node, and the size of `octree.bin`.
type Written = (Vec<NodeRecord>, u64);

pub struct OctreeWriter {
    sender: Option<Sender<EncodedNode>>,
    thread: Option<JoinHandle<Result<Written, ConvertError>>>,
}

impl OctreeWriter {
    /// Starts the writer thread; at most `backlog` nodes wait in the channel.
    pub fn start(path: &Path, backlog: usize) -> Result<OctreeWriter, ConvertError> {
        let file = File::create(path).map_err(|e| ConvertError::output(path, e))?;
        let (sender, receiver) = bounded(backlog.max(1));
        let path = path.to_path_buf();
        let thread = std::thread::Builder::new()
            .name("octree-writer".into())
            .spawn(move || write_loop(path, BufWriter::with_capacity(4 << 20, file), receiver))
            .map_err(|e| ConvertError::Internal(format!("cannot start the writer thread: {e}")))?;
        Ok(OctreeWriter { sender: Some(sender), thread: Some(thread) })
    }

    pub fn sender(&self) -> Sender<EncodedNode> {
        self.sender.clone().expect("writer is open")
    }

    /// Waits for every node to be written; returns the records and the file size.
    pub fn finish(mut self) -> Result<Written, ConvertError> {
        drop(self.sender.take());
        self.thread
            .take()
            .expect("finish once")
            .join()
            .map_err(|_| ConvertError::Internal("the writer thread panicked".into()))?
    }
}

fn write_loop(
    path: PathBuf,
    mut out: BufWriter<File>,
    receiver: Receiver<EncodedNode>,
) -> Result<Written, ConvertError> {
    let mut records = Vec::new();
    let mut offset = 0u64;
    for node in receiver {
        let mut blocks = Vec::with_capacity(node.blocks.len());
        for block in &node.blocks {
            out.write_all(block).map_err(|e| ConvertError::output(&path, e))?;
            blocks.push((offset, block.len() as u64));
            offset += block.len() as u64;
        }
        records.push(NodeRecord {
            key: node.key,
            child_mask: node.child_mask,
            points: node.points,
            blocks,
            checksums: node.checksums,
        });
    }
    out.flush().map_err(|e| ConvertError::output(&path, e))?;
    Ok((records, offset))
}
