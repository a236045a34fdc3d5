//! A streaming session: one dataset drawn frame after frame.
//!
//! Each frame reads as its steps:
//!
//! 1. **select** the nodes the camera needs (`stream::select`);
//! 2. **request** the missing ones from the loader threads, in priority order;
//! 3. **upload** what the loaders finished, up to a per-frame budget of points,
//!    so a fast flight never stalls on uploads; the selected nodes already
//!    resident are marked used first, so an upload never evicts what this
//!    frame draws (which would be loaded again: thrash);
//! 4. **draw** every selected node that is resident and whose parent is drawn
//!    (additive LOD: a missing child only means less detail, never a hole);
//! 5. **evict** least recently used nodes past the GPU byte budget, and
//!    hierarchy pages past their own host budget.
//!
//! [`Session::converge`] repeats frames with a still camera until nothing is
//! missing, which is what makes `pointao render` deterministic. A node the
//! loader cannot read (a damaged or truncated `octree.bin`) is remembered as
//! failed: it is not requested again, and every frame that selects it lists it
//! in [`FrameStats::failed_nodes`], so a converged frame ends instead of
//! waiting for it and `render` can refuse to write a partial image.
//!
//! A paged dataset ([`Dataset::open_paged`]) opens with its root hierarchy
//! page only. Selection names the unloaded pages it reaches; step 2 requests
//! them (first: they are small and unlock the detail below) through the same
//! loader threads, and step 3 adds each arriving page to the hierarchy, whose
//! nodes the next frame can select. Pages live in host memory, under their
//! own budget ([`SessionOptions::hierarchy_budget_bytes`], in bytes of
//! `hierarchy.bin`): past it, the least recently needed page that no selected
//! node or requested page lies under, with no loaded page below it and none
//! loading, is released, and loaded again when a view reaches it. A page that cannot be read is remembered as failed like a
//! node (named by its root, with the message naming `hierarchy.bin` and the
//! page) and its subtree is not drawn; the rest of the view is.

use crate::camera::Camera;
use crate::dataset::{Dataset, DatasetError, HierarchyLoaded, NodeKey, PointFilter};
use crate::remote::{RemoteOptions, RemoteTotals};
use crate::render::{DrawItem, FrameParams, GpuNode, PointVertex, RenderContext, RenderError, Renderer, NO_CHILD};
use crate::stream::loader::{Done, LoadKey};
use crate::stream::{
    select, select_with_pages, ColorMode, ColorScale, ColorSpec, DecodedNode, Hierarchy, Legend, Loader, NodeCache,
    SelectionParams,
};
use glam::DVec3;
use std::collections::{HashMap, HashSet};
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

/// Streaming settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SessionOptions {
    /// Most points drawn per frame.
    pub point_budget: u64,
    /// Nodes projecting smaller than this (pixels) are not drawn.
    pub min_node_px: f64,
    /// Colour mode, ramp and range.
    pub color: ColorSpec,
    /// GPU memory for resident nodes; 0: twice the point budget's worth.
    pub gpu_budget_bytes: u64,
    /// Host memory for the hierarchy pages a paged dataset loads, as bytes
    /// of `hierarchy.bin` (the root page is always kept, even past it).
    pub hierarchy_budget_bytes: u64,
    /// Most points uploaded per frame while streaming; a node larger than
    /// this still goes up, alone, so no node waits forever.
    pub upload_points_per_frame: u64,
    pub loader_threads: usize,
    /// Most node loads in flight.
    pub max_in_flight: usize,
    /// The points drawn: its clip box also leaves out whole nodes at selection;
    /// the renderer applies all of it per point ([`crate::render::filter::FrameFilter`]).
    pub filter: PointFilter,
    /// Load each point's class and returns even while no filter needs them,
    /// so that a viewer can filter by them without loading the nodes again.
    pub tags: bool,
}

impl Default for SessionOptions {
    fn default() -> Self {
        SessionOptions {
            point_budget: 5_000_000,
            min_node_px: 40.0,
            color: ColorMode::Rgb.into(),
            gpu_budget_bytes: 0,
            hierarchy_budget_bytes: DEFAULT_HIERARCHY_BUDGET,
            upload_points_per_frame: 500_000,
            loader_threads: 2,
            max_in_flight: 32,
            filter: PointFilter::default(),
            tags: false,
        }
    }
}

/// The one check of a view's settings, shared by `render`, the benches and
/// the viewer, so no command draws a black image from settings another refuses.
pub fn check_view(
    size: (u32, u32),
    fov_y_degrees: f64,
    point_size: f32,
    options: &SessionOptions,
) -> Result<(), String> {
    if size.0 == 0 || size.1 == 0 || size.0 > 16384 || size.1 > 16384 {
        return Err(format!("image size {}x{} must be within 1..=16384 on each side", size.0, size.1));
    }
    crate::camera::check_fov(fov_y_degrees)?;
    if !(point_size.is_finite() && point_size > 0.0) {
        return Err(format!("point size {point_size} must be a positive number"));
    }
    if options.point_budget == 0 {
        return Err("point budget must be at least 1".into());
    }
    if !(options.min_node_px.is_finite() && options.min_node_px >= 0.0) {
        return Err(format!("minimum node size {} px must be a number of at least 0", options.min_node_px));
    }
    Ok(())
}

/// [`SessionOptions::hierarchy_budget_bytes`] by default: 64 MiB of
/// `hierarchy.bin`, about 1.5 million nodes of a dataset with colour.
pub const DEFAULT_HIERARCHY_BUDGET: u64 = 64 << 20;

/// Loader threads for a dataset at a URL (at most the loads in flight):
/// requests in flight, not cores, are what bound its loading.
pub const REMOTE_LOADER_THREADS: usize = 8;

/// Points [`Session::framing_camera`] reads at least (where the dataset has
/// them) to frame the scan: a few coarse nodes, a few ms.
pub const FRAMING_SAMPLE_POINTS: usize = 50_000;

/// What one frame did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct FrameStats {
    pub frame: u64,
    /// Wall time of the whole frame, GPU work included, ms.
    pub frame_ms: f64,
    /// GPU time from timestamp queries, when the adapter has them.
    pub gpu_ms: Option<f64>,
    /// GPU time of the splat work alone (quad pass, or compute rasterizer and
    /// resolve), without the normal pass.
    pub splat_gpu_ms: Option<f64>,
    /// GPU time of the fill pass (0 with fill off); the frame's rest after
    /// splats and fill is the normal pass.
    pub fill_gpu_ms: Option<f64>,
    pub nodes_selected: usize,
    pub points_selected: u64,
    pub nodes_drawn: usize,
    pub points_drawn: u64,
    pub nodes_uploaded: usize,
    /// Points of the uploaded nodes: at most `upload_points_per_frame` while
    /// streaming, unless one node alone is larger.
    pub points_uploaded: u64,
    pub bytes_uploaded: u64,
    pub nodes_resident: usize,
    pub gpu_bytes: u64,
    pub loads_in_flight: usize,
    /// Hierarchy pages that arrived this frame (a later frame may select below them).
    pub pages_arrived: usize,
    /// Hierarchy pages released this frame to keep within their budget.
    pub pages_released: usize,
    /// The nodes uploaded this frame (for tests and tracing; not in reports).
    #[serde(skip)]
    pub uploaded: Vec<NodeKey>,
    /// How much of the hierarchy is in memory.
    #[serde(flatten)]
    pub hierarchy: HierarchyLoaded,
    /// What the network reads did so far (bytes fetched and from the cache,
    /// requests, retries, failures); absent for a local dataset.
    #[serde(flatten)]
    pub remote: Option<RemoteTotals>,
    /// Selected nodes that could not be loaded, and hierarchy pages the view
    /// reached that could not be read (named by their root node), with why.
    pub failed_nodes: Vec<FailedNode>,
    /// Every selected node was drawn and nothing is loading.
    pub complete: bool,
}

impl FrameStats {
    /// One line naming the first node that failed to load, its file and the
    /// problem (and how many more failed); `None` when none did.
    pub fn load_error(&self) -> Option<String> {
        let first = self.failed_nodes.first()?;
        Some(match self.failed_nodes.len() {
            1 => first.error.clone(),
            n => format!("{} (and {} more nodes could not be loaded)", first.error, n - 1),
        })
    }
}

/// A node the loader could not read.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FailedNode {
    pub key: NodeKey,
    /// One line naming the file and the problem.
    pub error: String,
}

struct Resident {
    gpu: GpuNode,
    origin: DVec3,
    spacing: f64,
    /// Points per class, for a node decoded for classification.
    class_counts: Option<Box<[u64; 256]>>,
}

pub struct Session {
    pub dataset: Arc<Dataset>,
    hierarchy: Hierarchy,
    loader: Loader,
    cache: NodeCache<LoadKey, Resident>,
    /// Loads that failed, with their message; never requested again.
    failed: HashMap<LoadKey, String>,
    /// Hierarchy pages that failed to load, by root key, with their message.
    failed_pages: HashMap<NodeKey, String>,
    /// Pages loaded since open: the last frame that needed each, and the child pages it names.
    pages_used: HashMap<NodeKey, (u64, Vec<NodeKey>)>,
    /// A decoded node past the last frame's upload budget: the next frame uploads it first.
    held: Option<DecodedNode>,
    pub options: SessionOptions,
    frame: u64,
    /// The dataset's colour ranges (shared with the loaders), for the legend.
    scale: ColorScale,
    /// Points per class over the nodes the last frame drew (classification views).
    drawn_classes: Box<[u64; 256]>,
}

impl Session {
    pub fn open(path: &Path, options: SessionOptions) -> Result<Session, DatasetError> {
        Session::open_with(path, options, &RemoteOptions::default())
    }

    /// [`Session::open`] of a local path or a URL, read remotely as `remote` says.
    pub fn open_with(path: &Path, options: SessionOptions, remote: &RemoteOptions) -> Result<Session, DatasetError> {
        Ok(Session::new(Arc::new(Dataset::open_paged_with(path, remote)?), options))
    }

    pub fn new(dataset: Arc<Dataset>, options: SessionOptions) -> Session {
        let scale = ColorScale::for_dataset(&dataset);
        // A remote dataset's loaders mostly wait on the network: more of them keep more requests in flight.
        let threads = if dataset.is_remote() {
            options.loader_threads.max(REMOTE_LOADER_THREADS).min(options.max_in_flight)
        } else {
            options.loader_threads
        };
        let tags = options.tags || !options.filter.needs().is_empty();
        let loader = Loader::new(dataset.clone(), scale.clone(), threads, options.max_in_flight, tags);
        let budget = if options.gpu_budget_bytes > 0 {
            options.gpu_budget_bytes
        } else {
            2 * options.point_budget * crate::render::GPU_BYTES_PER_POINT
        };
        let cache = NodeCache::new(budget);
        Session {
            hierarchy: Hierarchy::from_dataset(&dataset),
            dataset,
            loader,
            cache,
            failed: HashMap::new(),
            failed_pages: HashMap::new(),
            pages_used: HashMap::new(),
            held: None,
            options,
            frame: 0,
            scale,
            drawn_classes: Box::new([0; 256]),
        }
    }

    /// How much of the dataset's hierarchy is in memory.
    pub fn hierarchy_loaded(&self) -> HierarchyLoaded {
        self.dataset.hierarchy_loaded()
    }

    /// The colours in effect (modes whose attribute is not stored fall back to elevation).
    pub fn color(&self) -> ColorSpec {
        self.options.color.resolve(&self.dataset)
    }

    /// The legend of the colours in effect: the ramp and its range, or the
    /// classes of the points the last frame drew ("in view": the stored
    /// points of the drawn nodes, a view's LOD sample, not the dataset's
    /// count); `None` for RGB.
    pub fn legend(&self) -> Option<Legend> {
        self.scale.legend(&self.color(), &self.dataset, &self.drawn_classes, "points in view")
    }

    /// A camera whose frame the dataset fills ([`Camera::framing_points`]
    /// of the points of its first, coarsest nodes, at least
    /// [`FRAMING_SAMPLE_POINTS`] of them where there are; the bounding box's
    /// [`Camera::framing`] if none can be read).
    pub fn framing_camera(&self, fov_y_degrees: f64, aspect: f64) -> Camera {
        let mut sample: Vec<DVec3> = Vec::new();
        // Breadth-first: the coarse levels first, which span the whole scan.
        for node in &self.dataset.nodes {
            if sample.len() >= FRAMING_SAMPLE_POINTS {
                break;
            }
            if let Ok(points) = self.dataset.world_positions(node) {
                sample.extend(points.into_iter().map(DVec3::from));
            }
        }
        Camera::framing_points(&sample, fov_y_degrees, aspect).unwrap_or_else(|| {
            let b = self.dataset.metadata.bounds;
            let (lo, hi) = b.map(|b| (DVec3::from(b.min), DVec3::from(b.max))).unwrap_or((DVec3::ZERO, DVec3::ONE));
            Camera::framing(lo, hi, fov_y_degrees, aspect)
        })
    }

    /// Draws one frame. With `wait`, blocks until every selected node is loaded
    /// and uploads without a per-frame limit.
    pub fn frame(
        &mut self,
        ctx: &RenderContext,
        renderer: &mut Renderer,
        camera: &Camera,
        params: &FrameParams,
        wait: bool,
    ) -> Result<FrameStats, RenderError> {
        let started = Instant::now();
        self.frame += 1;
        let frame = self.frame;
        let color = self.color();
        let (width, height) = (renderer.width(), renderer.height());

        // 1. select
        let sel = self.selection_params(width, height);
        let (selected, pages) = select_with_pages(&self.hierarchy, camera, &sel);
        let wanted: HashSet<NodeKey> = selected.iter().map(|s| s.key).collect();

        // 2. request, most important first
        self.request(&selected, &pages, color);

        // 3. upload, after marking what this frame needs as used: the
        // resident selected nodes (no upload evicts them) and the loaded
        // pages they and the requested pages lie under
        for s in &selected {
            self.cache.touch(&(s.key, color), frame);
        }
        self.mark_pages(&selected, &pages, frame);
        let mut stats = FrameStats { frame, ..FrameStats::default() };
        while let Some(done) = self.next_loaded(wait) {
            let node = match done {
                Done::Node(Ok(node)) => node,
                Done::Node(Err(f)) => {
                    self.failed.insert(f.key, f.to_string());
                    continue;
                }
                Done::Page(p) => {
                    match p.page {
                        Ok(page) => {
                            self.hierarchy.add_page(p.key, &page);
                            self.pages_used.insert(p.key, (frame, page.children.iter().map(|c| c.0).collect()));
                            stats.pages_arrived += 1;
                        }
                        Err(e) => {
                            self.failed_pages.insert(p.key, e.to_string());
                        }
                    }
                    if wait {
                        self.request(&selected, &pages, color);
                    }
                    continue;
                }
            };
            if !wanted.contains(&node.key) || node.spec != color {
                continue; // the view moved on; it will be requested again if needed
            }
            let points = node.positions.len() as u64;
            if !wait
                && stats.nodes_uploaded > 0
                && stats.points_uploaded + points > self.options.upload_points_per_frame
            {
                self.held = Some(node);
                break;
            }
            let vertices: Vec<PointVertex> =
                node.positions.iter().zip(&node.colors).map(|(p, c)| PointVertex { position: *p, color: *c }).collect();
            let gpu = renderer.upload_tagged(ctx, &vertices, &node.tags);
            stats.nodes_uploaded += 1;
            stats.uploaded.push(node.key);
            stats.points_uploaded += points;
            stats.bytes_uploaded += gpu.bytes();
            let bytes = gpu.bytes();
            self.cache.insert(
                (node.key, color),
                Resident { gpu, origin: node.origin, spacing: node.spacing, class_counts: node.class_counts },
                bytes,
                frame,
            );
            if wait {
                // Everything selected has been requested once the loader had room for it.
                self.request(&selected, &pages, color);
            }
        }

        // 4. draw: resident nodes whose parent is drawn
        let mut drawn: HashSet<NodeKey> = HashSet::new();
        let mut keys = Vec::new();
        for s in &selected {
            stats.nodes_selected += 1;
            stats.points_selected += u64::from(s.points);
            let parent_ok = s.key.parent().is_none_or(|p| drawn.contains(&p));
            // Already marked used in step 3.
            if parent_ok && self.cache.contains(&(s.key, color)) {
                drawn.insert(s.key);
                keys.push(s.key);
            }
        }
        let eye = camera.eye;
        // Additive LOD: where children are drawn, the parent's points are
        // interleaved with theirs, so each point takes the spacing of the
        // deepest drawn level at its place (as Potree's adaptive size does),
        // which both splat paths look up in the tree of drawn nodes built below.
        let grid = &self.dataset.metadata.grid;
        // Front to back (by node centre): near points win their pixels first,
        // so both splat paths reject more of the rest with a depth test that
        // does not write (early-z for quads, the plain-load filter and fewer
        // colour candidates for compute).
        let distance = |k: &NodeKey| {
            let (min, max) = grid.node_bounds(*k);
            ((DVec3::from(min) + DVec3::from(max)) * 0.5 - eye).length_squared()
        };
        // Once per node, not per comparison; squared distances are finite and
        // non-negative, and such floats order like their bits.
        keys.sort_by_cached_key(|k| distance(k).to_bits());
        let resident: Vec<(NodeKey, &Resident)> =
            keys.iter().filter_map(|k| self.cache.peek(&(*k, color)).map(|r| (*k, r))).collect();
        let mut classes = [0u64; 256];
        for counts in resident.iter().filter_map(|(_, r)| r.class_counts.as_deref()) {
            classes.iter_mut().zip(counts).for_each(|(a, b)| *a += b);
        }
        // The tree of drawn nodes, for the per-point size of both paths: each
        // item's drawn children by octant, as indices into the items.
        let index: HashMap<NodeKey, u32> = resident.iter().enumerate().map(|(i, (k, _))| (*k, i as u32)).collect();
        let items: Vec<DrawItem> = resident
            .iter()
            .map(|&(k, r)| {
                let children = std::array::from_fn(|d| index.get(&k.child(d as u8)).copied().unwrap_or(NO_CHILD));
                let (min, max) = grid.node_bounds(k);
                let spacing = self.dataset.metadata.spacing(k.level).min(r.spacing);
                DrawItem::new(&r.gpu, r.origin, eye, spacing).with_children(
                    (DVec3::from(min), DVec3::from(max)),
                    eye,
                    spacing,
                    children,
                )
            })
            .collect();
        stats.nodes_drawn = items.len();
        stats.points_drawn = items.iter().map(|i| u64::from(i.node.points())).sum();
        let gpu = renderer.render(ctx, params, &items)?;
        stats.gpu_ms = gpu.map(|g| g.frame_ms);
        stats.splat_gpu_ms = gpu.map(|g| g.splat_ms);
        stats.fill_gpu_ms = gpu.map(|g| g.fill_ms);
        drop(items);
        *self.drawn_classes = classes;

        // 5. evict nodes past the GPU budget, pages past the hierarchy's
        self.cache.evict(frame);
        stats.pages_released = self.release_pages(frame);
        stats.hierarchy = self.dataset.hierarchy_loaded();
        stats.nodes_resident = self.cache.len();
        stats.gpu_bytes = self.cache.bytes();
        stats.loads_in_flight = self.loader.in_flight();
        stats.failed_nodes = selected
            .iter()
            .filter_map(|s| Some(FailedNode { key: s.key, error: self.failed.get(&(s.key, color))?.clone() }))
            .chain(pages.iter().filter_map(|k| Some(FailedNode { key: *k, error: self.failed_pages.get(k)?.clone() })))
            .collect();
        // Nothing left to load that this view reaches: every page it named came or failed.
        let pages_settled = pages.iter().all(|k| self.failed_pages.contains_key(k));
        stats.complete = stats.nodes_drawn == stats.nodes_selected
            && stats.loads_in_flight == 0
            && stats.pages_arrived == 0
            && pages_settled;
        // After the frame's loads: what the network did up to this frame.
        stats.remote = self.dataset.remote_totals();
        stats.frame_ms = started.elapsed().as_secs_f64() * 1e3;
        Ok(stats)
    }

    /// Marks as used in `frame` the loaded pages that `selected` nodes and
    /// requested `pages` lie under (their ancestors that root a page), and
    /// those rooted at a child of a selected node: the traversal reaches
    /// them (and would request them again at once if they went) even where
    /// the point budget ends it before their nodes.
    fn mark_pages(&mut self, selected: &[crate::stream::Selected], pages: &[NodeKey], frame: u64) {
        if self.pages_used.is_empty() {
            return;
        }
        for s in selected {
            for d in 0..8 {
                if let Some(used) = self.pages_used.get_mut(&s.key.child(d)) {
                    used.0 = frame;
                }
            }
        }
        let mut walked = HashSet::new();
        for key in selected.iter().map(|s| s.key).chain(pages.iter().copied()) {
            let mut at = Some(key);
            // Ancestors of a key walked before were marked then.
            while let Some(k) = at.filter(|k| walked.insert(*k)) {
                if let Some(used) = self.pages_used.get_mut(&k) {
                    used.0 = frame;
                }
                at = k.parent();
            }
        }
    }

    /// Releases hierarchy pages, least recently used first, until those
    /// loaded since open fit [`SessionOptions::hierarchy_budget_bytes`]:
    /// only pages this frame did not need, with no loaded page below them
    /// and none loading below them. Returns how many went.
    fn release_pages(&mut self, frame: u64) -> usize {
        let budget = self.options.hierarchy_budget_bytes;
        let root = self.dataset.metadata.hierarchy_pages.map_or(0, |p| u64::from(p.root.size));
        let mut released = 0;
        // Releasing pages starts no load: what is loading holds for the whole loop.
        let loading: Vec<NodeKey> = self.loader.pages_in_flight().collect();
        while self.dataset.hierarchy_loaded().hierarchy_bytes_loaded.saturating_sub(root) > budget {
            let candidate = self
                .pages_used
                .iter()
                .filter(|(k, (used, children))| {
                    *used != frame
                        && !children.iter().any(|c| self.pages_used.contains_key(c))
                        && !loading.iter().any(|l| k.contains(*l))
                })
                .min_by_key(|(k, (used, _))| (*used, std::cmp::Reverse(k.level)))
                .map(|(k, _)| *k);
            let Some(key) = candidate else { break };
            self.pages_used.remove(&key);
            if let Some(page) = self.dataset.unload_page(key) {
                self.hierarchy.remove_page(key, &page);
                released += 1;
            }
        }
        released
    }

    /// Requests the hierarchy pages the view reached and have not failed,
    /// then the selected nodes that are neither resident, held nor failed,
    /// in order, until the loader is full.
    fn request(&mut self, selected: &[crate::stream::Selected], pages: &[NodeKey], color: ColorSpec) {
        for k in pages {
            if self.hierarchy.unloaded_pages.contains(k)
                && !self.failed_pages.contains_key(k)
                && !self.loader.request_page(*k)
            {
                return;
            }
        }
        let held = self.held.as_ref().map(|n| (n.key, n.spec));
        for s in selected {
            let key = (s.key, color);
            if !self.cache.contains(&key)
                && !self.failed.contains_key(&key)
                && held != Some(key)
                && !self.loader.request(s.key, color)
            {
                break;
            }
        }
    }

    /// The node held back by the last frame's upload budget, else the next
    /// load that came back (with `wait`, waiting for it while any is in flight).
    fn next_loaded(&mut self, wait: bool) -> Option<Done> {
        if let Some(node) = self.held.take() {
            return Some(Done::Node(Ok(node)));
        }
        if wait {
            self.loader.wait_any()
        } else {
            self.loader.poll_any()
        }
    }

    /// Frames with a still camera until every selected node is drawn, or
    /// until what is missing is only what failed to load (then the returned
    /// stats list it in `failed_nodes`). Each frame may bring hierarchy pages
    /// that let the next select deeper, so this takes a frame or so per page level.
    pub fn converge(
        &mut self,
        ctx: &RenderContext,
        renderer: &mut Renderer,
        camera: &Camera,
        params: &FrameParams,
    ) -> Result<FrameStats, RenderError> {
        let mut last = FrameStats::default();
        for _ in 0..64 {
            last = self.frame(ctx, renderer, camera, params, true)?;
            let settled = last.loads_in_flight == 0 && last.pages_arrived == 0;
            if last.complete || (!last.failed_nodes.is_empty() && settled) {
                break;
            }
        }
        Ok(last)
    }

    /// Bytes of resident nodes and the budget.
    pub fn gpu_memory(&self) -> (u64, u64) {
        (self.cache.bytes(), self.cache.budget())
    }

    /// The nodes a converged frame of `camera` at `width × height` draws.
    pub fn selected_keys(&self, camera: &Camera, width: u32, height: u32) -> HashSet<NodeKey> {
        select(&self.hierarchy, camera, &self.selection_params(width, height)).iter().map(|s| s.key).collect()
    }

    /// What the selection of a `width × height` frame takes from the options.
    fn selection_params(&self, width: u32, height: u32) -> SelectionParams {
        SelectionParams {
            point_budget: self.options.point_budget,
            min_node_px: self.options.min_node_px,
            width,
            height,
            clip: self.options.filter.clip,
        }
    }

    /// Whether a node (in the current colour mode) is resident on the GPU.
    pub fn is_resident(&self, key: NodeKey) -> bool {
        self.cache.contains(&(key, self.color()))
    }

    /// World positions (f64) of the points a converged frame of `camera` draws,
    /// each with the spacing its splat takes (the deepest selected level's
    /// at its place, as both splat paths size it): the scene a ground truth traces.
    pub fn selected_points(&self, camera: &Camera, width: u32, height: u32) -> Result<Vec<(DVec3, f64)>, DatasetError> {
        let keys = self.selected_keys(camera, width, height);
        let mut points = Vec::new();
        for k in &keys {
            if let Some(node) = self.dataset.lookup(*k) {
                points.extend(self.dataset.world_positions(&node)?.into_iter().map(|p| {
                    let p = DVec3::from(p);
                    (p, spacing_at(&self.dataset.metadata, &keys, *k, p))
                }));
            }
        }
        Ok(points)
    }

    /// Nodes evicted since the session opened.
    pub fn evicted(&self) -> u64 {
        self.cache.evicted()
    }
}

/// The spacing of the deepest of `keys` that holds `p`: from `key` down
/// through the children in `keys` whose octant holds it, the CPU twin of
/// `spacing_at` in shaders/splat_lod.wgsl (the size rule of both splat paths).
pub(crate) fn spacing_at(m: &crate::dataset::Metadata, keys: &HashSet<NodeKey>, key: NodeKey, p: DVec3) -> f64 {
    let grid = &m.grid;
    let mut k = key;
    loop {
        let (min, max) = grid.node_bounds(k);
        let c = (DVec3::from(min) + DVec3::from(max)) * 0.5;
        let digit = (u8::from(p.x > c.x) << 2) | (u8::from(p.y > c.y) << 1) | u8::from(p.z > c.z);
        let child = k.child(digit);
        if !keys.contains(&child) {
            return m.spacing(k.level);
        }
        k = child;
    }
}
