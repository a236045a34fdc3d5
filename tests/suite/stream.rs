//! Streaming: selection under a point budget, loader and cache behaviour, and
//! precision at UTM-sized and larger coordinates, on the CPU adapter.

use crate::common;
use common::*;
use glam::DVec3;
use pointao::camera::{Camera, CameraPath};
use pointao::convert::ConvertOptions;
use pointao::dataset::{Dataset, NodeKey};
use pointao::render::{FrameParams, RenderContext, Renderer, SplatMode};
use pointao::stream::selection::projected_radius;
use pointao::stream::{select, Hierarchy, Selected, SelectionParams};
use pointao::stream::{Session, SessionOptions};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A converted synthetic scene of `points` points around `offset`.
fn scene(dir: &Path, name: &str, points: u64, offset: [f64; 3]) -> PathBuf {
    let las = dir.join(format!("{name}.las"));
    let config = pointao::synth::SynthConfig { points, seed: 2, offset, ..Default::default() };
    pointao::synth::write_scene(&las, &config, &mut |_| {}).unwrap();
    let out = dir.join(format!("{name}.octree"));
    let opts = ConvertOptions { max_leaf_points: 2_000, ..ConvertOptions::default() };
    convert_to(&[las], &out, &opts);
    out
}

fn ctx() -> RenderContext {
    RenderContext::headless().unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn selection_never_exceeds_the_point_budget() {
    let dir = tmp();
    let ds = Dataset::open(&scene(dir.path(), "s", 150_000, [550_000.0, 4_180_000.0, 0.0])).unwrap();
    let h = Hierarchy::from_dataset(&ds);
    let b = ds.metadata.bounds.unwrap();
    let path = CameraPath::flythrough(DVec3::from(b.min), DVec3::from(b.max));
    let root_points = u64::from(h.nodes[&NodeKey::ROOT].0);
    let budgets = [root_points - 1, root_points, 20_000, 60_000, 1_000_000];
    assert!(budgets.windows(2).all(|w| w[0] < w[1]), "the root ({root_points} points) is below 20,000: {budgets:?}");
    let mut stopped_by_budget = 0;
    for budget in budgets {
        for i in 0..20 {
            let cam = path.sample(i as f64 / 19.0);
            let p = SelectionParams { point_budget: budget, min_node_px: 10.0, width: 320, height: 200, clip: None };
            let sel = select(&h, &cam, &p);
            let points: u64 = sel.iter().map(|s| u64::from(s.points)).sum();
            assert!(points <= budget, "budget {budget}: selected {points}");
            // Every selected node's parent is selected before it.
            for (k, s) in sel.iter().enumerate() {
                if let Some(parent) = s.key.parent() {
                    assert!(sel[..k].iter().any(|o| o.key == parent), "{:?} before its parent", s.key);
                }
            }
            // Selection stops only at a node that does not fit: the largest candidate left
            // (the root, or a visible child of a selected node big enough on screen) is over the budget.
            // (Ties go to the smaller key, as in `select`.)
            let next = candidates(&h, &cam, &p, &sel)
                .into_iter()
                .max_by(|a, b| a.0.total_cmp(&b.0).then_with(|| b.1.cmp(&a.1)));
            if let Some((_, key, n)) = next {
                assert!(
                    points + n > budget,
                    "budget {budget}, frame {i}: stopped at {points} points before {key:?} ({n})"
                );
                stopped_by_budget += 1;
            }
            if budget < root_points {
                assert!(sel.is_empty(), "budget {budget} is below the root's {root_points} points");
            } else {
                assert_eq!(
                    sel.first().map(|s| s.key),
                    Some(NodeKey::ROOT),
                    "budget {budget}, frame {i}: the root first"
                );
            }
        }
    }
    assert!(stopped_by_budget > 20, "small budgets cut the selection short ({stopped_by_budget} frames)");
}

/// Nodes selection could take next: the root while nothing is selected, else
/// the unselected children of selected nodes that are in view and at least
/// half `min_node_px` in radius; (projected radius, key, points).
fn candidates(h: &Hierarchy, cam: &Camera, p: &SelectionParams, sel: &[Selected]) -> Vec<(f64, NodeKey, u64)> {
    let frustum = cam.frustum(f64::from(p.width) / f64::from(p.height));
    let visible = |k: NodeKey| {
        let (lo, hi) = h.grid.node_bounds(k);
        frustum.intersects_box(DVec3::from(lo), DVec3::from(hi))
    };
    let keys: Vec<NodeKey> = if sel.is_empty() {
        vec![NodeKey::ROOT]
    } else {
        sel.iter()
            .flat_map(|s| {
                let mask = h.nodes[&s.key].1;
                (0..8u8).filter(move |d| mask >> d & 1 == 1).map(move |d| s.key.child(d))
            })
            .filter(|k| h.nodes.contains_key(k) && !sel.iter().any(|s| s.key == *k))
            .filter(|k| projected_radius(&h.grid, *k, cam, p.height) >= p.min_node_px * 0.5)
            .collect()
    };
    keys.into_iter()
        .filter(|k| visible(*k))
        .map(|k| (projected_radius(&h.grid, k, cam, p.height), k, u64::from(h.nodes[&k].0)))
        .collect()
}

#[test]
fn a_still_camera_converges_to_the_same_image_whatever_the_thread_timing() {
    let dir = tmp();
    let ds = Arc::new(Dataset::open(&scene(dir.path(), "s", 120_000, [550_000.0, 4_180_000.0, 0.0])).unwrap());
    let ctx = ctx();
    let mut images = Vec::new();
    for (threads, in_flight) in [(1, 1), (4, 16), (2, 3)] {
        let opts = SessionOptions { loader_threads: threads, max_in_flight: in_flight, ..SessionOptions::default() };
        let mut session = Session::new(ds.clone(), opts);
        let mut r = Renderer::new(&ctx, 160, 100);
        let cam = session.framing_camera(60.0, 1.6);
        let stats = session.converge(&ctx, &mut r, &cam, &FrameParams::new(&cam, 160, 100)).unwrap();
        assert!(stats.complete && stats.points_drawn == stats.points_selected);
        images.push(r.read_color(&ctx).unwrap());
    }
    assert!(images.windows(2).all(|w| w[0] == w[1]), "converged images differ between thread settings");
    let lit = images[0].pixels().filter(|p| p.0[..3] != [0, 0, 0]).count();
    assert!(lit > 160 * 100 / 4, "the scan covers the frame: {lit} pixels");
}

#[test]
fn streaming_respects_the_gpu_budget_and_evicts_what_left_the_view() {
    let dir = tmp();
    let ds = Arc::new(Dataset::open(&scene(dir.path(), "s", 150_000, [550_000.0, 4_180_000.0, 0.0])).unwrap());
    let ctx = ctx();
    let budget_points = 40_000u64;
    let gpu_budget = budget_points * 16 * 5 / 4; // room for one view, not two
    let opts = SessionOptions {
        point_budget: budget_points,
        gpu_budget_bytes: gpu_budget,
        upload_points_per_frame: 20_000,
        min_node_px: 10.0,
        ..SessionOptions::default()
    };
    let mut session = Session::new(ds.clone(), opts);
    let mut r = Renderer::new(&ctx, 160, 100);
    let b = ds.metadata.bounds.unwrap();
    let (lo, hi) = (DVec3::from(b.min), DVec3::from(b.max));
    let c = (lo + hi) * 0.5;
    // Look closely at the west end, then at the east end.
    let west = Camera::new(DVec3::new(lo.x + 100.0, c.y, hi.z + 60.0), DVec3::new(lo.x + 200.0, c.y, lo.z), 60.0);
    let east = Camera::new(DVec3::new(hi.x - 100.0, c.y, hi.z + 60.0), DVec3::new(hi.x - 200.0, c.y, lo.z), 60.0);
    let mut west_nodes = Vec::new();
    for _ in 0..30 {
        let s = session.frame(&ctx, &mut r, &west, &FrameParams::new(&west, 160, 100), false).unwrap();
        assert!(s.points_drawn <= budget_points);
        assert!(s.gpu_bytes <= gpu_budget, "{} > {gpu_budget}", s.gpu_bytes);
    }
    let h = Hierarchy::from_dataset(&ds);
    let p = SelectionParams { point_budget: budget_points, min_node_px: 10.0, width: 160, height: 100, clip: None };
    for s in select(&h, &west, &p) {
        if s.key.level >= 3 && session.is_resident(s.key) {
            west_nodes.push(s.key);
        }
    }
    assert!(!west_nodes.is_empty(), "the west view loaded detail nodes");
    for _ in 0..60 {
        let s = session.frame(&ctx, &mut r, &east, &FrameParams::new(&east, 160, 100), false).unwrap();
        assert!(s.gpu_bytes <= gpu_budget);
    }
    let still = west_nodes.iter().filter(|k| session.is_resident(**k)).count();
    assert!(still < west_nodes.len(), "nodes that left the view were evicted ({still} of {} remain)", west_nodes.len());
    assert!(session.evicted() > 0);
}

#[test]
fn far_offsets_render_like_the_origin() {
    let dir = tmp();
    let ctx = ctx();
    let mut images = Vec::new();
    for (name, offset) in [("origin", [0.0, 0.0, 0.0]), ("far", [5e6, 5e6, 0.0])] {
        let ds = Arc::new(Dataset::open(&scene(dir.path(), name, 100_000, offset)).unwrap());
        let mut session = Session::new(ds, SessionOptions::default());
        for splat in [SplatMode::Quad, SplatMode::Compute] {
            let mut r = Renderer::new(&ctx, 200, 120);
            let o = DVec3::from(offset);
            // The same camera relative to the scene: low and close, where f32 world coordinates would jitter.
            let cam = Camera::new(o + DVec3::new(-150.0, -420.0, 90.0), o + DVec3::new(0.0, 0.0, 40.0), 50.0);
            session.converge(&ctx, &mut r, &cam, &FrameParams::new(&cam, 200, 120).with_splat(splat)).unwrap();
            images.push((splat, r.read_color(&ctx).unwrap(), r.read_linear_depth(&ctx).unwrap()));
        }
    }
    for i in 0..2 {
        let (splat, a, da) = &images[i];
        let (_, b, db) = &images[i + 2];
        let differ =
            a.pixels().zip(b.pixels()).filter(|(p, q)| p.0.iter().zip(q.0).any(|(x, y)| x.abs_diff(y) > 8)).count();
        let n = (a.width() * a.height()) as usize;
        assert!(differ * 100 <= n, "{splat:?}: {differ} of {n} pixels differ between offset 0 and 5e6");
        let depth_off =
            da.iter().zip(db).filter(|(x, y)| **x > 0.0 && **y > 0.0 && ((**x - **y) / **x).abs() > 1e-3).count();
        assert!(depth_off * 100 <= n, "{splat:?}: {depth_off} depth samples differ");
    }
}

#[test]
fn a_streaming_frame_uploads_at_most_its_share_of_points() {
    let dir = tmp();
    let ds = Arc::new(Dataset::open(&scene(dir.path(), "s", 150_000, [550_000.0, 4_180_000.0, 0.0])).unwrap());
    let ctx = ctx();
    let share = 6_000u64;
    let opts = SessionOptions { upload_points_per_frame: share, min_node_px: 10.0, ..SessionOptions::default() };
    let largest = ds.nodes.iter().map(|n| u64::from(n.points)).max().unwrap();
    let mut session = Session::new(ds, opts);
    let mut r = Renderer::new(&ctx, 160, 100);
    let cam = session.framing_camera(60.0, 1.6);
    let params = FrameParams::new(&cam, 160, 100);
    let (mut total, mut frames, mut several) = (0u64, 0, 0);
    let last = loop {
        let s = session.frame(&ctx, &mut r, &cam, &params, false).unwrap();
        assert!(
            s.points_uploaded <= share || s.nodes_uploaded == 1,
            "frame {}: {} points in {} nodes, the share is {share}",
            s.frame,
            s.points_uploaded,
            s.nodes_uploaded
        );
        assert!(s.points_uploaded <= share.max(largest));
        several += usize::from(s.nodes_uploaded > 1);
        total += s.points_uploaded;
        frames += 1;
        if s.complete || frames == 2_000 {
            break s;
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    };
    assert!(last.complete, "still loading after {frames} frames");
    assert_eq!(total, last.points_selected, "every selected point was uploaded once");
    assert!(
        total > 4 * share && several > 0,
        "the share was reached: {total} points, {several} frames of several nodes"
    );
    assert!(frames as u64 > total / share, "{total} points in {frames} frames");
}

#[test]
fn the_loader_cancels_queued_loads_and_drops_within_a_second_with_a_slow_server() {
    use pointao::serve::{Fault, Server};
    use pointao::stream::{ColorMode, ColorScale, Loader};
    use std::time::{Duration, Instant};
    let dir = tmp();
    let ds_path = scene(dir.path(), "slow", 200_000, [0.0; 3]);
    let server = Server::start(dir.path(), "127.0.0.1:0", Fault::None).unwrap();
    let url = format!("{}/slow.octree", server.url());
    let ds = Arc::new(Dataset::open_paged_with(Path::new(&url), &Default::default()).unwrap());
    assert!(ds.nodes.len() >= 8, "enough nodes to queue: {}", ds.nodes.len());
    // Every answer from now on waits 2 s: two loads run, the rest queue.
    server.set_fault(Fault::Slow(Duration::from_secs(2)));
    let mut loader = Loader::new(ds.clone(), ColorScale::for_dataset(&ds), 2, 32, false);
    for n in ds.nodes.iter().take(32) {
        assert!(loader.request(n.key, ColorMode::Rgb));
    }
    std::thread::sleep(Duration::from_millis(100));
    let t = Instant::now();
    drop(loader);
    let took = t.elapsed();
    // Finishing the queue would take (queued / 2) × 2 s; the running two are left to end alone.
    assert!(took < Duration::from_secs(1), "dropping the loader took {took:?}");
    drop(ds_path);
}

/// A camera gliding low over the scan from its west end to its east end and
/// back, `frames` steps in all: every node it selects is selected for a run
/// of frames (a visit), then leaves the view.
fn glide(ds: &Dataset, frames: usize) -> Vec<Camera> {
    let b = ds.metadata.bounds.unwrap();
    let (lo, hi) = (DVec3::from(b.min), DVec3::from(b.max));
    let c = (lo + hi) * 0.5;
    (0..frames)
        .map(|i| {
            let t = i as f64 / (frames / 2) as f64;
            let t = if t <= 1.0 { t } else { 2.0 - t };
            let x = lo.x + 100.0 + t * (hi.x - lo.x - 300.0);
            Camera::new(DVec3::new(x, c.y, hi.z + 60.0), DVec3::new(x + 100.0, c.y, lo.z), 60.0)
        })
        .collect()
}

#[test]
fn a_tight_gpu_budget_loads_each_node_at_most_once_per_visit() {
    let dir = tmp();
    let ds = Arc::new(Dataset::open(&scene(dir.path(), "s", 150_000, [550_000.0, 4_180_000.0, 0.0])).unwrap());
    let ctx = ctx();
    // Room for about four nodes: every view needs more, so every frame's
    // uploads would evict nodes it draws, were they not marked used first.
    let opts = SessionOptions {
        point_budget: 40_000,
        gpu_budget_bytes: 4 * 2_000 * 16,
        min_node_px: 10.0,
        ..SessionOptions::default()
    };
    let mut session = Session::new(ds.clone(), opts);
    let mut r = Renderer::new(&ctx, 160, 100);
    let h = Hierarchy::from_dataset(&ds);
    let p = SelectionParams { point_budget: opts.point_budget, min_node_px: 10.0, width: 160, height: 100, clip: None };
    // Per node: the frame its current visit began, and the loads in that visit.
    let mut visits: std::collections::HashMap<NodeKey, (usize, u32)> = Default::default();
    let mut last_selected = std::collections::HashSet::new();
    let (mut loads, mut reloads) = (0, Vec::new());
    for (f, cam) in glide(&ds, 60).iter().enumerate() {
        let selected: std::collections::HashSet<NodeKey> = select(&h, cam, &p).into_iter().map(|s| s.key).collect();
        for k in &selected {
            if !last_selected.contains(k) {
                visits.insert(*k, (f, 0));
            }
        }
        let s = session.frame(&ctx, &mut r, cam, &FrameParams::new(cam, 160, 100), true).unwrap();
        assert!(s.complete, "frame {f}: {s:?}");
        for k in &s.uploaded {
            let v = visits.get_mut(k).expect("an uploaded node is selected");
            v.1 += 1;
            loads += 1;
            if v.1 > 1 {
                reloads.push((f, *k));
            }
        }
        last_selected = selected;
    }
    eprintln!("{loads} loads over the flight, {} evictions", session.evicted());
    assert!(session.evicted() > 0, "the budget made the session evict");
    assert!(
        reloads.is_empty(),
        "{} of {loads} loads were a node loaded again in one visit: {reloads:?}",
        reloads.len()
    );
}

#[test]
fn hierarchy_pages_live_in_a_host_budget_of_their_own_and_are_released() {
    let dir = tmp();
    let las = dir.path().join("p.las");
    let config = pointao::synth::SynthConfig { points: 150_000, seed: 2, ..Default::default() };
    pointao::synth::write_scene(&las, &config, &mut |_| {}).unwrap();
    let path = dir.path().join("p.octree");
    convert_to(&[las], &path, &ConvertOptions { max_leaf_points: 200, threads: 2, ..ConvertOptions::default() });
    let full = Dataset::open(&path).unwrap();
    let pages = full.metadata.hierarchy_pages.unwrap();
    let budget = (pages.bytes - u64::from(pages.root.size)) / 8;
    let ctx = ctx();
    let opts = SessionOptions {
        point_budget: 40_000,
        min_node_px: 10.0,
        gpu_budget_bytes: 1 << 30,
        hierarchy_budget_bytes: budget,
        ..SessionOptions::default()
    };
    let mut session = Session::new(Arc::new(Dataset::open_paged(&path).unwrap()), opts);
    let mut r = Renderer::new(&ctx, 160, 100);
    let (mut released, mut peak) = (0, 0);
    for (f, cam) in glide(&full, 40).iter().enumerate() {
        let s = session.converge(&ctx, &mut r, cam, &FrameParams::new(cam, 160, 100)).unwrap();
        assert!(s.complete && s.failed_nodes.is_empty(), "frame {f}: {s:?}");
        // What one view needs, loaded into a fresh session: past the budget, only that may stay.
        let mut fresh = Session::new(Arc::new(Dataset::open_paged(&path).unwrap()), opts);
        let need = fresh.converge(&ctx, &mut r, cam, &FrameParams::new(cam, 160, 100)).unwrap();
        let beyond_root = |h: pointao::dataset::HierarchyLoaded| h.hierarchy_bytes_loaded - u64::from(pages.root.size);
        let (held, needed) = (beyond_root(session.hierarchy_loaded()), beyond_root(need.hierarchy));
        assert!(
            held <= budget.max(needed) + needed,
            "frame {f}: {held} bytes of pages held, budget {budget}, the view needs {needed}"
        );
        assert_eq!(s.points_drawn, need.points_drawn, "frame {f}: the same view as a fresh session draws");
        peak = peak.max(held);
        released += session.frame(&ctx, &mut r, cam, &FrameParams::new(cam, 160, 100), true).unwrap().pages_released;
        released += s.pages_released;
    }
    assert!(released > 0, "the flight released pages");
    assert!(peak < pages.bytes / 2, "pages held at most {peak} of {} bytes", pages.bytes);
}
