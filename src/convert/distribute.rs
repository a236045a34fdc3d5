//! Pass 2: distribute every point into the file of its chunk (a subset:
//! every point of the chunks it owns, [`Sources::owned`]).
//!
//! Each worker converts records to the output schema (cube-relative u32
//! coordinates in the XYZ slot) and gathers
//! them in a small buffer per chunk. A full buffer is written with one
//! positioned write at an offset reserved atomically, so workers never wait
//! on each other and memory is `threads × chunks × buffer` at most.

use super::batches::for_each_batch;
use super::count::ChunkPlan;
use super::schema::Schema;
use super::ConvertError;
use crate::dataset::{grid::morton3, Grid};
use crate::input::InputFile;
use crate::progress::Progress;
use std::fs::File;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

pub fn chunk_path(dir: &Path, id: usize) -> PathBuf {
    dir.join(format!("chunk-{id:05}.bin"))
}

/// What a share of a conversion reads, and which chunks it keeps.
#[derive(Clone, Copy)]
pub struct Sources<'a> {
    pub inputs: &'a [InputFile],
    /// Each input's index among all the conversion's inputs (the schema's tile).
    pub tiles: &'a [usize],
    /// Per chunk: whether its points are kept (another subset's are skipped).
    pub owned: &'a [bool],
}

struct Sinks<'a> {
    /// One file an owned chunk.
    files: Vec<Option<File>>,
    written: Vec<AtomicU64>,
    dir: &'a Path,
}

impl Sinks<'_> {
    fn write(&self, chunk: usize, bytes: &[u8]) -> Result<(), ConvertError> {
        let at = self.written[chunk].fetch_add(bytes.len() as u64, Ordering::Relaxed);
        let file = self.files[chunk].as_ref().expect("only owned chunks are written");
        file.write_all_at(bytes, at).map_err(|e| ConvertError::output(&chunk_path(self.dir, chunk), e))
    }
}

/// Every chunk file stays open while distributing: raise the soft limit on
/// open files (often 1024, under the ~1500 chunks of a 500M-point input) to
/// `needed`, up to the hard limit, or refuse before anything is written.
fn allow_open_files(needed: u64) -> Result<(), ConvertError> {
    let mut lim = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
    // SAFETY: `lim` is a valid rlimit for getrlimit to fill.
    if unsafe { libc::getrlimit(libc::RLIMIT_NOFILE, &mut lim) } != 0 || lim.rlim_cur >= needed {
        return Ok(());
    }
    let raised = libc::rlimit { rlim_cur: needed.min(lim.rlim_max), rlim_max: lim.rlim_max };
    // SAFETY: setrlimit reads a valid rlimit; raising the soft limit up to the hard one is always allowed.
    let ok = unsafe { libc::setrlimit(libc::RLIMIT_NOFILE, &raised) } == 0;
    if !ok || raised.rlim_cur < needed {
        return Err(ConvertError::OpenFiles { needed, limit: lim.rlim_max });
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
pub fn distribute(
    sources: &Sources,
    schema: &Schema,
    grid: &Grid,
    plan: &ChunkPlan,
    dir: &Path,
    threads: usize,
    batch_points: u64,
    buffer_bytes: usize,
    progress: &Progress,
) -> Result<(), ConvertError> {
    let Sources { inputs, tiles, owned } = *sources;
    allow_open_files(owned.iter().filter(|&&o| o).count() as u64 + 64)?;
    let files = (0..plan.chunks.len())
        .map(|i| match owned[i] {
            true => {
                File::create(chunk_path(dir, i)).map(Some).map_err(|e| ConvertError::output(&chunk_path(dir, i), e))
            }
            false => Ok(None),
        })
        .collect::<Result<Vec<_>, _>>()?;
    let sinks = Sinks { files, written: plan.chunks.iter().map(|_| AtomicU64::new(0)).collect(), dir };
    let adapters: Vec<_> = inputs.iter().zip(tiles).map(|(f, &tile)| schema.adapter(tile, f)).collect();
    let stride = schema.record_len;
    let flush_at = buffer_bytes.max(stride) / stride * stride;
    let level = plan.level;
    // Points outside the cube the count pass found: only a file that changed
    // since then has any. Counted, not written, and reported below.
    let outside = AtomicU64::new(0);
    let states = for_each_batch(
        inputs,
        threads,
        batch_points,
        progress,
        || vec![Vec::<u8>::new(); plan.chunks.len()],
        |buffers, batch| {
            let adapter = &adapters[batch.file];
            for (i, rec) in batch.data.raw_bytes().chunks_exact(batch.data.record_len()).enumerate() {
                let Some(rel) = grid.relative(adapter.units(rec)) else {
                    outside.fetch_add(1, Ordering::Relaxed);
                    continue;
                };
                let m = morton3(grid.cell(0, rel[0], level), grid.cell(1, rel[1], level), grid.cell(2, rel[2], level));
                let chunk = plan.cell_chunk[m as usize] as usize;
                match owned.get(chunk) {
                    Some(true) => {}
                    Some(false) => continue,
                    // A cell the count pass found empty: the file changed since.
                    None => {
                        outside.fetch_add(1, Ordering::Relaxed);
                        continue;
                    }
                }
                let buf = &mut buffers[chunk];
                if buf.capacity() == 0 {
                    buf.reserve_exact(flush_at);
                }
                let start = buf.len();
                buf.resize(start + stride, 0);
                let out = &mut buf[start..start + stride];
                adapter.record(rec, out).map_err(|e| {
                    ConvertError::Input(crate::input::InputError::Decode {
                        path: inputs[batch.file].path.clone(),
                        at: batch.first + i as u64,
                        reason: e.to_string(),
                    })
                })?;
                for a in 0..3 {
                    out[a * 4..a * 4 + 4].copy_from_slice(&rel[a].to_le_bytes());
                }
                if buf.len() >= flush_at {
                    sinks.write(chunk, buf)?;
                    buf.clear();
                }
            }
            Ok(())
        },
    )?;
    for buffers in states {
        for (chunk, buf) in buffers.iter().enumerate() {
            if !buf.is_empty() {
                sinks.write(chunk, buf)?;
            }
        }
    }
    for (i, c) in plan.chunks.iter().enumerate().filter(|&(i, _)| owned[i]) {
        let got = sinks.written[i].load(Ordering::Relaxed);
        if got != c.points * stride as u64 {
            return Err(ConvertError::ChunkCount { chunk: i, received: got / stride as u64, counted: c.points });
        }
    }
    // Every chunk got its count, yet points fell outside: reported as the
    // chunk past the last, which the count pass gave none.
    let outside = outside.into_inner();
    if outside > 0 {
        return Err(ConvertError::ChunkCount { chunk: plan.chunks.len(), received: outside, counted: 0 });
    }
    Ok(())
}
