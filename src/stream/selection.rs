//! Which nodes a view needs: frustum culling, a priority queue by projected
//! size, a point budget and a minimum node size in pixels (as Potree does).
//!
//! Traversal starts at the root; the node with the largest projected size on
//! screen is expanded next, so when the budget runs out it is the small,
//! distant detail that is missing, never the near surfaces. A node is only
//! reached through its parent, so every selected node's ancestors are
//! selected too; with additive LOD that is what keeps the picture whole while
//! children are still loading.
//!
//! In a paged dataset a node's children may sit in a hierarchy page not
//! loaded yet; selection then names that page ([`select_with_pages`]), in
//! the order it reached it, and the caller loads it for a later frame.

use crate::camera::Camera;
use crate::dataset::{ClipBox, Grid, NodeKey, PointFilter};
use glam::DVec3;
use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap, HashSet};

/// The part of a dataset's hierarchy that selection reads.
pub struct Hierarchy {
    pub grid: Grid,
    /// Per node: point count and child mask.
    pub nodes: HashMap<NodeKey, (u32, u8)>,
    /// Root keys of hierarchy pages not loaded yet.
    pub unloaded_pages: HashSet<NodeKey>,
}

impl Hierarchy {
    /// The nodes and pages the dataset has loaded so far.
    pub fn from_dataset(ds: &crate::dataset::Dataset) -> Hierarchy {
        Hierarchy {
            grid: ds.metadata.grid,
            nodes: ds.loaded_nodes().iter().map(|n| (n.key, (n.points, n.child_mask))).collect(),
            unloaded_pages: ds.unloaded_pages().into_iter().collect(),
        }
    }

    /// Adds a page that arrived: its nodes, and its child pages as not loaded.
    pub fn add_page(&mut self, key: NodeKey, page: &crate::dataset::Page) {
        self.unloaded_pages.remove(&key);
        self.nodes.extend(page.nodes.iter().map(|n| (n.key, (n.points, n.child_mask))));
        self.unloaded_pages.extend(page.children.iter().map(|c| c.0));
    }

    /// Takes out what [`Dataset::unload_page`] took out of the dataset: the
    /// page is unloaded again, its nodes and child pages unknown.
    ///
    /// [`Dataset::unload_page`]: crate::dataset::Dataset::unload_page
    pub fn remove_page(&mut self, key: NodeKey, page: &crate::dataset::UnloadedPage) {
        for n in &page.nodes {
            self.nodes.remove(n);
        }
        for c in &page.children {
            self.unloaded_pages.remove(c);
        }
        self.unloaded_pages.insert(key);
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SelectionParams {
    /// Most points drawn per frame.
    pub point_budget: u64,
    /// Nodes whose bounding sphere projects smaller than this (pixels) are skipped.
    pub min_node_px: f64,
    pub width: u32,
    pub height: u32,
    /// Nodes the clip box leaves no point of are not selected (nor their subtrees).
    pub clip: Option<ClipBox>,
}

impl Default for SelectionParams {
    fn default() -> Self {
        SelectionParams { point_budget: 5_000_000, min_node_px: 40.0, width: 1280, height: 720, clip: None }
    }
}

/// One selected node, in the order selection reached it (highest priority first).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Selected {
    pub key: NodeKey,
    pub points: u32,
    /// Projected radius in pixels (∞ when the camera is inside the node's sphere).
    pub priority: f64,
}

struct Entry {
    priority: f64,
    key: NodeKey,
}
impl PartialEq for Entry {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Entry {
    fn cmp(&self, o: &Self) -> Ordering {
        self.priority.total_cmp(&o.priority).then_with(|| o.key.cmp(&self.key))
    }
}

/// Projected radius (pixels) of a node's bounding sphere.
pub fn projected_radius(grid: &Grid, key: NodeKey, cam: &Camera, height: u32) -> f64 {
    let (lo, hi) = grid.node_bounds(key);
    let (lo, hi) = (DVec3::from(lo), DVec3::from(hi));
    let center = (lo + hi) * 0.5;
    let radius = (hi - lo).length() * 0.5;
    let distance = (center - cam.eye).length();
    if distance <= radius {
        return f64::INFINITY;
    }
    let slope = (cam.fov_y * 0.5).tan();
    radius / (distance * slope) * f64::from(height) * 0.5
}

/// The nodes to draw for `cam`, highest priority first; their points sum to at
/// most the budget. Traversal stops at the first node that does not fit.
pub fn select(h: &Hierarchy, cam: &Camera, p: &SelectionParams) -> Vec<Selected> {
    select_with_pages(h, cam, p).0
}

/// [`select`], and the unloaded hierarchy pages whose roots the traversal
/// would have considered (visible and large enough), in the order it reached them.
pub fn select_with_pages(h: &Hierarchy, cam: &Camera, p: &SelectionParams) -> (Vec<Selected>, Vec<NodeKey>) {
    let aspect = f64::from(p.width) / f64::from(p.height.max(1));
    let frustum = cam.frustum(aspect);
    let clip = PointFilter { clip: p.clip, ..PointFilter::default() };
    let visible = |key: NodeKey| {
        let (lo, hi) = h.grid.node_bounds(key);
        frustum.intersects_box(DVec3::from(lo), DVec3::from(hi)) && clip.node_may_pass(lo, hi, h.grid.scale)
    };
    let mut out = Vec::new();
    let mut pages = Vec::new();
    let mut heap = BinaryHeap::new();
    if h.nodes.contains_key(&NodeKey::ROOT) && visible(NodeKey::ROOT) {
        heap.push(Entry { priority: projected_radius(&h.grid, NodeKey::ROOT, cam, p.height), key: NodeKey::ROOT });
    }
    let mut points = 0u64;
    while let Some(Entry { priority, key }) = heap.pop() {
        let (count, mask) = h.nodes[&key];
        if points + u64::from(count) > p.point_budget {
            break;
        }
        points += u64::from(count);
        out.push(Selected { key, points: count, priority });
        for d in 0..8u8 {
            if mask >> d & 1 == 0 {
                continue;
            }
            let child = key.child(d);
            let known = h.nodes.contains_key(&child);
            if !(known || h.unloaded_pages.contains(&child)) || !visible(child) {
                continue;
            }
            let r = projected_radius(&h.grid, child, cam, p.height);
            if r < p.min_node_px * 0.5 {
                continue;
            }
            if known {
                heap.push(Entry { priority: r, key: child });
            } else {
                pages.push(child);
            }
        }
    }
    (out, pages)
}
