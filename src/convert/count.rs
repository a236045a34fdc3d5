//! Pass 1: count points into a coarse grid, then merge cells into chunks.
//!
//! The grid is the octree's level `G` (at most 128³ cells, indexed in Morton
//! order so that a parent cell's children are 8 consecutive entries), chosen
//! from the point count so that a cell holds about 64 points on average: fine
//! enough to cut chunks well, small enough to count in cache. Counting
//! also finds the tight bounds. Chunks are the shallowest octree nodes holding
//! at most `max_chunk_points`; each is later indexed on its own, in memory.

use super::batches::for_each_batch;
use super::schema::Schema;
use super::spill::Spill;
use super::ConvertError;
use crate::dataset::grid::demorton3;
use crate::dataset::{Grid, NodeKey};
use crate::input::InputFile;
use crate::progress::Progress;

/// Finest grid level used for counting (128³ cells).
pub const MAX_GRID_LEVEL: u8 = 7;

/// The counting grid's level for `points` points in `grid`.
pub fn grid_level(grid: &Grid, points: u64) -> u8 {
    let mut level = 0;
    while level < MAX_GRID_LEVEL.min(grid.max_level) && (1u64 << (3 * level)) * 64 < points {
        level += 1;
    }
    level
}

/// Bytes one worker's counting grid takes at `level`.
pub fn grid_bytes(level: u8) -> u64 {
    8 << (3 * u32::from(level))
}

pub struct Counts {
    pub level: u8,
    /// Points per grid cell, Morton order.
    pub cells: Vec<u64>,
    /// Tight lattice bounds of all points; `None` without points.
    pub tight: Option<([i64; 3], [i64; 3])>,
    /// Whether some point fell outside the grid's cube (the header bounds lied).
    pub outside: bool,
    /// The farthest any point moved onto the lattice (world units; 0 unless `--rescale`).
    pub moved: f64,
}

struct State {
    cells: Vec<u64>,
    lo: [i64; 3],
    hi: [i64; 3],
    outside: bool,
    moved: f64,
}

/// Which inputs a count reads, and the grid level it counts at (that of all the inputs).
pub struct Share {
    pub files: std::ops::Range<usize>,
    pub level: u8,
}

impl Share {
    /// Every one of `inputs`, at the level their points fill `grid` to.
    pub fn all(inputs: &[InputFile], grid: &Grid) -> Share {
        let total: u64 = inputs.iter().map(|f| f.points()).sum();
        Share { files: 0..inputs.len(), level: grid_level(grid, total) }
    }
}

/// Counts the inputs of `share` into `grid` at `share.level`: all of them
/// ([`Share::all`]), or one machine's share of a count split by input file,
/// summed with the others' by [`Counts::add`]. Batches of tiles with a
/// [`Spill`] are also written to it.
#[allow(clippy::too_many_arguments)]
pub fn count(
    inputs: &[InputFile],
    share: &Share,
    spills: &[Option<Spill>],
    schema: &Schema,
    grid: &Grid,
    threads: usize,
    batch_points: u64,
    progress: &Progress,
) -> Result<Counts, ConvertError> {
    let level = share.level;
    let n_cells = 1usize << (3 * level);
    let first = share.files.start;
    let inputs = &inputs[share.files.clone()];
    let spills = spills.get(share.files.clone()).unwrap_or(&[]);
    let adapters: Vec<_> = inputs.iter().enumerate().map(|(i, f)| schema.adapter(first + i, f)).collect();
    let states = for_each_batch(
        inputs,
        threads,
        batch_points,
        progress,
        || State { cells: vec![0; n_cells], lo: [i64::MAX; 3], hi: [i64::MIN; 3], outside: false, moved: 0.0 },
        |st, batch| {
            if let Some(spill) = spills.get(batch.file).and_then(Option::as_ref) {
                spill.write(batch.first, batch.data.raw_bytes())?;
            }
            let adapter = &adapters[batch.file];
            let moves = adapter.moves_points();
            for rec in batch.data.raw_bytes().chunks_exact(batch.data.record_len()) {
                let u = adapter.units(rec);
                if moves {
                    st.moved = st.moved.max(adapter.moved(rec, u));
                }
                for (a, &v) in u.iter().enumerate() {
                    st.lo[a] = st.lo[a].min(v);
                    st.hi[a] = st.hi[a].max(v);
                }
                if !grid.contains_units(u) {
                    st.outside = true;
                    continue;
                }
                let rel: [u32; 3] = std::array::from_fn(|a| (u[a] - grid.min_units[a]) as u32);
                let m = crate::dataset::grid::morton3(
                    grid.cell(0, rel[0], level),
                    grid.cell(1, rel[1], level),
                    grid.cell(2, rel[2], level),
                );
                st.cells[m as usize] += 1;
            }
            Ok(())
        },
    )?;
    let mut cells = vec![0u64; n_cells];
    let mut lo = [i64::MAX; 3];
    let mut hi = [i64::MIN; 3];
    let mut outside = false;
    let mut moved = 0.0f64;
    for st in states {
        moved = moved.max(st.moved);
        for (c, v) in cells.iter_mut().zip(&st.cells) {
            *c += v;
        }
        for a in 0..3 {
            lo[a] = lo[a].min(st.lo[a]);
            hi[a] = hi[a].max(st.hi[a]);
        }
        outside |= st.outside;
    }
    let tight = (lo[0] <= hi[0]).then_some((lo, hi));
    Ok(Counts { level, cells, tight, outside, moved })
}

impl Counts {
    /// Adds the counts of other inputs at the same level: cell by cell, the
    /// tight bounds' union, and the larger of the moves.
    pub fn add(&mut self, other: &Counts) {
        assert_eq!(self.level, other.level, "counts of one grid level");
        for (c, v) in self.cells.iter_mut().zip(&other.cells) {
            *c += v;
        }
        self.tight = match (self.tight, other.tight) {
            (Some((alo, ahi)), Some((blo, bhi))) => {
                Some((std::array::from_fn(|a| alo[a].min(blo[a])), std::array::from_fn(|a| ahi[a].max(bhi[a]))))
            }
            (a, b) => a.or(b),
        };
        self.outside |= other.outside;
        self.moved = self.moved.max(other.moved);
    }
}

/// One chunk: an octree node indexed on its own.
#[derive(Debug, Clone)]
pub struct Chunk {
    pub key: NodeKey,
    pub points: u64,
}

/// Chunks and the grid-cell → chunk lookup.
pub struct ChunkPlan {
    pub chunks: Vec<Chunk>,
    /// For each grid cell (Morton order), its chunk.
    pub cell_chunk: Vec<u32>,
    pub level: u8,
}

impl ChunkPlan {
    /// The lookup of `chunks` (disjoint nodes at or above count level `level`), as a plan file lists them.
    pub fn from_chunks(level: u8, chunks: Vec<Chunk>) -> ChunkPlan {
        let mut cell_chunk = vec![u32::MAX; 1usize << (3 * u32::from(level))];
        for (id, c) in chunks.iter().enumerate() {
            let span = 3 * u32::from(level - c.key.level.min(level));
            let m = c.key.morton();
            cell_chunk[(m << span) as usize..((m + 1) << span) as usize].fill(id as u32);
        }
        ChunkPlan { chunks, cell_chunk, level }
    }
}

/// Merges grid cells bottom-up into the shallowest nodes with at most `max_points`.
pub fn plan_chunks(counts: &Counts, max_points: u64) -> ChunkPlan {
    let g = counts.level;
    // pyramid[l][m]: points in the node with Morton index m at level l.
    let mut pyramid: Vec<Vec<u64>> = vec![counts.cells.clone()];
    for _ in 0..g {
        let finer = pyramid.last().unwrap();
        pyramid.push(finer.chunks_exact(8).map(|c| c.iter().sum()).collect());
    }
    pyramid.reverse();
    let mut plan = ChunkPlan { chunks: Vec::new(), cell_chunk: vec![u32::MAX; counts.cells.len()], level: g };
    let mut stack = vec![(0u8, 0u64)];
    while let Some((level, m)) = stack.pop() {
        let n = pyramid[usize::from(level)][m as usize];
        if n == 0 {
            continue;
        }
        if n <= max_points || level == g {
            let id = plan.chunks.len() as u32;
            let span = 3 * u32::from(g - level);
            plan.cell_chunk[(m << span) as usize..((m + 1) << span) as usize].fill(id);
            let (x, y, z) = demorton3(m);
            plan.chunks.push(Chunk { key: NodeKey { level, x, y, z }, points: n });
        } else {
            for d in (0..8).rev() {
                stack.push((level + 1, m << 3 | d));
            }
        }
    }
    plan
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::grid::morton3;

    #[test]
    fn morton_round_trip() {
        for (x, y, z) in [(0, 0, 0), (1, 2, 3), (127, 5, 99), (0x1f_ffff, 0, 0x1f_ffff)] {
            assert_eq!(demorton3(morton3(x, y, z)), (x, y, z));
        }
    }

    #[test]
    fn chunks_cover_every_counted_cell_once() {
        let level = 3;
        let mut cells = vec![0u64; 1 << (3 * level)];
        for (i, c) in cells.iter_mut().enumerate() {
            *c = (i as u64 * 7919) % 13;
        }
        cells[5] = 1000; // one cell over the limit stays a chunk of its own
        let counts = Counts { level, cells: cells.clone(), tight: None, outside: false, moved: 0.0 };
        let plan = plan_chunks(&counts, 100);
        let total: u64 = plan.chunks.iter().map(|c| c.points).sum();
        assert_eq!(total, cells.iter().sum::<u64>());
        for (i, &c) in cells.iter().enumerate() {
            if c > 0 {
                assert_ne!(plan.cell_chunk[i], u32::MAX);
            }
        }
        assert!(plan.chunks.iter().all(|c| c.points <= 100 || c.key.level == level));
        let again = ChunkPlan::from_chunks(level, plan.chunks.clone());
        assert_eq!(again.cell_chunk, plan.cell_chunk, "a plan file's chunks give the same lookup");
    }
}
