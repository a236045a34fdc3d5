//! The memory plan: what `--memory-limit` allows each phase.
//!
//! A limit is a plan, not a hope: fixed costs are taken first, and every
//! buffer, batch and chunk size follows from what is left, so the peak stays
//! under the limit (measured in docs/benchmarks.md) or the run is refused up front
//! with the number the plan needs.

use super::sampler::Sampler;
use super::{count, upper, ConvertError, ConvertOptions};

/// Chunks never exceed this many points, even when memory would allow more:
/// smaller chunks sort in cache and balance better across threads (measured
/// on the 15M-point scene: 1M-point chunks convert faster than 3.5M-point ones
/// and peak lower), and the result does not depend on the chunk size.
const MAX_CHUNK_POINTS: f64 = 1e6;

/// What one worker's distribution buffers take together at most: each write
/// stays tens of KiB up to ~1000 chunks (150M points, 458 chunks: 73 KiB a
/// write), and the whole is small beside the batches and the chunks being
/// indexed.
const DISTRIBUTION_BYTES_PER_WORKER: f64 = 32.0 * 1024.0 * 1024.0;

/// Memory the process needs whatever the settings: code, stacks, allocator
/// arenas, reader buffers.
const BASELINE_BYTES: u64 = 24 << 20;

/// Sizes derived from the memory limit.
///
/// Fixed costs come first (the baseline, each worker's 16 MiB sampling grid,
/// the counting grids); what remains is split: 15 % for the batches in
/// flight, 15 % (at most 32 MiB a worker) for the distribution buffers, 50 % for the chunks being
/// indexed (and later the groups of residues above them, see [`upper`]), and
/// the rest as headroom for the writer's backlog and allocator slack.
pub(super) struct Budget {
    pub(super) limit: u64,
    /// What the fixed costs leave of the limit, bytes.
    free: f64,
    threads: u64,
    pub(super) batch_points: u64,
    pub(super) max_chunk_points: u64,
    /// Points one worker may index at once by the plan, whatever chunk size a caller forces.
    indexing_points: u64,
    pub(super) writer_backlog: usize,
}

/// Bytes a point takes while a chunk is indexed: the records twice while
/// they are gathered in sorted order, 16 bytes of sort keys (32 during the
/// radix sort, while the records are held once), which then hold the Morton
/// codes and node lists, and the candidates of the node being sampled.
fn indexing_bytes_per_point(record_len: usize) -> u64 {
    2 * record_len as u64 + 48
}

impl Budget {
    pub(super) fn new(opts: &ConvertOptions, record_len: usize, grid_level: u8) -> Result<Budget, ConvertError> {
        let threads = opts.threads.max(1) as u64;
        let sampler = Sampler::bytes(opts.sampling);
        let fixed = BASELINE_BYTES + threads * sampler + (threads + 2) * count::grid_bytes(grid_level);
        let needed = fixed + (16 << 20);
        if opts.memory_limit < needed {
            return Err(ConvertError::MemoryLimit { limit: opts.memory_limit, needed, threads: opts.threads });
        }
        let free = (opts.memory_limit - fixed) as f64;
        let t = threads as f64;
        let batch_points = ((0.15 * free) / ((t + 2.0) * record_len as f64)).clamp(1024.0, 1_000_000.0) as u64;
        let per_point = indexing_bytes_per_point(record_len) as f64;
        let fit = (0.50 * free) / (t * per_point);
        // A chunk holds at least one leaf (the octree is independent of the
        // chunk size only while no chunk is smaller than a leaf): a leaf size
        // above the usual cap raises it, where memory holds such chunks.
        let leaf = opts.max_leaf_points as f64;
        if leaf > MAX_CHUNK_POINTS && fit < leaf && opts.max_chunk_points.is_none() {
            return Err(ConvertError::LeafSize {
                max_leaf_points: opts.max_leaf_points,
                needed: (fixed as f64 + 2.0 * leaf * t * per_point) as u64,
                limit: opts.memory_limit,
                threads: opts.threads,
            });
        }
        let indexing_points = fit as u64;
        let derived = fit.min(MAX_CHUNK_POINTS).max(leaf) as u64;
        Ok(Budget {
            limit: opts.memory_limit,
            free,
            threads,
            batch_points,
            max_chunk_points: opts.max_chunk_points.unwrap_or(derived).max(1),
            indexing_points: indexing_points.max(derived),
            writer_backlog: 4 * opts.threads.max(1),
        })
    }

    /// Each worker's buffer per chunk while distributing, from the real
    /// number of chunks (every worker holds one buffer for each).
    ///
    /// A worker's buffers together take a fixed share, at most
    /// [`DISTRIBUTION_BYTES_PER_WORKER`], whatever the number of chunks: a
    /// larger input has more chunks, and with a fixed size per buffer the
    /// memory would grow with the input (it did: 474 MiB at 150M points
    /// against 247 MiB at 15M). Only the 4 KiB floor grows with the chunks,
    /// 4 KiB a chunk a worker.
    pub(super) fn buffer_bytes(&self, chunks: usize) -> usize {
        let per_worker = (0.15 * self.free / self.threads as f64).min(DISTRIBUTION_BYTES_PER_WORKER);
        (per_worker / chunks.max(1) as f64).clamp(4096.0, 1024.0 * 1024.0) as usize
    }

    pub(super) fn upper(&self, record_len: usize) -> upper::UpperBudget {
        upper::UpperBudget {
            points_per_worker: self.indexing_points,
            bytes_per_point: indexing_bytes_per_point(record_len),
            limit: self.limit,
        }
    }
}
