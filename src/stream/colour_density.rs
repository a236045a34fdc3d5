//! Point density (full-resolution points per square world unit, m² in a
//! metric CRS) estimated from the hierarchy's point counts, not from the
//! points a node holds: an LOD node holds a sparse, evened-out sample, so
//! counting neighbours among its own points would measure the sampling, not
//! the scan.
//!
//! The estimator, for a point of any node: descend from that node through
//! the children whose octant holds the point to the deepest node `D` that
//! exists there (level `L`, edge `e`). Its column is every level-`L` cell
//! with `D`'s x and y, at any height. The points whose place lies in that
//! column are
//!
//! - exactly, every point of the level-`L` nodes of the column and of their
//!   subtrees (their counts are in the hierarchy), plus
//! - the points of the coarser nodes above the column, shared among the
//!   level-`L` columns under each in proportion to the points those hold
//!   (where the scan is, not the cube's empty corners, gets them).
//!
//! The density is that count over `e²`. It is exact for a scan uniform at
//! the scale of `D`'s footprint; elsewhere it is the footprint's average
//! (`e` is the local resolution of the estimate: a leaf's edge, a few metres
//! in an airborne scan), and the proportional share errs by at most the
//! coarse levels' share of the column's points (spacing-limited sampling
//! puts relatively more of a sparse area's points in coarse nodes, so sparse
//! areas read a little low and dense ones a little high). Cells the scan only
//! partly covers (its borders) read low by the uncovered fraction. The test
//! (`density_of_a_uniform_grid_is_its_points_per_m2`) states the error on a
//! uniform grid: 16 points per m² read as 15.76 to 16.20 (median 16.01).
//!
//! The index needs the whole hierarchy: a paged dataset is opened once more
//! read whole (its `hierarchy.bin`, ~60 bytes a node), when density is first
//! asked for, and kept for the session; where that fails, the index is built
//! over the pages loaded by then, and points under a page not loaded read low.

use crate::dataset::{Dataset, Grid, Node, NodeKey};
use crate::stream::colour::ColorRange;
use glam::DVec3;
use std::collections::HashMap;

/// The density estimate of every node as the deepest at a point's place, and the child masks to descend by.
#[derive(Debug, Clone, PartialEq)]
pub struct DensityIndex {
    /// (child mask, density where the node is the deepest holding a point).
    nodes: HashMap<NodeKey, (u8, f64)>,
    /// The 1st to 99th percentile of the density over every point (weighted by points).
    pub range: ColorRange,
}

impl DensityIndex {
    /// The index of the whole hierarchy of `ds` (see the module doc for a paged one).
    pub fn for_dataset(ds: &Dataset) -> DensityIndex {
        let loaded = ds.loaded_nodes();
        if ds.unloaded_pages().is_empty() {
            return DensityIndex::build(&loaded, &ds.metadata.grid);
        }
        let whole = crate::dataset::Dataset::open_with(&ds.path, &crate::remote::RemoteOptions::default());
        match whole {
            Ok(w) => DensityIndex::build(&w.nodes, &w.metadata.grid),
            Err(_) => DensityIndex::build(&loaded, &ds.metadata.grid),
        }
    }

    /// The index of `nodes` (a whole hierarchy, or what of it is known).
    pub fn build(nodes: &[Node], grid: &Grid) -> DensityIndex {
        let mut subtree: HashMap<NodeKey, u64> = nodes.iter().map(|n| (n.key, u64::from(n.points))).collect();
        let mut order: Vec<NodeKey> = subtree.keys().copied().collect();
        order.sort_unstable_by_key(|k| std::cmp::Reverse(k.level));
        for k in &order {
            if let Some(p) = k.parent().filter(|p| subtree.contains_key(p)) {
                let s = subtree[k];
                *subtree.get_mut(&p).expect("checked") += s;
            }
        }
        // Per (level, x, y): the subtrees of the column's nodes, and the column's own points.
        let mut column: HashMap<(u8, u32, u32), (u64, u64)> = HashMap::new();
        for n in nodes {
            let c = column.entry((n.key.level, n.key.x, n.key.y)).or_default();
            c.0 += subtree[&n.key];
            c.1 += u64::from(n.points);
        }
        // Per coarser column (level l, x, y) and finer level L: the points of the level-L columns under it.
        let mut under: HashMap<(u8, u32, u32, u8), u64> = HashMap::new();
        for (&(level, x, y), &(sub, _)) in &column {
            for up in 1..=level {
                *under.entry((level - up, x >> up, y >> up, level)).or_default() += sub;
            }
        }
        let mut weighted: Vec<(f64, u64)> = Vec::with_capacity(nodes.len());
        let map = nodes
            .iter()
            .map(|n| {
                let k = n.key;
                let sub = column[&(k.level, k.x, k.y)].0 as f64;
                let mut count = sub;
                for up in 1..=k.level {
                    let at = (k.level - up, k.x >> up, k.y >> up);
                    let (Some(c), Some(&all)) = (column.get(&at), under.get(&(at.0, at.1, at.2, k.level))) else {
                        continue;
                    };
                    count += c.1 as f64 * sub / all.max(1) as f64;
                }
                let edge = grid.size / f64::from(1u32 << k.level);
                let density = count / (edge * edge);
                weighted.push((density, u64::from(n.points)));
                (k, (n.child_mask, density))
            })
            .collect();
        DensityIndex { nodes: map, range: percentile_range(&mut weighted) }
    }

    /// The density at world position `p` of a point of node `key`.
    pub fn at(&self, key: NodeKey, p: DVec3, grid: &Grid) -> f64 {
        let Some(&(mut mask, mut density)) = self.nodes.get(&key) else { return 0.0 };
        let mut k = key;
        while mask != 0 {
            let (min, max) = grid.node_bounds(k);
            let c = (DVec3::from(min) + DVec3::from(max)) * 0.5;
            let digit = (u8::from(p.x > c.x) << 2) | (u8::from(p.y > c.y) << 1) | u8::from(p.z > c.z);
            if mask >> digit & 1 == 0 {
                break;
            }
            k = k.child(digit);
            let Some(&(m, d)) = self.nodes.get(&k) else { break };
            (mask, density) = (m, d);
        }
        density
    }
}

/// The 1st and 99th percentiles of weighted values (a measured range where they coincide).
fn percentile_range(v: &mut [(f64, u64)]) -> ColorRange {
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    let total: u64 = v.iter().map(|x| x.1).sum();
    let at = |q: f64| {
        let want = (total as f64 * q) as u64;
        let mut acc = 0;
        v.iter().find(|x| {
            acc += x.1;
            acc > want
        })
    };
    match (at(0.01), at(0.99)) {
        (Some(lo), Some(hi)) => ColorRange::measured(lo.0, hi.0),
        _ => ColorRange::measured(0.0, 1.0),
    }
}
