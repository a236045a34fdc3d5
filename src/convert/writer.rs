//! The octree writer: one thread appends finished nodes to `octree.bin`.
//!
//! Indexing workers send encoded nodes through a bounded channel, so when the
//! disk falls behind the workers block instead of piling nodes up in memory
//! (back-pressure). Each worker's [`NodeSender`] compresses the blocks
//! (format version 3, [`crate::dataset::codec`]) and checksums what will be
//! stored before it queues them, so that work runs on every indexing thread
//! in parallel and the queue holds compressed bytes. The writer records where
//! each attribute block landed; the hierarchy is written from those records
//! at the end.

use super::ConvertError;
use crate::dataset::codec::{encode_block, Content};
use crate::dataset::{block_checksum, NodeKey, NodeRecord};
use crossbeam::channel::{bounded, Receiver, Sender};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::thread::JoinHandle;

/// A finished node: one byte block per stored attribute, and its checksum.
pub struct EncodedNode {
    pub key: NodeKey,
    pub child_mask: u8,
    pub points: u32,
    pub blocks: Vec<Vec<u8>>,
    /// CRC-32 of each stored block, as the hierarchy record stores it (the
    /// [`NodeSender`] computes them).
    pub checksums: Vec<u32>,
}

/// How the senders store blocks: as they are (format version 2), or each
/// compressed as its attribute's content and bytes a point say (version 3).
#[derive(Debug, Clone)]
pub enum BlockEncoding {
    Raw,
    Compressed(Arc<[(Content, usize)]>),
}

/// The records of every written node, and the size of `octree.bin`.
type Written = (Vec<NodeRecord>, u64);

pub struct OctreeWriter {
    sender: NodeSender,
    thread: JoinHandle<Result<Written, ConvertError>>,
}

/// A worker's end of the writer's channel.
#[derive(Clone)]
pub struct NodeSender {
    sender: Sender<EncodedNode>,
    encoding: BlockEncoding,
}

impl NodeSender {
    /// Compresses the node's blocks (as the writer's encoding says) and
    /// checksums them on the calling thread, then queues the node, waiting
    /// while the backlog is full. Fails only when the writer thread has
    /// stopped, with [`ConvertError::WriterStopped`]: why it stopped is what
    /// [`OctreeWriter::finish`] returns.
    pub fn send(&self, mut node: EncodedNode) -> Result<(), ConvertError> {
        if let BlockEncoding::Compressed(contents) = &self.encoding {
            for (block, &(content, element)) in node.blocks.iter_mut().zip(contents.iter()) {
                let mut stored = Vec::new();
                encode_block(block, element, content, &mut stored);
                *block = stored;
            }
        }
        node.checksums = node.blocks.iter().map(|b| block_checksum(b)).collect();
        self.sender.send(node).map_err(|_| ConvertError::WriterStopped)
    }
}

impl OctreeWriter {
    /// Starts the writer thread; at most `backlog` nodes wait in the channel,
    /// their blocks stored as `encoding` says.
    pub fn start(path: &Path, backlog: usize, encoding: BlockEncoding) -> Result<OctreeWriter, ConvertError> {
        let file = File::create(path).map_err(|e| ConvertError::output(path, e))?;
        Self::spawn(path, file, 0, backlog, encoding)
    }

    /// [`OctreeWriter::start`] after the bytes already in `path` (the merge:
    /// the parts' blocks, then the levels it samples).
    pub fn append(path: &Path, backlog: usize, encoding: BlockEncoding) -> Result<OctreeWriter, ConvertError> {
        let file = File::options().append(true).open(path).map_err(|e| ConvertError::output(path, e))?;
        let end = file.metadata().map_err(|e| ConvertError::output(path, e))?.len();
        Self::spawn(path, file, end, backlog, encoding)
    }

    fn spawn(
        path: &Path,
        file: File,
        offset: u64,
        backlog: usize,
        encoding: BlockEncoding,
    ) -> Result<OctreeWriter, ConvertError> {
        let (sender, receiver) = bounded(backlog.max(1));
        let path = path.to_path_buf();
        let thread = std::thread::Builder::new()
            .name("octree-writer".into())
            .spawn(move || write_loop(path, BufWriter::with_capacity(4 << 20, file), offset, receiver))
            .map_err(|source| ConvertError::ThreadStart { thread: "octree writer", source })?;
        Ok(OctreeWriter { sender: NodeSender { sender, encoding }, thread })
    }

    pub fn sender(&self) -> NodeSender {
        self.sender.clone()
    }

    /// Waits for every node to be written, once the work that sent them ended
    /// with `sent`; returns its value with the records and the file size.
    ///
    /// The first real error wins. When the writer cannot write (a full disk,
    /// a file size limit), the senders see only a closed channel
    /// ([`ConvertError::WriterStopped`]): then the writer's own error, naming
    /// `octree.bin` and the OS error, is what the user sees. Any other error
    /// of the senders came first, and comes before what the writer may meet
    /// while it writes out the rest.
    pub fn finish<T>(self, sent: Result<T, ConvertError>) -> Result<(T, Written), ConvertError> {
        drop(self.sender);
        let written = self.thread.join().map_err(|_| ConvertError::Panicked { thread: "octree writer" });
        match sent {
            Err(ConvertError::WriterStopped) => Err(written?.err().unwrap_or(ConvertError::WriterStopped)),
            Err(e) => Err(e),
            Ok(value) => Ok((value, written??)),
        }
    }
}

fn write_loop(
    path: PathBuf,
    mut out: BufWriter<File>,
    mut offset: u64,
    receiver: Receiver<EncodedNode>,
) -> Result<Written, ConvertError> {
    let mut records = Vec::new();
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

#[cfg(test)]
mod tests {
    use super::*;

    fn node(digit: u8, blocks: Vec<Vec<u8>>) -> EncodedNode {
        let checksums = blocks.iter().map(|b| crate::dataset::block_checksum(b)).collect();
        EncodedNode { key: NodeKey::ROOT.child(digit), child_mask: digit, points: 3, blocks, checksums }
    }

    #[test]
    fn blocks_land_at_the_recorded_offsets() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("octree.bin");
        let writer = OctreeWriter::start(&path, 2, BlockEncoding::Raw).unwrap();
        // Blocks of different sizes (an empty one among them), sent from two threads.
        let sent: Vec<EncodedNode> = (0..8u8)
            .map(|d| node(d, vec![vec![d; 12 * usize::from(d)], vec![0xa0 | d; 5 + usize::from(d) * 1000]]))
            .collect();
        let expect: Vec<(NodeKey, Vec<Vec<u8>>)> = sent.iter().map(|n| (n.key, n.blocks.clone())).collect();
        let (a, b) = sent.split_at(4);
        std::thread::scope(|s| {
            for half in [a, b] {
                let sender = writer.sender();
                s.spawn(move || {
                    for n in half {
                        sender.send(node(n.child_mask, n.blocks.clone())).unwrap();
                    }
                });
            }
        });
        let ((), (records, size)) = writer.finish(Ok(())).unwrap();
        let file = std::fs::read(&path).unwrap();
        assert_eq!(size, file.len() as u64);
        assert_eq!(size, expect.iter().flat_map(|(_, b)| b).map(|b| b.len() as u64).sum::<u64>());
        assert_eq!(records.len(), expect.len());
        for (key, blocks) in &expect {
            let r = records.iter().find(|r| r.key == *key).expect("every node has a record");
            assert_eq!(r.blocks.len(), blocks.len());
            for (&(offset, len), want) in r.blocks.iter().zip(blocks) {
                assert_eq!(len, want.len() as u64);
                assert_eq!(&file[offset as usize..(offset + len) as usize], &want[..], "{key}");
            }
            assert_eq!(r.checksums, blocks.iter().map(|b| crate::dataset::block_checksum(b)).collect::<Vec<_>>());
        }
        // No two blocks overlap: together they tile the file.
        let mut ranges: Vec<(u64, u64)> = records.iter().flat_map(|r| r.blocks.iter().copied()).collect();
        ranges.sort_unstable();
        assert!(ranges.windows(2).all(|w| w[0].0 + w[0].1 == w[1].0), "{ranges:?}");
    }

    /// /dev/full fails every write with ENOSPC, as a full disk would.
    #[test]
    fn a_full_disk_is_the_error_the_senders_see() {
        let full = Path::new("/dev/full");
        let writer = OctreeWriter::start(full, 1, BlockEncoding::Raw).unwrap();
        let sender = writer.sender();
        // Blocks larger than the write buffer go to the file at once, so the writer fails on the first.
        let sent = (0..64u8).try_for_each(|d| sender.send(node(d % 8, vec![vec![d; 5 << 20]])));
        assert!(matches!(sent, Err(ConvertError::WriterStopped)), "the channel closes when the writer fails");
        drop(sender);
        let e = writer.finish(sent).unwrap_err();
        assert!(
            matches!(&e, ConvertError::Output { path, source } if path == full
                && source.raw_os_error() == Some(libc::ENOSPC)),
            "{e:?}"
        );
        assert!(e.to_string().starts_with("cannot write /dev/full: "), "{e}");

        // An error of the senders' own came first, and is the one reported.
        let writer = OctreeWriter::start(full, 1, BlockEncoding::Raw).unwrap();
        writer.sender().send(node(0, vec![vec![1; 100]])).unwrap();
        let first = ConvertError::ChunkCount { chunk: 3, received: 1, counted: 2 };
        let e = writer.finish::<()>(Err(first)).unwrap_err();
        assert!(matches!(e, ConvertError::ChunkCount { chunk: 3, .. }), "{e:?}");

        // Nothing failed on the senders' side: the writer's last flush is what failed.
        let writer = OctreeWriter::start(full, 1, BlockEncoding::Raw).unwrap();
        writer.sender().send(node(0, vec![vec![1; 100]])).unwrap();
        assert!(matches!(writer.finish(Ok(())), Err(ConvertError::Output { .. })));
    }
}
