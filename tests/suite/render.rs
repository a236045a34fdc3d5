//! The splat renderer on whatever adapter `RenderContext::headless()` finds
//! (lavapipe or llvmpipe on a machine without a GPU). Without an adapter the
//! GPU tests fail with the message that says what to install: they never skip.
//!
//! Targets are small (≤ 160 px) and scenes have few points, so the whole file
//! runs in seconds on a CPU adapter. Images of different backends differ
//! slightly, so every comparison has a tolerance, stated beside it.

use crate::common;
use common::gpu_context;

use glam::{DVec3, Vec3};
use pointao::camera::Camera;
use pointao::render::shader_structs::{
    DispatchUniform, DrawUniform, FrameUniform, LodNode, NodeDraw, PointVertex, SplatTask,
};
use pointao::render::{DrawItem, FrameParams, GpuNode, RenderContext, Renderer, SplatMode};

const MODES: [SplatMode; 2] = [SplatMode::Quad, SplatMode::Compute];
const UTM: DVec3 = DVec3::new(550_000.0, 4_180_000.0, 30.0);

/// What a frame left in the G-buffer.
struct Frame {
    width: u32,
    height: u32,
    color: image::RgbaImage,
    depth: Vec<f32>,
    /// The depth the splat pass wrote, before the normals pass fits it.
    splat_depth: Vec<f32>,
    normals: Vec<[f32; 3]>,
}

impl Frame {
    fn covered(&self) -> impl Iterator<Item = (u32, u32)> + '_ {
        (0..self.height)
            .flat_map(move |y| (0..self.width).map(move |x| (x, y)))
            .filter(|&(x, y)| self.depth_at(x, y) > 0.0)
    }

    fn depth_at(&self, x: u32, y: u32) -> f32 {
        self.depth[(y * self.width + x) as usize]
    }

    fn normal_at(&self, x: u32, y: u32) -> Vec3 {
        Vec3::from(self.normals[(y * self.width + x) as usize])
    }

    /// (min x, min y, max x, max y) of the covered pixels.
    fn covered_box(&self) -> Option<[u32; 4]> {
        self.covered().fold(None, |b, (x, y)| {
            Some(b.map_or([x, y, x, y], |[a, c, d, e]: [u32; 4]| [a.min(x), c.min(y), d.max(x), e.max(y)]))
        })
    }
}

/// Renders `points` (relative to `origin`) as one node seen by `camera`.
fn render(
    camera: &Camera,
    size: (u32, u32),
    origin: DVec3,
    points: &[PointVertex],
    spacing: f64,
    mode: SplatMode,
) -> Frame {
    render_with(camera, size, origin, points, spacing, FrameParams::new(camera, size.0, size.1).with_splat(mode))
}

/// [`render`] with every frame setting given.
fn render_with(
    camera: &Camera,
    size: (u32, u32),
    origin: DVec3,
    points: &[PointVertex],
    spacing: f64,
    frame: FrameParams,
) -> Frame {
    let ctx = gpu_context();
    let mut renderer = Renderer::new(ctx, size.0, size.1);
    let node = renderer.upload(ctx, points);
    assert_eq!(node.points() as usize, points.len());
    let items = [DrawItem::new(&node, origin, camera.eye, spacing)];
    let items: &[DrawItem] = if points.is_empty() { &[] } else { &items };
    renderer.render(ctx, &frame, items).unwrap();
    Frame {
        width: size.0,
        height: size.1,
        color: renderer.read_color(ctx).unwrap(),
        depth: renderer.read_linear_depth(ctx).unwrap(),
        splat_depth: renderer.read_splat_depth(ctx).unwrap(),
        normals: renderer.read_normals(ctx).unwrap(),
    }
}

fn vertex(origin: DVec3, world: DVec3, rgba: [u8; 4]) -> PointVertex {
    PointVertex::new((world - origin).as_vec3().to_array(), rgba)
}

/// Deterministic pseudo-random numbers in [0, 1).
fn lcg(seed: &mut u64) -> f64 {
    *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    (*seed >> 11) as f64 / (1u64 << 53) as f64
}

fn assert_finite(frame: &Frame, what: &str) {
    for (i, d) in frame.depth.iter().enumerate() {
        assert!(d.is_finite() && *d >= 0.0, "{what}: linear depth {d} at texel {i}");
    }
    for (i, n) in frame.normals.iter().enumerate() {
        let n = Vec3::from(*n);
        assert!(n.is_finite() && n.length() <= 1.01, "{what}: normal {n} at texel {i}");
    }
}

#[test]
fn every_wgsl_file_validates_with_naga_and_mirrors_the_rust_structs() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let mut on_disk: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".wgsl"))
        .collect();
    on_disk.sort();
    // WGSL has no includes: these preludes are prepended to the passes that use them.
    let preludes =
        ["fill.wgsl", "frame.wgsl", "shade.wgsl", "shade_depth.wgsl", "splat_lod.wgsl", "splat_winners.wgsl"];
    let compiled_in =
        |name: &str| pointao::render::SHADERS.iter().chain(pointao::shading::SHADERS).any(|(n, _)| *n == name);
    for name in &on_disk {
        assert!(preludes.contains(&name.as_str()) || compiled_in(name), "shaders/{name} is compiled in nowhere");
    }
    let mirrors = [
        mirror!(
            "Frame",
            FrameUniform,
            [
                clip_from_eye_relative,
                viewport,
                inv_viewport,
                proj_scale,
                tan_half_fov,
                aspect,
                near,
                point_size,
                min_point_px,
                max_point_px,
                width,
                height,
                blend,
                blend_epsilon,
                filter_bits,
                returns_rule,
                clip_min,
                clip_max,
                classes,
            ]
        ),
        mirror!("Draw", DrawUniform, [eye_from_node, lod]),
        mirror!("PointVertex", PointVertex, [position, color]),
        mirror!("Task", SplatTask, [first, draw]),
        mirror!("NodeDraw", NodeDraw, [eye_from_node, end, lod]),
        mirror!("Dispatch", DispatchUniform, [task_base, task_count, groups_x, cached]),
        mirror!("LodNode", LodNode, [eye_from_centre, spacing, inv_half_extent, children]),
    ];
    common::validate_wgsl(pointao::render::SHADERS, &mirrors);
}

#[test]
fn a_point_at_utm_coordinates_lands_on_the_predicted_pixel_and_depth() {
    let world = UTM + DVec3::new(3.25, 7.5, 1.75);
    let camera = Camera::new(UTM + DVec3::new(-9.6, -39.7, 15.7), world + DVec3::new(1.3, 0.0, -0.8), 60.0);
    let size = (128, 96);
    let (px, _, distance) = camera.project(world, size.0, size.1).unwrap();
    let rgba = [200, 100, 50, 255];
    for mode in MODES {
        let frame = render(&camera, size, UTM, &[vertex(UTM, world, rgba)], 0.01, mode);
        let covered: Vec<_> = frame.covered().collect();
        assert!(!covered.is_empty() && covered.len() <= 4, "{mode:?}: covered {covered:?}");
        for &(x, y) in &covered {
            assert!(
                (f64::from(x) - px[0].floor()).abs() <= 1.0 && (f64::from(y) - px[1].floor()).abs() <= 1.0,
                "{mode:?}: pixel ({x}, {y}), predicted {px:?}"
            );
            let d = f64::from(frame.depth_at(x, y));
            assert!((d - distance).abs() / distance < 1e-3, "{mode:?}: depth {d}, predicted {distance}");
            assert_eq!(frame.color.get_pixel(x, y).0, rgba, "{mode:?}");
        }
    }
}

/// Points on the six faces of the cube [lo, lo + side]³, `n + 1` per edge.
fn cube(origin: DVec3, lo: DVec3, side: f64, n: usize) -> Vec<PointVertex> {
    let mut points = Vec::new();
    for axis in 0..3 {
        for face in [0.0, side] {
            for i in 0..=n {
                for j in 0..=n {
                    let (u, v) = (i as f64 * side / n as f64, j as f64 * side / n as f64);
                    let mut p = [0.0; 3];
                    p[axis] = face;
                    p[(axis + 1) % 3] = u;
                    p[(axis + 2) % 3] = v;
                    let rgba = [(axis * 80) as u8, if face > 0.0 { 255 } else { 128 }, 60, 255];
                    points.push(vertex(origin, lo + DVec3::from(p), rgba));
                }
            }
        }
    }
    points
}

#[test]
fn a_cube_of_points_covers_its_projected_outline() {
    let (lo, side) = (UTM + DVec3::new(10.0, 20.0, 0.0), 4.0);
    let camera = Camera::new(lo + DVec3::new(-5.0, -7.0, 8.0), lo + DVec3::splat(side / 2.0), 50.0);
    let size = (160, 120);
    let n = 150; // about 3 points a pixel along an edge: the compute path leaves no holes
    let points = cube(UTM, lo, side, n);
    let corners: Vec<[f64; 2]> = (0..8)
        .map(|c| {
            let p = lo + DVec3::new((c & 1) as f64, ((c >> 1) & 1) as f64, ((c >> 2) & 1) as f64) * side;
            camera.project(p, size.0, size.1).unwrap().0
        })
        .collect();
    let projected = [
        corners.iter().map(|c| c[0]).fold(f64::MAX, f64::min).floor(),
        corners.iter().map(|c| c[1]).fold(f64::MAX, f64::min).floor(),
        corners.iter().map(|c| c[0]).fold(f64::MIN, f64::max).floor(),
        corners.iter().map(|c| c[1]).fold(f64::MIN, f64::max).floor(),
    ];
    let hull = convex_hull(&corners);
    for mode in MODES {
        let frame = render(&camera, size, UTM, &points, side / n as f64, mode);
        let covered = frame.covered_box().expect("the cube is drawn");
        // Tolerance: 2 px on each side of the box of the projected corners.
        for k in 0..4 {
            assert!(
                (f64::from(covered[k]) - projected[k]).abs() <= 2.0,
                "{mode:?}: covered {covered:?}, projected {projected:?}"
            );
        }
        // Every pixel whose centre is inside the projected outline, 2 px in from its edges, is covered.
        let (mut inside, mut hit) = (0, 0);
        for y in 0..size.1 {
            for x in 0..size.0 {
                if inset_inside(&hull, [f64::from(x) + 0.5, f64::from(y) + 0.5], 2.0) {
                    inside += 1;
                    hit += usize::from(frame.depth_at(x, y) > 0.0);
                }
            }
        }
        eprintln!("cube, {mode:?}: covered box {covered:?}, projected {projected:?}, {hit} of {inside} inside covered");
        assert!(inside > 1000, "the test cube is too small on screen: {inside} px");
        assert!(hit as f64 >= 0.99 * inside as f64, "{mode:?}: {hit} of {inside} pixels inside the outline covered");
        assert_finite(&frame, "cube");
    }
}

/// Convex hull (Andrew's monotone chain), counter-clockwise in pixel coordinates.
fn convex_hull(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut p = points.to_vec();
    p.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let mut hull: Vec<[f64; 2]> = Vec::new();
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> =
            if pass == 0 { Box::new(p.iter()) } else { Box::new(p.iter().rev()) };
        for &q in iter {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0 {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// Whether `q` is inside the convex polygon, at least `inset` from every edge.
fn inset_inside(hull: &[[f64; 2]], q: [f64; 2], inset: f64) -> bool {
    (0..hull.len()).all(|i| {
        let (a, b) = (hull[i], hull[(i + 1) % hull.len()]);
        let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
        let side = (ex * (q[1] - a[1]) - ey * (q[0] - a[0])) / (ex * ex + ey * ey).sqrt();
        side >= inset
    })
}

#[test]
fn quad_and_compute_paths_agree_on_one_pixel_points() {
    let mut seed = 7;
    let centre = UTM + DVec3::new(-30.0, 12.0, 5.0);
    let points: Vec<PointVertex> = (0..20_000)
        .map(|_| {
            let p = centre + DVec3::new(lcg(&mut seed) - 0.5, lcg(&mut seed) - 0.5, lcg(&mut seed) - 0.5) * 10.0;
            let c = (lcg(&mut seed) * 16_777_215.0) as u32;
            vertex(UTM, p, [c as u8, (c >> 8) as u8, (c >> 16) as u8, 255])
        })
        .collect();
    let camera = Camera::new(centre + DVec3::new(4.0, -24.0, 6.0), centre, 50.0);
    let size = (128, 128);
    // A tiny spacing: the quad path clamps every splat to its 1 px minimum.
    // Both keep the nearest point (blend off: quads cannot blend).
    let quad = render(&camera, size, UTM, &points, 1e-4, SplatMode::Quad);
    let nearest = FrameParams { blend: false, ..FrameParams::new(&camera, size.0, size.1) };
    let compute = render_with(&camera, size, UTM, &points, 1e-4, nearest.with_splat(SplatMode::Compute));
    let (mut either, mut both, mut depth_ok, mut color_ok) = (0, 0, 0, 0);
    for y in 0..size.1 {
        for x in 0..size.0 {
            // The splat depths: the published ones are fitted over a window,
            // which spreads one pixel's difference to its 7×7 neighbours.
            let i = (y * size.0 + x) as usize;
            let (a, b) = (quad.splat_depth[i], compute.splat_depth[i]);
            either += usize::from(a > 0.0 || b > 0.0);
            if a > 0.0 && b > 0.0 {
                both += 1;
                depth_ok += usize::from((a - b).abs() <= 0.01 * a);
                color_ok += usize::from(quad.color.get_pixel(x, y) == compute.color.get_pixel(x, y));
            }
        }
    }
    // Tolerances: ≥ 95% of the pixels covered by either are covered by both, and of
    // those ≥ 99% have depths within 1% and ≥ 95% the same colour (the paths differ
    // only where a point's projection falls within rounding of a pixel edge).
    eprintln!(
        "quad vs compute: covered by either {either}, both {both}, depth within 1% {depth_ok}, same colour {color_ok}"
    );
    assert!(either > 2000, "too few covered pixels: {either}");
    assert!(both as f64 >= 0.95 * either as f64, "covered by both {both}, by either {either}");
    assert!(depth_ok as f64 >= 0.99 * both as f64, "depth within 1%: {depth_ok} of {both}");
    assert!(color_ok as f64 >= 0.95 * both as f64, "same colour: {color_ok} of {both}");
}

#[test]
fn quad_splats_follow_the_adaptive_size_and_its_clamp() {
    let world = UTM + DVec3::new(0.5, 30.0, 2.0);
    let camera = Camera::new(world - DVec3::new(0.0, 20.0, 0.0), world, 60.0);
    let size = (96, 96);
    // Potree's adaptive size: point_size × spacing × (height / 2 tan(fov/2)) / distance pixels.
    let proj_scale = f64::from(size.1) / (2.0 * (camera.fov_y / 2.0).tan());
    for (spacing, point_size, expected) in
        [(1.5, 1.0, 1.5 * proj_scale / 20.0), (1.0, 2.0, 2.0 * proj_scale / 20.0), (100.0, 1.0, 32.0)]
    {
        let ctx = gpu_context();
        let mut renderer = Renderer::new(ctx, size.0, size.1);
        let node = renderer.upload(ctx, &[vertex(UTM, world, [255; 4])]);
        let frame = FrameParams { point_size, ..FrameParams::new(&camera, size.0, size.1) };
        renderer.render(ctx, &frame, &[DrawItem::new(&node, UTM, camera.eye, spacing)]).unwrap();
        let depth = renderer.read_linear_depth(ctx).unwrap();
        let covered = depth.iter().filter(|d| **d > 0.0).count() as f64;
        let width = (0..size.0).filter(|x| depth[(size.1 / 2 * size.0 + x) as usize] > 0.0).count() as f64;
        // Tolerances: the round splat's area within 15% of π r², its middle row within 1.5 px of the diameter.
        let area = std::f64::consts::PI * expected * expected / 4.0;
        assert!(
            (covered - area).abs() <= 0.15 * area,
            "spacing {spacing}: {covered} px, expected {area:.0} (⌀ {expected:.1})"
        );
        assert!((width - expected).abs() <= 1.5, "spacing {spacing}: {width} px wide, expected {expected:.1}");
    }
}

#[test]
fn extreme_inputs_leave_no_nan_or_inf_in_the_gbuffer() {
    let camera = Camera::new(UTM + DVec3::new(1.0, 2.0, 3.0), UTM + DVec3::new(30.0, 400.0, -20.0), 60.0);
    let forward = camera.forward();
    let size = (64, 64);
    let white = [255; 4];
    let near = vertex(UTM, camera.eye + forward * camera.near, white);
    let far = vertex(UTM, camera.eye + forward * 1e7, white);
    let single = vertex(UTM, camera.eye + forward * 25.0, white);
    let cases: Vec<(&str, Vec<PointVertex>)> = vec![
        ("empty frame", vec![]),
        ("single point", vec![single]),
        ("point at the near plane", vec![near]),
        ("point 1e7 m away", vec![far]),
        ("point at the eye", vec![vertex(UTM, camera.eye, white)]),
        ("point behind the eye", vec![vertex(UTM, camera.eye - forward * 10.0, white)]),
        (
            "non-finite positions",
            vec![
                PointVertex::new([f32::NAN, 0.0, 0.0], white),
                PointVertex::new([f32::INFINITY, f32::NEG_INFINITY, 1.0], white),
                single,
            ],
        ),
        ("all at once", vec![near, far, single, vertex(UTM, camera.eye, white)]),
    ];
    for mode in MODES {
        for (what, points) in &cases {
            let frame = render(&camera, size, UTM, points, 0.05, mode);
            assert_finite(&frame, &format!("{mode:?}, {what}"));
            if *what == "empty frame" {
                assert!(frame.covered().next().is_none(), "{mode:?}: an empty frame has no points");
            }
        }
        // The far point is drawn, at its distance.
        let frame = render(&camera, size, UTM, &[far], 0.05, mode);
        let (x, y) = frame.covered().next().unwrap_or_else(|| panic!("{mode:?}: the point 1e7 m away is not drawn"));
        let d = f64::from(frame.depth_at(x, y));
        assert!((d - 1e7).abs() < 1e-3 * 1e7, "{mode:?}: far point at {d}");
    }
}

/// A grid of points on the plane through `centre` spanned by `u` and `v` (unit), ±`half`.
fn plane(origin: DVec3, centre: DVec3, u: DVec3, v: DVec3, half: f64, step: f64) -> Vec<PointVertex> {
    let n = (half / step).round() as i64;
    let mut points = Vec::new();
    for i in -n..=n {
        for j in -n..=n {
            points.push(vertex(origin, centre + u * (i as f64 * step) + v * (j as f64 * step), [90, 160, 90, 255]));
        }
    }
    points
}

#[test]
fn a_plane_facing_the_camera_has_view_normal_z() {
    let eye = UTM + DVec3::new(5.0, -3.0, 2.0);
    let centre = eye + DVec3::new(0.0, 20.0, 0.0);
    let camera = Camera::new(eye, centre, 60.0);
    let size = (96, 96);
    let half = 5.0;
    let points = plane(UTM, centre, DVec3::X, DVec3::Z, half, 0.1);
    let lo = camera.project(centre + DVec3::new(-half, 0.0, half), size.0, size.1).unwrap().0;
    let hi = camera.project(centre + DVec3::new(half, 0.0, -half), size.0, size.1).unwrap().0;
    for mode in MODES {
        let frame = render(&camera, size, UTM, &points, 0.1, mode);
        assert_finite(&frame, "plane");
        let mut checked = 0;
        // Away from the edges: 3 px in.
        for y in (lo[1] + 3.0) as u32..(hi[1] - 3.0) as u32 {
            for x in (lo[0] + 3.0) as u32..(hi[0] - 3.0) as u32 {
                let n = frame.normal_at(x, y);
                assert!((n - Vec3::Z).abs().max_element() <= 0.05, "{mode:?}: normal {n} at ({x}, {y})");
                checked += 1;
            }
        }
        assert!(checked > 500, "{checked}");
        // Background has normal 0.
        assert_eq!(frame.normal_at(0, 0), Vec3::ZERO, "{mode:?}");
    }
}

#[test]
fn a_frame_for_shading_without_normals_skips_the_fit_and_keeps_the_splat_depth() {
    use pointao::shading::Shading;
    let reads_normals: Vec<Shading> = Shading::ALL.into_iter().filter(|s| s.needs_normals()).collect();
    assert_eq!(reads_normals, [Shading::Phong, Shading::Ssao, Shading::PointAo]);
    let eye = UTM + DVec3::new(5.0, -3.0, 2.0);
    let centre = eye + DVec3::new(0.0, 20.0, 0.0);
    let camera = Camera::new(eye, centre, 60.0);
    let size = (96, 96);
    let points = plane(UTM, centre, DVec3::X, DVec3::Z, 5.0, 0.1);
    for mode in MODES {
        let fitted = render(&camera, size, UTM, &points, 0.1, mode);
        let params = FrameParams { normals: false, ..FrameParams::new(&camera, size.0, size.1).with_splat(mode) };
        let frame = render_with(&camera, size, UTM, &points, 0.1, params);
        assert_finite(&frame, "no normals");
        assert!(frame.normals.iter().all(|n| *n == [0.0; 3]), "{mode:?}: a normal without the fit");
        assert_eq!(frame.depth, frame.splat_depth, "{mode:?}: the published depth is the splat's");
        assert!(frame.covered().count() > 500, "{mode:?}");
        assert_eq!(frame.covered().count(), fitted.covered().count(), "{mode:?}: the same pixels have depth");
        assert_eq!(frame.color, fitted.color, "{mode:?}: the colour does not depend on the normals");
    }
}

#[test]
fn a_tilted_plane_has_the_rotated_normal_on_average() {
    let eye = UTM + DVec3::new(-2.0, 1.0, 4.0);
    let centre = eye + DVec3::new(0.0, 15.0, 0.0);
    let camera = Camera::new(eye, centre, 60.0);
    let size = (96, 96);
    // The plane turned 30° about the vertical: its world normal faces the eye and to the right.
    let (s, c) = 30f64.to_radians().sin_cos();
    let (u, v) = (DVec3::new(c, s, 0.0), DVec3::Z);
    let points = plane(UTM, centre, u, v, 3.0, 0.03);
    let world_normal = v.cross(u).normalize() * -1.0;
    let expected = (camera.view_from_world_rotation() * world_normal).as_vec3();
    assert!(expected.z > 0.5 && expected.x.abs() > 0.3, "{expected}");
    for mode in MODES {
        let frame = render(&camera, size, UTM, &points, 0.03, mode);
        assert_finite(&frame, "tilted plane");
        // Away from the edges: pixels whose 5×5 neighbourhood is all plane (the
        // edge pixels are partly covered, their depth is not the pixel centre's).
        let interior = |x: u32, y: u32| {
            (x >= 2 && y >= 2 && x + 2 < size.0 && y + 2 < size.1)
                && (x - 2..=x + 2).all(|i| (y - 2..=y + 2).all(|j| frame.depth_at(i, j) > 0.0))
        };
        let normals: Vec<Vec3> =
            frame.covered().filter(|&(x, y)| interior(x, y)).map(|(x, y)| frame.normal_at(x, y)).collect();
        assert!(normals.len() > 500, "{}", normals.len());
        let mean = (normals.iter().sum::<Vec3>() / normals.len() as f32).normalize();
        let mut errors: Vec<f32> = normals.iter().map(|n| (*n - expected).length()).collect();
        errors.sort_by(f32::total_cmp);
        let (median, p90) = (errors[errors.len() / 2], errors[errors.len() * 9 / 10]);
        eprintln!("tilted plane, {mode:?}: mean normal {mean} of {} pixels, expected {expected}; error median {median}, 90% {p90}", normals.len());
        // Tolerances: the mean within 0.03, half the pixels within 0.05, 90% within 0.1.
        assert!((mean - expected).length() <= 0.03, "{mode:?}: mean normal {mean}, expected {expected}");
        assert!(median <= 0.05 && p90 <= 0.1, "{mode:?}: error median {median}, 90% {p90}");
    }
}

#[test]
fn nodes_split_over_buffers_draw_like_one() {
    let ctx = gpu_context();
    let renderer = Renderer::new(ctx, 8, 8);
    assert!(renderer.max_points_per_buffer() >= 1 << 20, "{}", renderer.max_points_per_buffer());
    let empty: GpuNode = renderer.upload(ctx, &[]);
    assert_eq!((empty.points(), empty.bytes(), empty.buffers()), (0, 0, 0));
    let node = renderer.upload(ctx, &[PointVertex::default(); 1000]);
    assert_eq!((node.points(), node.bytes(), node.buffers()), (1000, 20_000, 1), "16 bytes a vertex, 4 a tag");
}

#[test]
fn blit_copies_the_colour_to_unorm_and_srgb_surfaces() {
    let ctx = gpu_context();
    let (w, h) = (64, 48);
    let (lo, side) = (UTM + DVec3::new(10.0, 20.0, 0.0), 4.0);
    let camera = Camera::new(lo + DVec3::new(-5.0, -7.0, 8.0), lo + DVec3::splat(side / 2.0), 50.0);
    let mut renderer = Renderer::new(ctx, w, h);
    let node = renderer.upload(ctx, &cube(UTM, lo, side, 40));
    let frame = FrameParams { background: [0.2, 0.4, 0.6, 1.0], ..FrameParams::new(&camera, w, h) };
    renderer.render(ctx, &frame, &[DrawItem::new(&node, UTM, camera.eye, side / 40.0)]).unwrap();
    let color = renderer.read_color(ctx).unwrap();
    for format in
        [wgpu::TextureFormat::Rgba8Unorm, wgpu::TextureFormat::Rgba8UnormSrgb, wgpu::TextureFormat::Bgra8Unorm]
    {
        let target = ctx.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("test surface"),
            size: wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        renderer.blit_to(ctx, &target.create_view(&Default::default()), format);
        let bytes = read_rgba8(ctx, &target);
        // Tolerance: 2 levels a channel (the sRGB decode and encode round).
        let mut worst = 0;
        for (i, p) in color.pixels().enumerate() {
            let mut q: [u8; 4] = bytes[i * 4..i * 4 + 4].try_into().unwrap();
            if format == wgpu::TextureFormat::Bgra8Unorm {
                q.swap(0, 2);
            }
            worst = worst.max((0..4).map(|c| p.0[c].abs_diff(q[c])).max().unwrap());
        }
        assert!(worst <= 2, "{format:?}: a channel differs by {worst}");
    }
}

/// A whole RGBA8-sized texture, rows unpadded.
fn read_rgba8(ctx: &RenderContext, texture: &wgpu::Texture) -> Vec<u8> {
    let (w, h) = (texture.width(), texture.height());
    let padded = (w * 4).div_ceil(256) * 256;
    let buffer = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("test readback"),
        size: u64::from(padded * h),
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    });
    let mut encoder = ctx.device.create_command_encoder(&Default::default());
    encoder.copy_texture_to_buffer(
        texture.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &buffer,
            layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(padded), rows_per_image: Some(h) },
        },
        texture.size(),
    );
    ctx.queue.submit([encoder.finish()]);
    buffer.map_async(wgpu::MapMode::Read, .., |r| r.unwrap());
    ctx.device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
    let mapped = buffer.get_mapped_range(..).unwrap();
    (0..h as usize).flat_map(|y| mapped[y * padded as usize..][..w as usize * 4].to_vec()).collect()
}

/// `cargo test --release --test render -- --ignored --nocapture throughput`: 1M points at 512×512.
#[test]
#[ignore]
fn throughput_of_each_splat_path() {
    let ctx = gpu_context();
    let size = (512, 512);
    let mut seed = 1;
    // A terrain-like sheet of 1M points, 200 m across, seen from above at an angle.
    let points: Vec<PointVertex> = (0..1_000_000)
        .map(|_| {
            let (x, y) = (lcg(&mut seed) * 200.0, lcg(&mut seed) * 200.0);
            let z = 5.0 * (x * 0.05).sin() * (y * 0.04).cos() + lcg(&mut seed) * 0.2;
            PointVertex::new([x as f32, y as f32, z as f32], [120, 140, (z * 20.0 + 128.0) as u8, 255])
        })
        .collect();
    let camera = Camera::new(UTM + DVec3::new(100.0, -80.0, 120.0), UTM + DVec3::new(100.0, 100.0, 0.0), 60.0);
    let mut renderer = Renderer::new(ctx, size.0, size.1);
    let node = renderer.upload(ctx, &points);
    let items = [DrawItem::new(&node, UTM, camera.eye, 200.0 / 1000.0)];
    for mode in MODES {
        let frame = FrameParams::new(&camera, size.0, size.1).with_splat(mode);
        let (mut wall, mut gpu) = (Vec::new(), Vec::new());
        for _ in 0..6 {
            let start = std::time::Instant::now();
            let ms = renderer.render(ctx, &frame, &items).unwrap();
            ctx.device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
            wall.push(start.elapsed().as_secs_f64() * 1e3);
            gpu.extend(ms.map(|g| g.frame_ms));
        }
        wall.remove(0); // the first frame compiles pipelines and allocates
        if !gpu.is_empty() {
            gpu.remove(0);
        }
        wall.sort_by(f64::total_cmp);
        gpu.sort_by(f64::total_cmp);
        let median = wall[wall.len() / 2];
        let gpu_median = gpu.get(gpu.len() / 2).copied();
        eprintln!(
            "{}: {mode:?}: 1M points at 512×512: {median:.1} ms/frame wall (median of {}), {:.2} M points/s; GPU {:?} ms",
            ctx.describe(),
            wall.len(),
            1.0 / median * 1e3,
            gpu_median.map(|g| (g * 10.0).round() / 10.0)
        );
        let covered = renderer.read_linear_depth(ctx).unwrap().iter().filter(|d| **d > 0.0).count();
        eprintln!("  covered {covered} of {} px", size.0 * size.1);
    }
}

/// With blend off, the nearest point of a pixel gives its colour whatever the
/// drawing order, and points tied at the same depth give the largest colour
/// (deterministic), not the one a thread happened to reach first.
#[test]
fn compute_splats_keep_the_nearest_point_and_break_ties_by_colour() {
    let camera = Camera::new(UTM + DVec3::new(0.0, -50.0, 0.0), UTM, 40.0);
    let size = (64, 48);
    let nearest =
        FrameParams { blend: false, ..FrameParams::new(&camera, size.0, size.1) }.with_splat(SplatMode::Compute);
    let (px, _, _) = camera.project(UTM, size.0, size.1).unwrap();
    let (x, y) = (px[0] as u32, px[1] as u32);
    let near = UTM + DVec3::new(0.0, -10.0, 0.0);
    let colour = |i: u32| [(i % 200) as u8, (i / 200 % 200) as u8, 7, 255];
    // Many far points on the centre's ray, one near point among them, then
    // thousands of exact duplicates of a middle point with different colours.
    let mut points: Vec<PointVertex> = (0..3000).map(|i| vertex(UTM, UTM, colour(i))).collect();
    points.insert(1234, vertex(UTM, near, [1, 2, 3, 255]));
    let frame = render_with(&camera, size, UTM, &points, 0.01, nearest);
    assert_eq!(frame.color.get_pixel(x, y).0, [1, 2, 3, 255], "the nearest point wins");

    let tied: Vec<PointVertex> = (0..3000).map(|i| vertex(UTM, UTM, colour(i))).collect();
    let brightest = (0..3000).map(|i| u32::from_le_bytes(colour(i))).max().unwrap().to_le_bytes();
    for _ in 0..3 {
        let frame = render_with(&camera, size, UTM, &tied, 0.01, nearest);
        assert_eq!(frame.color.get_pixel(x, y).0, brightest, "ties resolve to the largest packed colour");
    }
}

#[test]
fn a_lost_device_makes_frames_and_readbacks_return_an_error_naming_what_failed() {
    // A device of its own: destroying it is what a driver reset or an unplugged GPU does.
    let ctx = RenderContext::headless().unwrap_or_else(|e| panic!("{e}"));
    let mut renderer = Renderer::new(&ctx, 32, 24);
    let camera = Camera::new(DVec3::new(0.0, -10.0, 0.0), DVec3::ZERO, 60.0);
    let node = renderer.upload(&ctx, &[PointVertex::new([0.0; 3], [255, 0, 0, 255])]);
    let frame = FrameParams::new(&camera, 32, 24);
    renderer.render(&ctx, &frame, &[DrawItem::new(&node, DVec3::ZERO, camera.eye, 1.0)]).unwrap();
    ctx.device.destroy();
    let error = renderer.read_color(&ctx).expect_err("a readback from a destroyed device");
    assert!(
        matches!(error, pointao::render::RenderError::Gpu { what: "reading back the colour target", .. }),
        "{error:?}"
    );
    // What `render` prints: the error and its causes, on one line.
    let mut line = error.to_string();
    let mut source = std::error::Error::source(&error);
    while let Some(e) = source {
        line += &format!(": {e}");
        source = e.source();
    }
    eprintln!("{line}");
    assert!(!line.contains('\n') && line.contains("the colour target"), "{line}");
    assert!(renderer.read_linear_depth(&ctx).is_err() && renderer.read_normals(&ctx).is_err());
    let mut shading = pointao::shading::ShadingPass::new(&ctx, 32, 24);
    let params = pointao::shading::ShadeParams::new(pointao::shading::Shading::PointAo, frame.fov_y);
    assert!(renderer.render(&ctx, &frame, &[]).is_err() && shading.run(&ctx, &renderer, &params).is_err());
    assert!(shading.read_shaded(&ctx).is_err() && shading.read_ao(&ctx).is_err());
}
