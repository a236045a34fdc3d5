//! Choosing which points of a node's children move up into the node.
//!
//! Both samplers see a node's candidates (the points its children still hold,
//! in child order, each child in Morton order) and mark the ones the node
//! keeps. They share one dense grid of 128³ cells of edge `spacing`, reused
//! between nodes by stamping cells with a generation number instead of
//! clearing them (17 MiB per worker, allocated once, on huge pages where the
//! OS allows). A cell's stamp and payload sit in one u64, so a lookup touches
//! one cache line.
//!
//! - [`Sampling::Poisson`]: minimum-distance sampling. A candidate is kept when
//!   no kept point lies closer than the level's spacing; only the 27 cells
//!   around it can hold such a point. Kept points are chained per cell in a
//!   small array of their own, which stays in cache while the (much larger)
//!   candidate list streams past.
//! - [`Sampling::Random`]: one point per cell, the one with the smallest hash
//!   of its record: a random pick that neither thread timing nor input order
//!   can change.

use crate::dataset::{Grid, NodeKey};

/// Cells per axis of a node's sampling grid (the node edge over the spacing).
pub const CELLS: usize = 128;
/// The grid is padded by one cell on each side, so the 26 neighbours of any
/// cell exist and the poisson test needs no bounds checks.
const PADDED: usize = CELLS + 2;
const NONE: u32 = u32::MAX;

/// Offsets of a cell and its 26 neighbours in the padded row-major grid,
/// nearest first (the own cell, the 6 sharing a face, the 12 sharing an
/// edge, the 8 sharing a corner), so that the kept point that rejects a
/// candidate is most often found in the first few.
const NEIGHBOURS: [isize; 27] = {
    let mut out = [0isize; 27];
    let p = PADDED as isize;
    let mut i = 0;
    let mut axes_moved = 0;
    while axes_moved <= 3 {
        let mut d = 0;
        while d < 27 {
            let (x, y, z) = (d / 9 - 1, d / 3 % 3 - 1, d % 3 - 1);
            if (x != 0) as i32 + (y != 0) as i32 + (z != 0) as i32 == axes_moved {
                out[i] = (x * p + y) * p + z;
                i += 1;
            }
            d += 1;
        }
        axes_moved += 1;
    }
    out
};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sampling {
    /// Minimum-distance (poisson-disk) sampling: the quality default.
    Poisson,
    /// One random point per spacing-sized cell: faster, less even.
    Random,
}

impl Sampling {
    pub fn name(self) -> &'static str {
        match self {
            Sampling::Poisson => "poisson",
            Sampling::Random => "random",
        }
    }
}

/// What a sampler needs to know about one candidate point.
pub struct Candidate {
    /// Position relative to the node's minimum corner, world units.
    pub pos: [f64; 3],
    /// Hash of the point's record (random sampling only; 0 otherwise).
    pub hash: u64,
}

/// A kept point in the poisson chain of its cell.
struct Kept {
    pos: [f64; 3],
    next: u32,
}

/// The cell array: per cell, generation (high 32 bits) and payload (low 32
/// bits: first kept point for poisson, best candidate for random). An
/// anonymous mapping, so that on Linux it can ask for huge pages: 16 MiB of
/// randomly probed cells would otherwise miss the TLB on most lookups.
struct Cells(memmap2::MmapMut);

impl Cells {
    fn new(n: usize) -> Cells {
        let map = memmap2::MmapMut::map_anon(n * 8).expect("16 MiB of anonymous memory for the sampling grid");
        #[cfg(target_os = "linux")]
        let _ = map.advise(memmap2::Advice::HugePage);
        Cells(map)
    }

    fn get_mut(&mut self) -> &mut [u64] {
        bytemuck::cast_slice_mut(&mut self.0)
    }
}

/// Per-worker sampling state.
pub struct Sampler {
    sampling: Sampling,
    cells: Cells,
    generation: u32,
    kept: Vec<Kept>,
    best_hash: Vec<u64>,
    touched: Vec<u32>,
}

impl Sampler {
    pub fn new(sampling: Sampling) -> Sampler {
        let n = PADDED * PADDED * PADDED;
        let best_hash = if sampling == Sampling::Random { vec![0; n] } else { Vec::new() };
        Sampler { sampling, cells: Cells::new(n), generation: 0, kept: Vec::new(), best_hash, touched: Vec::new() }
    }

    /// Memory one sampler holds.
    pub fn bytes(sampling: Sampling) -> u64 {
        let cells = (PADDED * PADDED * PADDED) as u64 * 8;
        if sampling == Sampling::Random {
            2 * cells
        } else {
            cells
        }
    }

    /// Whether candidates need [`Candidate::hash`].
    pub fn needs_hash(&self) -> bool {
        self.sampling == Sampling::Random
    }

    fn next_generation(&mut self) {
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.cells.get_mut().fill(0);
            self.generation = 1;
        }
    }

    /// Marks in `keep` which `candidates` the node `key` keeps.
    pub fn select(&mut self, grid: &Grid, key: NodeKey, candidates: &[Candidate], keep: &mut Vec<bool>) {
        keep.clear();
        keep.resize(candidates.len(), false);
        self.next_generation();
        let spacing = grid.spacing(key.level);
        let inv = 1.0 / spacing;
        let cell_of =
            |p: &[f64; 3]| -> [usize; 3] { p.map(|v| ((v * inv) as isize).clamp(0, CELLS as isize - 1) as usize) };
        let generation = self.generation;
        let cells = self.cells.get_mut();
        let payload = |cells: &[u64], f: usize| -> Option<u32> {
            let c = cells[f];
            ((c >> 32) as u32 == generation).then_some(c as u32)
        };
        let stamped = |v: u32| u64::from(generation) << 32 | u64::from(v);
        match self.sampling {
            Sampling::Poisson => {
                let min_d2 = spacing * spacing;
                let kept = &mut self.kept;
                kept.clear();
                'candidates: for (i, cand) in candidates.iter().enumerate() {
                    let p = &cand.pos;
                    let own = flat(cell_of(p));
                    // (Skipping the neighbours whose nearest face lies beyond the spacing
                    // checks fewer cells but cost more than it saved: the cells are in cache.)
                    for &o in &NEIGHBOURS {
                        let c = cells[own.wrapping_add_signed(o)];
                        if (c >> 32) as u32 != generation {
                            continue;
                        }
                        let mut j = c as u32;
                        while j != NONE {
                            let k = &kept[j as usize];
                            let d2 = (p[0] - k.pos[0]).powi(2) + (p[1] - k.pos[1]).powi(2) + (p[2] - k.pos[2]).powi(2);
                            if d2 < min_d2 {
                                continue 'candidates;
                            }
                            j = k.next;
                        }
                    }
                    keep[i] = true;
                    let next = payload(cells, own).unwrap_or(NONE);
                    kept.push(Kept { pos: *p, next });
                    cells[own] = stamped(kept.len() as u32 - 1);
                }
            }
            Sampling::Random => {
                self.touched.clear();
                for (i, cand) in candidates.iter().enumerate() {
                    let f = flat(cell_of(&cand.pos));
                    match payload(cells, f) {
                        None => {
                            cells[f] = stamped(i as u32);
                            self.best_hash[f] = cand.hash;
                            self.touched.push(f as u32);
                        }
                        Some(_) if cand.hash < self.best_hash[f] => {
                            cells[f] = stamped(i as u32);
                            self.best_hash[f] = cand.hash;
                        }
                        Some(_) => {}
                    }
                }
                for &f in &self.touched {
                    keep[cells[f as usize] as u32 as usize] = true;
                }
            }
        }
    }
}

/// Index of cell `c` (0..128 per axis) in the padded row-major grid. Neighbours
/// in x lie 130² cells apart: the grid sits on huge pages, so that costs no TLB misses.
#[inline]
fn flat(c: [usize; 3]) -> usize {
    ((c[0] + 1) * PADDED + c[1] + 1) * PADDED + c[2] + 1
}

/// One SplitMix64 step: a cheap, well-mixed hash of a u64.
pub use crate::splitmix::hash64;

/// Hash of a point record, 8 bytes at a time.
pub fn hash_bytes(bytes: &[u8]) -> u64 {
    let mut h = bytes.len() as u64;
    for chunk in bytes.chunks(8) {
        let mut w = [0u8; 8];
        w[..chunk.len()].copy_from_slice(chunk);
        h = hash64(h ^ u64::from_le_bytes(w));
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> Grid {
        Grid::new([0.001; 3], [0.0; 3], [0; 3], [127_999; 3])
    }

    #[test]
    fn poisson_keeps_the_minimum_distance() {
        let g = grid();
        let spacing = g.spacing(0);
        let mut s = Sampler::new(Sampling::Poisson);
        let cands: Vec<Candidate> = (0..20_000u64)
            .map(|i| {
                let h = hash64(i);
                let f = |k: u32| ((h >> k) & 0xffff) as f64 / 65535.0 * g.size;
                Candidate { pos: [f(0), f(16), f(32)], hash: 0 }
            })
            .collect();
        let mut keep = Vec::new();
        s.select(&g, NodeKey::ROOT, &cands, &mut keep);
        let kept: Vec<&Candidate> = cands.iter().zip(&keep).filter(|(_, k)| **k).map(|(c, _)| c).collect();
        assert!(kept.len() > 100);
        for (i, a) in kept.iter().enumerate() {
            for b in &kept[i + 1..] {
                let d = (0..3).map(|k| (a.pos[k] - b.pos[k]).powi(2)).sum::<f64>().sqrt();
                assert!(d >= spacing, "{d} < {spacing}");
            }
        }
        // A second node reuses the grid without seeing the first node's points.
        let mut again = Vec::new();
        s.select(&g, NodeKey::ROOT, &cands, &mut again);
        assert_eq!(keep, again);
    }

    /// The grid (and the cells it skips) changes nothing: the same points as
    /// the greedy pass over every kept point, also where points sit on cell
    /// faces and past the last cell's.
    #[test]
    fn poisson_keeps_what_a_greedy_pass_over_all_kept_points_keeps() {
        let g = grid();
        let spacing = g.spacing(0);
        let cands: Vec<Candidate> = (0..6000u64)
            .map(|i| {
                let h = hash64(i);
                // On the lattice of half spacings (faces), or anywhere; some past the cube's end.
                let f = |k: u32| match h >> 60 {
                    0..=5 => ((h >> k) & 0xff) as f64 * spacing / 2.0,
                    _ => ((h >> k) & 0xffff) as f64 / 65535.0 * g.size * 1.001,
                };
                Candidate { pos: [f(0), f(16), f(32)], hash: 0 }
            })
            .collect();
        let mut keep = Vec::new();
        Sampler::new(Sampling::Poisson).select(&g, NodeKey::ROOT, &cands, &mut keep);
        let mut kept: Vec<[f64; 3]> = Vec::new();
        let want: Vec<bool> = cands
            .iter()
            .map(|c| {
                let p = c.pos;
                let near = kept
                    .iter()
                    .any(|k| (p[0] - k[0]).powi(2) + (p[1] - k[1]).powi(2) + (p[2] - k[2]).powi(2) < spacing * spacing);
                if !near {
                    kept.push(p);
                }
                !near
            })
            .collect();
        assert_eq!(keep, want);
    }

    #[test]
    fn random_keeps_one_point_per_cell_deterministically() {
        let g = grid();
        let cands: Vec<Candidate> =
            (0..1000u64).map(|i| Candidate { pos: [(i % 10) as f64 * 0.3, 0.0, 0.0], hash: hash64(i) }).collect();
        let mut a = Vec::new();
        let mut b = Vec::new();
        Sampler::new(Sampling::Random).select(&g, NodeKey::ROOT, &cands, &mut a);
        Sampler::new(Sampling::Random).select(&g, NodeKey::ROOT, &cands, &mut b);
        assert_eq!(a, b);
        // 10 distinct x positions 0.3 m apart, spacing 1 m: cells 0, 1, 2.
        assert_eq!(a.iter().filter(|k| **k).count(), 3);
    }
}
