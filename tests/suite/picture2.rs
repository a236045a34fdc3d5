//! The rest of the picture: the viewer's deferred GPU timings, the default
//! framing and LOD seams on both splat paths. On whatever adapter `RenderContext::headless()` finds
//! (lavapipe on a machine without a GPU).

use crate::common;
use common::*;

use glam::DVec3;
use pointao::camera::Camera;
use pointao::convert::ConvertOptions;
use pointao::render::holes::depth_hole_stats;
use pointao::render::{DrawItem, FrameParams, PointVertex, Renderer, SplatMode, NO_CHILD};
use pointao::stream::{Session, SessionOptions};
use std::path::{Path, PathBuf};

const UTM: DVec3 = DVec3::new(550_000.0, 4_180_000.0, 30.0);

/// A small plane of points in front of `camera`, uploaded to `renderer`.
fn plane_items(renderer: &Renderer) -> (pointao::render::GpuNode, Camera) {
    let ctx = gpu_context();
    let camera = Camera::new(UTM + DVec3::new(2.0, -6.0, 2.0), UTM + DVec3::new(2.0, 0.0, 2.0), 60.0);
    let points: Vec<PointVertex> = (0..40)
        .flat_map(|i| (0..40).map(move |k| PointVertex::new([i as f32 * 0.1, 0.0, k as f32 * 0.1], [200, 90, 40, 255])))
        .collect();
    (renderer.upload(ctx, &points), camera)
}

#[test]
fn deferred_gpu_timing_returns_a_frames_figures_at_a_later_frame_and_never_its_own() {
    let ctx = gpu_context();
    if !ctx.timestamps {
        common::skip(
            "deferred_gpu_timing_returns_a_frames_figures_at_a_later_frame_and_never_its_own",
            &format!("{} has no timestamp queries", ctx.describe()),
        );
        return;
    }
    let size = (64, 48);
    let mut renderer = Renderer::new(ctx, size.0, size.1);
    let (node, camera) = plane_items(&renderer);
    let params = FrameParams::new(&camera, size.0, size.1);
    let items = [DrawItem::new(&node, UTM, camera.eye, 0.1)];

    // Waiting (render, bench): each frame's own figures.
    let own = renderer.render(ctx, &params, &items).unwrap().expect("a timed frame");
    assert_eq!(own.frame, 1);
    assert!(own.splat_ms >= 0.0 && own.frame_ms >= own.splat_ms, "{own:?}");

    // Deferred (the viewer): a frame never returns its own figures, so it never waits for them.
    renderer.set_gpu_timing_deferred(true);
    assert_eq!(renderer.render(ctx, &params, &items).unwrap(), None, "frame 2 cannot return frame 2's figures");
    // Frames 3 and 4 go out without anything waiting for the GPU; then it catches up.
    for frame in 3..=4 {
        if let Some(t) = renderer.render(ctx, &params, &items).unwrap() {
            assert!(t.frame < frame, "frame {frame} returned the figures of frame {}", t.frame);
        }
    }
    ctx.device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
    let late = renderer.render(ctx, &params, &items).unwrap().expect("frame 4's figures, at frame 5");
    assert_eq!(late.frame, 4, "the newest finished frame: {late:?}");
    assert!(late.splat_ms >= 0.0 && late.frame_ms >= late.splat_ms, "{late:?}");

    // Many frames in a row, none waiting: figures keep coming (the ring frees its buffers), always late.
    let mut seen = Vec::new();
    for frame in 6..=30 {
        if let Some(t) = renderer.render(ctx, &params, &items).unwrap() {
            assert!(t.frame < frame, "frame {frame} returned frame {}", t.frame);
            seen.push(t.frame);
        }
    }
    ctx.device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
    let last = renderer.render(ctx, &params, &items).unwrap().expect("frame 30's figures at frame 31");
    assert_eq!(last.frame, 30);
    assert!(seen.windows(2).all(|w| w[0] < w[1]), "figures arrive in order: {seen:?}");
}

/// `pointao render --json` of a small converted scan, parsed.
fn render_json(dataset: &Path, out: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["render", "--size", "160x90", "--json"];
    args.extend_from_slice(extra);
    let o = pointao(&args, &[dataset, Path::new("-o"), out]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn render_json_reports_the_shading_passes_time_by_a_clock_that_follows_the_work() {
    let dir = tmp();
    let dataset = dir.path().join("autzen.octree");
    convert_to(&[data("autzen_trim.laz")], &dataset, &ConvertOptions::default());
    let png = dir.path().join("a.png");
    let pointao = |samples: &str| render_json(&dataset, &png, &["--shading", "pointao", "--ao-samples", samples]);
    let (cheap, dear) = (pointao("4"), pointao("64"));
    let none = render_json(&dataset, &png, &["--shading", "none"]);
    for key in ["shading_ms", "shading_timing", "shading_gpu_ms"] {
        assert!(none[key].is_null(), "no shading ran: {key} {}", none[key]);
    }
    let ctx = gpu_context();
    // A CPU adapter's timestamps do not follow the work: it is timed by the wall clock.
    let expected = if ctx.timestamps && ctx.info.device_type != wgpu::DeviceType::Cpu { "gpu" } else { "wall" };
    for json in [&cheap, &dear] {
        assert_eq!(json["shading_timing"], expected);
        let ms = json["shading_ms"].as_f64().expect("a number when shading ran");
        // Per frame at 160×90: under a second even on a CPU adapter; a minute is a broken clock.
        assert!(ms > 0.0 && ms < 60_000.0, "shading_ms {ms}");
        assert_eq!(json["shading_gpu_ms"].as_f64(), (expected == "gpu").then_some(ms));
    }
    if expected == "wall" {
        // 16 times the samples: a clock that follows the work tells them apart
        // (the timestamps read the same for both on lavapipe).
        let (c, d) = (cheap["shading_ms"].as_f64().unwrap(), dear["shading_ms"].as_f64().unwrap());
        assert!(d > 2.0 * c, "S_h 64 took {d:.1} ms, S_h 4 {c:.1} ms");
    }
}

/// A converted synthetic airborne scene of `points` points.
fn synth_scene(dir: &Path, points: u64) -> PathBuf {
    let las = dir.join("synth.las");
    let config = pointao::synth::SynthConfig { points, seed: 3, ..Default::default() };
    pointao::synth::write_scene(&las, &config, &mut |_| {}).unwrap();
    let out = dir.join("synth.octree");
    convert_to(&[las], &out, &ConvertOptions { max_leaf_points: 5_000, ..ConvertOptions::default() });
    out
}

/// Coverage of the default (framing) view of `dataset` at `size`, every selected node drawn.
fn default_view_coverage(dataset: &Path, size: (u32, u32)) -> f64 {
    let ctx = gpu_context();
    let mut session = Session::open(dataset, SessionOptions::default()).unwrap();
    let camera = session.framing_camera(60.0, f64::from(size.0) / f64::from(size.1));
    let mut renderer = Renderer::new(ctx, size.0, size.1);
    let params = FrameParams::new(&camera, size.0, size.1);
    let stats = session.converge(ctx, &mut renderer, &camera, &params).unwrap();
    assert!(stats.complete, "{stats:?}");
    let depth = renderer.read_linear_depth(ctx).unwrap();
    let holes = depth_hole_stats(&depth, size.0 as usize, size.1 as usize);
    eprintln!(
        "{}: default view covers {:.1} %, holes {:.2} %",
        dataset.display(),
        holes.coverage * 100.0,
        holes.holes * 100.0
    );
    holes.coverage
}

/// The real scan is an irregular 1.2 × 0.56 km cut-out whose upper right is
/// water with few returns: its own bounding rectangle is at most ~85 % of a
/// 16:9 frame and the data fill about half of it, so 40 % (it was 20 % with
/// the old bounding-box framing at 37°) is near what any oblique framing of
/// it gets. The synthetic valley fills its rectangle: 65 % (it was 41 %).
#[test]
fn the_default_view_fills_most_of_the_frame() {
    let dir = tmp();
    let size = (320, 180);
    let autzen = dir.path().join("autzen.octree");
    convert_to(&[data("autzen_trim.laz")], &autzen, &ConvertOptions::default());
    let real = default_view_coverage(&autzen, size);
    assert!(real >= 0.40, "autzen_trim's default view covers {:.1} % of the frame", real * 100.0);
    let synth = default_view_coverage(&synth_scene(dir.path(), 300_000), size);
    assert!(synth >= 0.65, "the synthetic scene's default view covers {:.1} % of the frame", synth * 100.0);

    // Every point of the scan stays inside the frame.
    let session = Session::open(&autzen, SessionOptions::default()).unwrap();
    let camera = session.framing_camera(60.0, 16.0 / 9.0);
    // Every node: the session read only the root page of the hierarchy.
    let all = pointao::dataset::Dataset::open(&autzen).unwrap();
    for node in &all.nodes {
        for p in all.world_positions(node).unwrap() {
            let (px, _, _) = camera.project(DVec3::from(p), 1600, 900).expect("in front of the camera");
            assert!((0.0..=1600.0).contains(&px[0]) && (0.0..=900.0).contains(&px[1]), "{p:?} at {px:?}");
        }
    }
}

/// Two neighbouring levels: a coarse node P (spacing 0.4 m) over an 8 m cube,
/// drawn with its child C (0.2 m) in its upper octant, the points on a plane
/// facing the camera; C holds every 0.2 m grid point that is not P's. The
/// measure: per pixel column of a band of rows inside C's octant, the covered
/// fraction (fill off, so only the splats count), left of the boundary
/// (P alone) and right of it (P and C). Without seams both sides are
/// covered alike, and a point of P takes C's size inside C's octant and
/// P's outside.
#[test]
fn both_splat_paths_size_points_by_the_deepest_level_drawn_at_their_place() {
    let (p_min, c_min) = (UTM, UTM + DVec3::splat(4.0));
    let (s_p, s_c) = (0.4, 0.2);
    let camera = Camera::new(UTM + DVec3::new(4.0, 4.5 - 20.0, 4.0), UTM + DVec3::new(4.0, 4.5, 4.0), 50.0);
    let size = (256u32, 192u32);
    let at = |x: f64, z: f64| DVec3::new(x, 4.5, z);
    let p_points: Vec<DVec3> =
        (0..=20).flat_map(|i| (0..=20).map(move |k| at(f64::from(i) * s_p, f64::from(k) * s_p))).collect();
    let c_points: Vec<DVec3> = (0..=20)
        .flat_map(|a| (0..=20).map(move |b| (a, b)))
        .filter(|(a, b)| a % 2 == 1 || b % 2 == 1)
        .map(|(a, b)| at(4.0 + f64::from(a) * s_c, 4.0 + f64::from(b) * s_c))
        .collect();
    let ctx = gpu_context();
    let draw = |p: &[DVec3], c: &[DVec3], splat: SplatMode| {
        let mut renderer = Renderer::new(ctx, size.0, size.1);
        let upload = |points: &[DVec3], origin: DVec3| {
            let v: Vec<PointVertex> = points
                .iter()
                .map(|q| PointVertex::new((UTM + *q - origin).as_vec3().to_array(), [90, 160, 200, 255]))
                .collect();
            renderer.upload(ctx, &v)
        };
        let (p_node, c_node) = (upload(p, p_min), upload(c, c_min));
        let mut children = [NO_CHILD; 8];
        children[7] = 1;
        // As a session draws them: P's own spacing, its child C in octant 7.
        let items = [
            DrawItem::new(&p_node, p_min, camera.eye, s_p).with_children(
                (p_min, p_min + DVec3::splat(8.0)),
                camera.eye,
                s_p,
                children,
            ),
            DrawItem::new(&c_node, c_min, camera.eye, s_c).with_children(
                (c_min, c_min + DVec3::splat(4.0)),
                camera.eye,
                s_c,
                [NO_CHILD; 8],
            ),
        ];
        let params = FrameParams { fill: false, ..FrameParams::new(&camera, size.0, size.1).with_splat(splat) };
        renderer.render(ctx, &params, &items).unwrap();
        renderer.read_linear_depth(ctx).unwrap()
    };
    let px = |x: f64, z: f64| camera.project(UTM + at(x, z), size.0, size.1).unwrap().0;
    let proj_scale = f64::from(size.1) / (2.0 * (camera.fov_y / 2.0).tan());
    for splat in [SplatMode::Quad, SplatMode::Compute] {
        let depth = draw(&p_points, &c_points, splat);
        // Rows of z in [4.6, 7.4] (C's octant); columns left (x 0.6–3.4) and right (4.6–7.4) of the boundary.
        let (top, bottom) = (px(0.0, 7.4)[1].ceil() as u32, px(0.0, 4.6)[1].floor() as u32);
        let band = |x0: f64, x1: f64| {
            let (l, r) = (px(x0, 5.0)[0].ceil() as u32, px(x1, 5.0)[0].floor() as u32);
            let columns: Vec<f64> = (l..r)
                .map(|x| {
                    let covered = (top..bottom).filter(|&y| depth[(y * size.0 + x) as usize] > 0.0).count();
                    covered as f64 / f64::from(bottom - top)
                })
                .collect();
            (columns.iter().sum::<f64>() / columns.len() as f64, columns.iter().copied().fold(1.0, f64::min))
        };
        let (left, left_min) = band(0.6, 3.4);
        let (right, right_min) = band(4.6, 7.4);
        eprintln!(
            "{splat:?}: covered left {left:.3} (min column {left_min:.3}), right {right:.3} (min {right_min:.3})"
        );
        assert!(left_min > 0.95 && right_min > 0.95, "{splat:?}: a column with holes: {left_min} | {right_min}");
        assert!((left - right).abs() < 0.03, "{splat:?}: the density changes at the boundary: {left} | {right}");

        // One point of P in C's octant takes C's size; one outside keeps P's.
        let far_in_c = at(7.0, 7.0);
        for (p, spacing) in [(at(5.0, 5.0), s_c), (at(1.0, 1.0), s_p)] {
            let depth = draw(&[p], &[far_in_c], splat);
            let (centre, _, distance) = camera.project(UTM + p, size.0, size.1).unwrap();
            let r = 0.5 * 1.5 * spacing * proj_scale / distance;
            let near = |x: u32, y: u32| (f64::from(x) + 0.5 - centre[0]).hypot(f64::from(y) + 0.5 - centre[1]);
            let pixels = || (0..size.1).flat_map(|y| (0..size.0).map(move |x| (x, y)));
            let covered =
                pixels().filter(|&(x, y)| near(x, y) < r + 3.0 && depth[(y * size.0 + x) as usize] > 0.0).count();
            let expected = pixels().filter(|&(x, y)| near(x, y) <= r).count();
            assert!(
                covered.abs_diff(expected) <= expected / 5 + 2,
                "{splat:?}: P's point at {p}: {covered} px, a splat of spacing {spacing} covers {expected}"
            );
        }
    }
}
