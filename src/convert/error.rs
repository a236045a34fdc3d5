//! Why a conversion failed: one variant a cause, each message naming the
//! file and the problem in one line.

use super::{crs, lattice};
use crate::input::InputError;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConvertError {
    #[error(transparent)]
    Input(#[from] InputError),
    /// Object storage (a plan, part or dataset at a URL) failed; the message names the URL.
    #[error(transparent)]
    Remote(#[from] crate::remote::RemoteError),
    #[error("no input files (give LAS/LAZ files or folders holding them)")]
    NoInput,
    #[error(transparent)]
    Staging(#[from] crate::staging::StagingError),
    #[error("cannot write {}: {source}", path.display())]
    Output { path: PathBuf, source: std::io::Error },
    #[error(
        "{}: the points span {span} steps of {} on the {axis} axis; at most 2^32 = 4294967296 fit \
         (--rescale S stores them on a coarser scale S, moving points by up to S/2)",
        path.display(), crate::progress::number(*scale)
    )]
    Extent { path: PathBuf, axis: char, span: u128, scale: f64 },
    #[error(
        "{}: the octree cube, as wide as the widest axis, is {} steps of {} on the {axis} axis; \
         at most 2^43 fit (--rescale S with a coarser {axis} scale fits it)",
        path.display(), crate::progress::number(*span), crate::progress::number(*scale)
    )]
    CubeExtent { path: PathBuf, axis: char, span: f64, scale: f64 },
    #[error(
        "no common {axis} lattice holds every point exactly: {}; \
         --rescale S stores them on scale S, moving points by up to S/2",
        lattice::describe(*.axis, .tiles)
    )]
    Lattice { axis: char, tiles: Vec<lattice::AxisTile> },
    #[error(
        "the tiles are in different coordinate systems: {}; \
         --crs-mismatch ignore merges them anyway",
        crs::describe_systems(.systems)
    )]
    CrsMismatch { systems: Vec<(String, Vec<PathBuf>)> },
    #[error("--threads 0: at least one worker thread is needed (leave --threads out to use all {available} cores)")]
    NoThreads { available: usize },
    #[error("--rescale {scale}: the scale must be finite and > 0")]
    Rescale { scale: f64 },
    #[error(
        "--memory-limit {} is too small for {threads} threads: the plan needs at least {} ({needed} bytes)",
        mib(*limit), mib(*needed)
    )]
    MemoryLimit { limit: u64, needed: u64, threads: usize },
    #[error(
        "--max-leaf-points {max_leaf_points}: chunks that hold such a leaf need a --memory-limit of at least \
         {} with {threads} threads (it is {})",
        mib(*needed), mib(*limit)
    )]
    LeafSize { max_leaf_points: usize, needed: u64, limit: u64, threads: usize },
    #[error(
        "the conversion keeps {needed} files open (one a chunk) but this system allows at most {limit}: \
         raise the hard limit on open files (ulimit -Hn) or convert the tiles in parts"
    )]
    OpenFiles { needed: u64, limit: u64 },
    #[error("cannot encode {}: {source}", path.display())]
    Metadata { path: PathBuf, source: serde_json::Error },
    #[error("cannot start the {thread} thread: {source}")]
    ThreadStart { thread: &'static str, source: std::io::Error },
    #[error("internal error: the {thread} thread panicked")]
    Panicked { thread: &'static str },
    #[error("internal error: a thread panicked while holding the {lock}")]
    Poisoned { lock: &'static str },
    /// Only seen if the writer thread ended without an error while nodes were still being sent;
    /// otherwise [`writer::OctreeWriter::finish`] replaces it with the writer's own error.
    #[error("internal error: the octree writer stopped before the last node was sent")]
    WriterStopped,
    #[error(
        "chunk {chunk} received {received} points where the count pass found {counted}: \
         an input file changed during the conversion, or this is a bug"
    )]
    ChunkCount { chunk: usize, received: u64, counted: u64 },
    #[error("extra bytes: {0}")]
    ExtraBytes(String),
    #[error("internal error: the octree stores {stored} points of the {read} read")]
    PointsLost { stored: u64, read: u64 },
    /// A plan file (or an input it names) that cannot be used.
    #[error("{}: {problem}", path.display())]
    Plan { path: PathBuf, problem: String },
    /// A part given to the merge (or found at a subset's output) that cannot be used.
    #[error("part {}: {problem}", path.display())]
    Part { path: PathBuf, problem: String },
    /// Reading a dataset just written back (`bench convert` times its decoding).
    #[error("reading the converted dataset back: {0}")]
    ReadBack(Box<crate::dataset::DatasetError>),
}

/// A byte count as a user would write it to `--memory-limit`.
fn mib(bytes: u64) -> String {
    format!("{:.1} MiB", bytes as f64 / (1u64 << 20) as f64)
}

impl ConvertError {
    pub fn output(path: &Path, source: std::io::Error) -> ConvertError {
        ConvertError::Output { path: path.to_path_buf(), source }
    }

    /// A file that cannot be read (an input, a plan's part), naming it.
    pub fn input(path: &Path, source: std::io::Error) -> ConvertError {
        ConvertError::Input(InputError::Open { path: path.to_path_buf(), source })
    }
}
