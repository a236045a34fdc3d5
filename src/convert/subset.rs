//! Distributed conversion (`docs/distributed.md`): the files a plan, its
//! subset runs and their merge exchange, and the one rule they agree on,
//! which chunks a subset owns.
//!
//! One machine counts and writes a [`SubsetPlan`] (`pointao plan`); each of
//! `subsets` machines runs [`Subset`] `index` (a Kubernetes indexed Job's
//! `JOB_COMPLETION_INDEX`, a Slurm array's `SLURM_ARRAY_TASK_ID`, a Dask
//! task), reading the inputs whose bounds meet its chunks, keeping only the
//! points of its chunks, and writes a part ([`PartManifest`]); one machine
//! merges the parts: it concatenates their `octree.bin` files, samples the
//! levels above the page groups from the parts' residues, and writes the
//! hierarchy of all nodes. A single-machine conversion is the plan of one
//! subset, run and merged in one process ([`super::convert`]).
//!
//! The unit a subset owns is a **page group**: every chunk under one node at
//! level [`PAGE_LEVELS`] (a chunk at or above that level is a group of its
//! own). A node's points depend only on the points under it, so a group's
//! nodes below its root are final within the subset, and what the group
//! passes up (its root's residue) is all the merge needs of it.

use super::count::Chunk;
use crate::dataset::{Grid, NodeKey, PAGE_LEVELS};
use serde::{Deserialize, Serialize};

/// Subset `index` of `count`: which share of a conversion one machine runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Subset {
    pub index: u32,
    pub count: u32,
}

impl Subset {
    /// The whole conversion on one machine.
    pub const ALL: Subset = Subset { index: 0, count: 1 };
}

/// One chunk of the plan: an octree node whose subtree one machine indexes
/// alone, and the subset that owns it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PlannedChunk {
    pub key: NodeKey,
    pub points: u64,
    pub subset: u32,
}

/// `format` of a plan file.
pub const PLAN_FORMAT: &str = "pointao-plan";
/// `format` of a part's manifest.
pub const PART_FORMAT: &str = "pointao-part";
/// A part's manifest, beside its `octree.bin`, [`PART_NODES`] and [`PART_RESIDUES`].
pub const PART_MANIFEST: &str = "part.json";
/// A part's node records (the hierarchy's record layout with checksums, one
/// after the other), their block offsets relative to the part's `octree.bin`.
pub const PART_NODES: &str = "nodes.bin";
/// The records of the residues a part's page groups pass up, one after the other in manifest order.
pub const PART_RESIDUES: &str = "residues.bin";

/// The conversion settings a plan fixes for every subset and the merge.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanSettings {
    pub attributes: Option<Vec<crate::dataset::AttributeKind>>,
    /// [`super::Sampling::name`].
    pub sampling: String,
    pub memory_limit: u64,
    pub max_leaf_points: usize,
    pub max_chunk_points: u64,
    pub rescale: Option<[f64; 3]>,
    pub ignore_crs_mismatch: bool,
    pub compression: bool,
    pub paging: bool,
}

/// One input of a plan: what a subset checks before it reads it, so a file
/// changed since the plan is refused rather than merged wrong.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanInput {
    pub path: String,
    pub points: u64,
    pub bytes: u64,
    /// Header bounds in world units, `[min, max]`: a subset reads the inputs meeting its chunks.
    pub bounds: [[f64; 3]; 2],
}

/// What every subset run reads: written once, after the count pass.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SubsetPlan {
    /// [`PLAN_FORMAT`].
    pub format: String,
    pub version: u32,
    /// The octree cube and lattice every part shares, so their nodes fit together.
    pub grid: Grid,
    /// Tight lattice bounds of all points (the metadata's bounds).
    pub tight: Option<([i64; 3], [i64; 3])>,
    /// The count grid's level: a point's chunk is found from its cell at this level.
    pub count_level: u8,
    /// Whether every input's header bounds hold its points (else every subset reads every input).
    pub headers_hold: bool,
    /// The inputs, in the order every subset reads them.
    pub inputs: Vec<PlanInput>,
    pub settings: PlanSettings,
    pub subsets: u32,
    pub chunks: Vec<PlannedChunk>,
}

/// A residue a part's page group passes up: the group root's key, its child
/// mask and how many records of [`PART_RESIDUES`] it holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PartResidue {
    pub key: NodeKey,
    pub child_mask: u8,
    pub points: u64,
}

/// What one subset run leaves for the merge (`part.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartManifest {
    /// [`PART_FORMAT`].
    pub format: String,
    /// The hash of the plan file the part was built from ([`plan_hash`]).
    pub plan_hash: String,
    pub subset: Subset,
    /// Points stored in the part's nodes (those below its page groups' roots).
    pub points: u64,
    /// Records in [`PART_NODES`].
    pub nodes: u64,
    /// Bytes of the part's `octree.bin`: the merge shifts the part's block offsets by the parts before it.
    pub octree_bytes: u64,
    /// CRC-32 of [`PART_NODES`] and of [`PART_RESIDUES`].
    pub nodes_crc: u32,
    pub residues_crc: u32,
    /// Bytes of a residue record.
    pub record_len: usize,
    /// The page groups' residues, in [`PART_RESIDUES`] order.
    pub residues: Vec<PartResidue>,
    /// In object storage, the folder beside the manifest that holds the
    /// part's other files (the attempt that wrote them); `None`: they lie
    /// beside the manifest, as in a local part.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub files_at: Option<String>,
}

/// The hash a part carries of its plan file's bytes: 16 hex digits of a
/// 64-bit hash, enough to tell plans apart (it guards against mistakes, not
/// forgery).
pub fn plan_hash(bytes: &[u8]) -> String {
    format!("{:016x}", super::sampler::hash_bytes(bytes))
}

/// Per chunk of `planned`: whether `subset` owns it.
pub fn owned(planned: &[PlannedChunk], subset: Subset) -> Vec<bool> {
    planned.iter().map(|c| c.subset == subset.index).collect()
}

/// The page group a chunk belongs to: its ancestor at [`PAGE_LEVELS`], or itself above that level.
pub fn page_group(key: NodeKey) -> NodeKey {
    let mut k = key;
    while k.level > PAGE_LEVELS {
        k = k.parent().expect("a node below the root has a parent");
    }
    k
}

/// Assigns `chunks` to `count` subsets by page group: the groups in Morton
/// order (as the cube's space-filling curve visits them, so a subset's groups
/// lie together and it reads only the tiles there), cut into `count` runs of
/// about equal points. Each cut falls at the group boundary nearest its share
/// (`i × total / count`), so a subset's points differ from its share by at most
/// one group's. Every machine that computes it gets the same plan.
pub fn assign(chunks: &[Chunk], count: u32) -> Vec<PlannedChunk> {
    let count = count.max(1);
    let mut sizes = std::collections::BTreeMap::new();
    for c in chunks {
        *sizes.entry(page_group(c.key)).or_insert(0u64) += c.points;
    }
    // A group above level PAGE_LEVELS is ordered by its first cell at that level.
    let curve = |k: &NodeKey| k.morton() << (3 * u32::from(PAGE_LEVELS - k.level));
    let mut groups: Vec<(NodeKey, u64)> = sizes.into_iter().collect();
    groups.sort_by_key(|(k, _)| (curve(k), k.level));
    let total: u128 = groups.iter().map(|g| u128::from(g.1)).sum();
    let mut owner = std::collections::HashMap::new();
    let (mut before, mut subset) = (0u128, 0u32);
    for (g, points) in groups {
        // Move to the next subset while this group's start is nearer that subset's share than its end is.
        while subset + 1 < count {
            let cut = total * u128::from(subset + 1) / u128::from(count);
            let after = before + u128::from(points);
            if before >= cut || (after > cut && cut - before < after - cut) {
                subset += 1;
            } else {
                break;
            }
        }
        owner.insert(g, subset);
        before += u128::from(points);
    }
    chunks.iter().map(|c| PlannedChunk { key: c.key, points: c.points, subset: owner[&page_group(c.key)] }).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chunk(level: u8, x: u32, y: u32, z: u32, points: u64) -> Chunk {
        Chunk { key: NodeKey { level, x, y, z }, points }
    }

    #[test]
    fn chunks_under_one_page_root_share_a_subset() {
        // Two level-6 chunks under the same level-4 node, one under another, one shallow chunk.
        let chunks = [chunk(6, 0, 0, 0, 10), chunk(6, 3, 3, 3, 10), chunk(6, 4, 0, 0, 15), chunk(2, 3, 3, 3, 12)];
        let planned = assign(&chunks, 3);
        assert_eq!(planned[0].subset, planned[1].subset, "same level-4 ancestor (0, 0, 0)");
        assert_eq!(page_group(chunks[2].key), NodeKey { level: 4, x: 1, y: 0, z: 0 });
        assert_eq!(page_group(chunks[3].key), chunks[3].key);
        // Groups of 20, 15 and 12 points: one subset each.
        let mut subsets: Vec<u32> = [0, 2, 3].iter().map(|&i| planned[i].subset).collect();
        subsets.sort_unstable();
        assert_eq!(subsets, [0, 1, 2]);
    }

    #[test]
    fn the_assignment_cuts_the_curve_into_balanced_runs_and_is_deterministic() {
        let chunks: Vec<Chunk> = (0..40).map(|i| chunk(4, i, 0, 0, 1000 + 37 * u64::from(i % 7))).collect();
        let a = assign(&chunks, 4);
        assert_eq!(a, assign(&chunks, 4));
        let mut load = [0u64; 4];
        for c in &a {
            load[c.subset as usize] += c.points;
        }
        // Each subset within one group (at most 1222 points) of its share.
        let share = load.iter().sum::<u64>() / 4;
        assert!(load.iter().all(|&l| l.abs_diff(share) <= 1222), "{load:?}");
        // Runs along the curve: a subset's groups are consecutive.
        assert!(a.windows(2).all(|w| w[0].subset <= w[1].subset), "{a:?}");
        assert!(assign(&chunks, 1).iter().all(|c| c.subset == Subset::ALL.index));
    }
}
