//! Indexing: building an octree over points in memory and sampling its inner nodes.
//!
//! The records of a chunk are sorted once, physically, by (Morton code,
//! record bytes); every node is then a contiguous range of that order, found
//! by binary search, and everything downstream reads memory in order. Nodes
//! split while they hold more than `max_leaf_points`, unless they reached the
//! deepest level or all their points coincide (the guard against endless
//! splitting on duplicates). Sampling then runs bottom up: an inner node takes
//! its points from its children's remaining points (additive LOD: each point
//! ends up in exactly one node, the shallowest where it survives sampling). A
//! child is final once its parent has sampled, so that is when it is encoded
//! and handed to the writer.
//!
//! The same routine builds the levels above the chunks: there the chunk roots
//! are the leaves, holding what their own subtrees left them. The order
//! depends only on the points themselves (ties in the Morton code are broken
//! by the whole record, so even the input order cannot matter) and the split
//! rule only on a node's own points; so the dataset does not depend on how the
//! input was cut into chunks, on `--memory-limit`, or on the thread count.

use super::sampler::{Candidate, Sampler};
use super::sort::sort_set;
pub use super::sort::Workspace;
use super::writer::EncodedNode;
use super::ConvertError;
use crate::dataset::{FieldLayout, Grid, NodeKey};

/// Points held in memory: records of the output schema whose XYZ slot holds
/// cube-relative lattice coordinates (u32).
#[derive(Debug, Default, Clone)]
pub struct PointSet {
    pub record_len: usize,
    pub records: Vec<u8>,
}

impl PointSet {
    pub fn new(record_len: usize) -> PointSet {
        PointSet { record_len, records: Vec::new() }
    }

    pub fn from_records(records: Vec<u8>, record_len: usize) -> PointSet {
        debug_assert_eq!(records.len() % record_len, 0);
        PointSet { record_len, records }
    }

    pub fn len(&self) -> usize {
        self.records.len() / self.record_len
    }

    pub fn is_empty(&self) -> bool {
        self.records.is_empty()
    }

    #[inline]
    pub fn record(&self, i: usize) -> &[u8] {
        &self.records[i * self.record_len..(i + 1) * self.record_len]
    }

    #[inline]
    pub fn rel(&self, i: usize) -> [u32; 3] {
        let r = self.record(i);
        std::array::from_fn(|a| u32::from_le_bytes(r[a * 4..a * 4 + 4].try_into().unwrap()))
    }

    /// Appends the points `idx` of `other`.
    pub fn extend_from(&mut self, other: &PointSet, idx: &[u32]) {
        for &i in idx {
            self.records.extend_from_slice(other.record(i as usize));
        }
    }
}

/// How a node is treated by [`Indexer::run`].
pub enum Rule {
    /// Split into children and sample.
    Split,
    /// Keep all points; the node's children (if any) exist elsewhere with this mask.
    Leaf { child_mask: u8 },
}

/// What remains of a subtree's root after indexing: its points and child mask.
pub struct Residue {
    pub key: NodeKey,
    pub points: PointSet,
    pub child_mask: u8,
}

/// Indexes one point set. `emit` receives every finished node except the root.
pub struct Indexer<'a> {
    pub grid: &'a Grid,
    pub stored: &'a [FieldLayout],
    pub sampler: &'a mut Sampler,
    /// The worker's sort buffers, kept from chunk to chunk.
    pub work: &'a mut Workspace,
    pub emit: &'a mut dyn FnMut(EncodedNode) -> Result<(), ConvertError>,
}

/// Buffers reused from node to node (a node uses them only after its children are done).
#[derive(Default)]
struct Scratch {
    candidates: Vec<Candidate>,
    keep: Vec<bool>,
    rest: Vec<u32>,
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::default();
}

struct Sorted<'s> {
    set: &'s PointSet,
    /// Per point, in sorted order: its Morton code, and a slot of the node
    /// lists: once a node spanning `lo..hi` is processed, slots `lo..lo + k`
    /// list the `k` points it passes up, in ascending order. Every node's
    /// list is a subset of its own range, so the lists are compacted in
    /// place instead of held in a vector a node.
    keys: &'s mut [(u64, u32)],
}

/// Decides, per node, whether to split it.
pub type RuleFn<'r> = &'r dyn Fn(NodeKey, &PointSet, std::ops::Range<usize>) -> Rule;

impl Indexer<'_> {
    /// Builds the subtree of `root` over `set` (all of whose points lie in `root`),
    /// splitting as `rule` says, and returns the root's residue.
    pub fn run(&mut self, mut set: PointSet, root: NodeKey, rule: RuleFn) -> Result<Residue, ConvertError> {
        sort_set(&mut set, self.grid, self.work);
        let mut keys = std::mem::take(&mut self.work.keys);
        for (i, k) in keys.iter_mut().enumerate() {
            k.1 = i as u32;
        }
        let mut sorted = Sorted { set: &set, keys: &mut keys };
        let processed = self.process(&mut sorted, root, 0, set.len(), rule);
        let residue = processed.map(|(own, child_mask)| {
            let mut points = PointSet::new(set.record_len);
            let own: Vec<u32> = keys[..own].iter().map(|k| k.1).collect();
            points.extend_from(&set, &own);
            Residue { key: root, points, child_mask }
        });
        self.work.keys = keys;
        residue
    }

    /// Processes the node spanning `lo..hi`; returns how many points it
    /// passes up (listed in `s.keys[lo..]`) and its child mask.
    fn process(
        &mut self,
        s: &mut Sorted,
        key: NodeKey,
        lo: usize,
        hi: usize,
        rule: RuleFn,
    ) -> Result<(usize, u8), ConvertError> {
        if let Rule::Leaf { child_mask } = rule(key, s.set, lo..hi) {
            return Ok((hi - lo, child_mask));
        }
        let shift = 3 * u32::from(self.grid.max_level - key.level - 1);
        // Per child: digit, first slot, points passed up, child mask.
        let mut children = [(0u8, 0usize, 0usize, 0u8); 8];
        let mut n_children = 0;
        let mut start = lo;
        while start < hi {
            let digit = (s.keys[start].0 >> shift & 7) as u8;
            let end = start + s.keys[start..hi].partition_point(|k| (k.0 >> shift & 7) as u8 <= digit);
            let (own, mask) = self.process(s, key.child(digit), start, end, rule)?;
            children[n_children] = (digit, start, own, mask);
            n_children += 1;
            start = end;
        }
        let children = &children[..n_children];

        let base = self.grid.node_min_rel3(key);
        let scale = self.grid.scale;
        let hashed = self.sampler.needs_hash();
        let mut scratch = SCRATCH.take();
        let Scratch { candidates, keep, rest } = &mut scratch;
        candidates.clear();
        for &(_, first, own, _) in children {
            candidates.extend(s.keys[first..first + own].iter().map(|&(_, i)| {
                let rel = s.set.rel(i as usize);
                Candidate {
                    pos: std::array::from_fn(|a| (u64::from(rel[a]) - base[a]) as f64 * scale[a]),
                    hash: if hashed { super::sampler::hash_bytes(s.set.record(i as usize)) } else { 0 },
                }
            }));
        }
        self.sampler.select(self.grid, key, candidates, keep);

        // The kept points move to the front of this node's range (a write
        // slot never passes the slot being read: each child's range starts
        // at or after all the points kept before it); the rest is the child's.
        let mut kept = lo;
        let mut mask = 0u8;
        let mut k = 0;
        for &(digit, first, own, child_mask) in children {
            rest.clear();
            for j in first..first + own {
                let i = s.keys[j].1;
                if keep[k] {
                    s.keys[kept].1 = i;
                    kept += 1;
                } else {
                    rest.push(i);
                }
                k += 1;
            }
            if !rest.is_empty() || child_mask != 0 {
                mask |= 1 << digit;
                (self.emit)(encode(self.grid, self.stored, key.child(digit), child_mask, s.set, rest))?;
            }
        }
        SCRATCH.set(scratch);
        Ok((kept - lo, mask))
    }
}

/// Encodes a node's points into one block per stored attribute (the
/// sender compresses and checksums them, still on the indexing thread).
pub fn encode(
    grid: &Grid,
    stored: &[FieldLayout],
    key: NodeKey,
    child_mask: u8,
    set: &PointSet,
    idx: &[u32],
) -> EncodedNode {
    let base = grid.node_min_rel3(key);
    let blocks: Vec<Vec<u8>> = stored
        .iter()
        .map(|f| {
            let mut block = Vec::with_capacity(idx.len() * f.size);
            if f.offset == 0 {
                for &i in idx {
                    let rel = set.rel(i as usize);
                    for a in 0..3 {
                        block.extend_from_slice(&((u64::from(rel[a]) - base[a]) as u32).to_le_bytes());
                    }
                }
            } else {
                gather(&mut block, set, idx, f.offset, f.size);
            }
            block
        })
        .collect();
    EncodedNode { key, child_mask, points: idx.len() as u32, blocks, checksums: Vec::new() }
}

/// Appends bytes `offset..offset + size` of each record `idx` of `set` to `block`.
fn gather(block: &mut Vec<u8>, set: &PointSet, idx: &[u32], offset: usize, size: usize) {
    // Attributes are 1 to 8 bytes but for extra bytes: a copy of a size known
    // at compile time is a move, where one of a run-time size is a memcpy call.
    fn fixed<const N: usize>(block: &mut Vec<u8>, set: &PointSet, idx: &[u32], offset: usize) {
        let len = set.record_len;
        let start = block.len();
        block.resize(start + idx.len() * N, 0);
        for (out, &i) in block[start..].chunks_exact_mut(N).zip(idx) {
            let at = i as usize * len + offset;
            out.copy_from_slice(&set.records[at..at + N]);
        }
    }
    match size {
        1 => fixed::<1>(block, set, idx, offset),
        2 => fixed::<2>(block, set, idx, offset),
        4 => fixed::<4>(block, set, idx, offset),
        6 => fixed::<6>(block, set, idx, offset),
        8 => fixed::<8>(block, set, idx, offset),
        _ => {
            for &i in idx {
                block.extend_from_slice(&set.record(i as usize)[offset..offset + size]);
            }
        }
    }
}

/// The split rule inside a chunk: split while over the leaf size, above the
/// deepest level, and not made of one repeated position.
pub fn chunk_rule(grid: &Grid, max_leaf: usize) -> impl Fn(NodeKey, &PointSet, std::ops::Range<usize>) -> Rule + '_ {
    move |key, set, range| {
        let leaf = range.len() <= max_leaf || key.level >= grid.max_level || {
            let first = set.rel(range.start);
            range.clone().all(|i| set.rel(i) == first)
        };
        if leaf {
            Rule::Leaf { child_mask: 0 }
        } else {
            Rule::Split
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::convert::Sampling;
    use crate::dataset::AttributeKind;
    use crate::splitmix::SplitMix64;
    use std::collections::HashMap;

    /// Records of 14 bytes: cube-relative XYZ (u32) and a 2-byte attribute.
    const RECORD: usize = 14;

    fn record(rel: [u32; 3], tag: u16) -> Vec<u8> {
        let mut r: Vec<u8> = rel.iter().flat_map(|v| v.to_le_bytes()).collect();
        r.extend_from_slice(&tag.to_le_bytes());
        r
    }

    fn set_of(records: &[Vec<u8>]) -> PointSet {
        PointSet::from_records(records.concat(), RECORD)
    }

    /// A 1024-step cube (10 levels) of 1 cm steps.
    fn grid() -> Grid {
        Grid::new([0.01; 3], [0.0; 3], [0; 3], [1023; 3])
    }

    fn stored() -> Vec<FieldLayout> {
        vec![
            FieldLayout { kind: AttributeKind::Position, offset: 0, size: 12 },
            FieldLayout { kind: AttributeKind::Intensity, offset: 12, size: 2 },
        ]
    }

    #[test]
    fn sort_orders_by_morton_code_and_breaks_ties_by_record_bytes() {
        let g = grid();
        // Three points share a cell at the deepest level (and so a Morton code), two coincide.
        let records = vec![
            record([900, 5, 5], 1),
            record([3, 3, 3], 9),
            record([3, 3, 3], 2),
            record([0, 0, 0], 7),
            record([3, 3, 3], 5),
            record([512, 512, 512], 0),
        ];
        let mut a = set_of(&records);
        let mut reversed = records.clone();
        reversed.reverse();
        let mut b = set_of(&reversed);
        let mut work = Workspace::default();
        sort_set(&mut a, &g, &mut work);
        let codes: Vec<u64> = work.keys.iter().map(|k| k.0).collect();
        sort_set(&mut b, &g, &mut work);
        assert_eq!(a.records, b.records, "the order does not depend on the input order");
        assert!(codes.windows(2).all(|w| w[0] <= w[1]), "{codes:?}");
        assert_eq!(codes, (0..a.len()).map(|i| g.morton(a.rel(i))).collect::<Vec<_>>());
        let tags: Vec<u16> = (0..a.len()).map(|i| u16::from_le_bytes([a.record(i)[12], a.record(i)[13]])).collect();
        // (512, 512, 512) sets the top bit on every axis, (900, 5, 5) on x alone: it comes last.
        assert_eq!(tags, [7, 2, 5, 9, 1, 0], "ties in order of their bytes");
    }

    #[test]
    fn chunk_rule_splits_only_big_nodes_above_the_deepest_level_with_two_positions() {
        let g = grid();
        let rule = chunk_rule(&g, 3);
        let spread = set_of(&(0..4).map(|i| record([i, i, i], 0)).collect::<Vec<_>>());
        let same = set_of(&(0..4).map(|i| record([7, 7, 7], i)).collect::<Vec<_>>());
        let is_split = |key: NodeKey, set: &PointSet, range| matches!(rule(key, set, range), Rule::Split);
        assert!(is_split(NodeKey::ROOT, &spread, 0..4), "4 points over a leaf of 3");
        assert!(!is_split(NodeKey::ROOT, &spread, 0..3), "3 points fit a leaf");
        assert!(!is_split(NodeKey::ROOT, &same, 0..4), "one repeated position never splits");
        let deepest = NodeKey { level: g.max_level, x: 0, y: 0, z: 0 };
        assert!(!is_split(deepest, &spread, 0..4), "the deepest level never splits");
        let above = NodeKey { level: g.max_level - 1, x: 0, y: 0, z: 0 };
        assert!(is_split(above, &spread, 0..4));
    }

    /// Additive LOD: every input point is stored exactly once, in a node whose cell holds it.
    #[test]
    fn every_point_lands_in_exactly_one_node_that_holds_it() {
        let g = grid();
        let mut rng = SplitMix64::new(7);
        let mut records: Vec<Vec<u8>> = (0..20_000u32)
            .map(|i| {
                // A dense cluster (deep nodes) in a sparse cloud, and some exact duplicates.
                let v = |rng: &mut SplitMix64| {
                    if i % 3 == 0 {
                        100 + (rng.next_u64() % 40) as u32
                    } else {
                        (rng.next_u64() % 1024) as u32
                    }
                };
                record([v(&mut rng), v(&mut rng), v(&mut rng)], (i % 500) as u16)
            })
            .collect();
        records.extend(std::iter::repeat_n(record([5, 6, 7], 1), 300));
        let mut nodes: Vec<EncodedNode> = Vec::new();
        let mut emit = |n| {
            nodes.push(n);
            Ok(())
        };
        let mut sampler = Sampler::new(Sampling::Poisson);
        let stored = stored();
        let rule = chunk_rule(&g, 200);
        let mut work = Workspace::default();
        let mut indexer =
            Indexer { grid: &g, stored: &stored, sampler: &mut sampler, work: &mut work, emit: &mut emit };
        let residue = indexer.run(set_of(&records), NodeKey::ROOT, &rule).unwrap();
        let all: Vec<u32> = (0..residue.points.len() as u32).collect();
        nodes.push(encode(&g, &stored, residue.key, residue.child_mask, &residue.points, &all));

        let mut seen: HashMap<Vec<u8>, i64> = HashMap::new();
        for r in &records {
            *seen.entry(r.clone()).or_default() += 1;
        }
        let keys: std::collections::HashSet<NodeKey> = nodes.iter().map(|n| n.key).collect();
        assert_eq!(keys.len(), nodes.len(), "no node twice");
        assert!(nodes.iter().any(|n| n.key.level >= 4), "the cluster is split deep");
        for n in &nodes {
            let base = g.node_min_rel3(n.key);
            let cell = 1024u64 >> n.key.level;
            assert_eq!(n.blocks[0].len(), 12 * n.points as usize);
            assert_eq!(n.blocks[1].len(), 2 * n.points as usize);
            for p in 0..n.points as usize {
                let local: [u32; 3] = std::array::from_fn(|a| {
                    u32::from_le_bytes(n.blocks[0][12 * p + 4 * a..12 * p + 4 * a + 4].try_into().unwrap())
                });
                assert!(local.iter().all(|&l| u64::from(l) < cell), "{:?} outside {}", local, n.key);
                let rel = std::array::from_fn(|a| (base[a] + u64::from(local[a])) as u32);
                let tag = u16::from_le_bytes([n.blocks[1][2 * p], n.blocks[1][2 * p + 1]]);
                *seen.entry(record(rel, tag)).or_default() -= 1;
            }
            // A child bit names a node that exists.
            for d in (0..8).filter(|d| n.child_mask >> d & 1 == 1) {
                assert!(keys.contains(&n.key.child(d)), "{} has no child {d}", n.key);
            }
        }
        let off: Vec<_> = seen.iter().filter(|(_, &c)| c != 0).collect();
        assert!(off.is_empty(), "{} records stored a wrong number of times", off.len());
    }
}
