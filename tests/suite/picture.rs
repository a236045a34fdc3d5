//! The picture: the compute path's adaptive footprints and its
//! colour blend, on whatever adapter `RenderContext::headless()` finds
//! (lavapipe on a machine without a GPU). Small targets and few points, so
//! the file runs in seconds on a CPU adapter.

use crate::common;
use common::gpu_context;

use glam::DVec3;
use pointao::camera::Camera;
use pointao::render::holes::depth_hole_stats;
use pointao::render::{DrawItem, FrameParams, PointVertex, Renderer, SplatMode, NO_CHILD};

const UTM: DVec3 = DVec3::new(550_000.0, 4_180_000.0, 30.0);

/// What a frame left in the G-buffer.
struct Frame {
    width: u32,
    color: image::RgbaImage,
    depth: Vec<f32>,
}

impl Frame {
    fn depth_at(&self, x: u32, y: u32) -> f32 {
        self.depth[(y * self.width + x) as usize]
    }

    fn covered(&self) -> usize {
        self.depth.iter().filter(|d| **d > 0.0).count()
    }

    fn rgb(&self, x: u32, y: u32) -> [u8; 3] {
        let p = self.color.get_pixel(x, y).0;
        [p[0], p[1], p[2]]
    }
}

/// Renders `points` (world positions and colours) as one node of `spacing`.
fn render(camera: &Camera, size: (u32, u32), points: &[(DVec3, [u8; 4])], spacing: f64, frame: FrameParams) -> Frame {
    let ctx = gpu_context();
    let mut renderer = Renderer::new(ctx, size.0, size.1);
    let vertices: Vec<PointVertex> =
        points.iter().map(|(p, c)| PointVertex::new((*p - UTM).as_vec3().to_array(), *c)).collect();
    let node = renderer.upload(ctx, &vertices);
    renderer.render(ctx, &frame, &[DrawItem::new(&node, UTM, camera.eye, spacing)]).unwrap();
    Frame { width: size.0, color: renderer.read_color(ctx).unwrap(), depth: renderer.read_linear_depth(ctx).unwrap() }
}

/// Fill off: these tests measure what the splats themselves cover (tests/fill.rs tests the fill).
fn params(camera: &Camera, size: (u32, u32), splat: SplatMode) -> FrameParams {
    FrameParams { fill: false, ..FrameParams::new(camera, size.0, size.1).with_splat(splat) }
}

/// The pixels whose centres lie within `r` of `centre`, the footprint a round splat should cover.
fn disc_pixels(centre: [f64; 2], r: f64, size: (u32, u32)) -> usize {
    (0..size.1)
        .flat_map(|y| (0..size.0).map(move |x| (x, y)))
        .filter(|&(x, y)| (f64::from(x) + 0.5 - centre[0]).hypot(f64::from(y) + 0.5 - centre[1]) <= r)
        .count()
}

#[test]
fn a_single_point_covers_a_disc_of_its_adaptive_radius_like_the_quad() {
    let world = UTM + DVec3::new(0.3, 30.0, 2.0);
    let distance = 20.0;
    let camera = Camera::new(world - DVec3::new(0.0, distance, 0.0), world, 60.0);
    let size = (96, 96);
    let (centre, _, _) = camera.project(world, size.0, size.1).unwrap();
    let proj_scale = f64::from(size.1) / (2.0 * (camera.fov_y / 2.0).tan());
    for (spacing, point_size) in [(2.0, 1.5), (1.0, 2.0), (1.6, 1.0)] {
        let mut frames = Vec::new();
        for splat in [SplatMode::Quad, SplatMode::Compute] {
            let p = FrameParams { point_size, ..params(&camera, size, splat) };
            frames.push(render(&camera, size, &[(world, [200, 30, 40, 255])], spacing, p));
        }
        let (quad, compute) = (&frames[0], &frames[1]);
        // Potree's size: point_size × spacing × proj_scale / distance, a diameter in pixels.
        let radius = 0.5 * f64::from(point_size) * spacing * proj_scale / distance;
        let expected = disc_pixels(centre, radius, size);
        let inner = disc_pixels(centre, radius - 1.0, size);
        let outer = disc_pixels(centre, radius + 1.0, size);
        eprintln!(
            "spacing {spacing} × {point_size}: r {radius:.2} px, compute {}, quad {}, disc {expected}",
            compute.covered(),
            quad.covered()
        );
        assert!(expected > 20, "a splat of several pixels: {expected}");
        // The compute footprint is the disc: every pixel within r − 1 covered, none beyond r + 1.
        let within = |f: &Frame, r: f64| {
            (0..size.1).flat_map(|y| (0..size.0).map(move |x| (x, y))).all(|(x, y)| {
                let d = (f64::from(x) + 0.5 - centre[0]).hypot(f64::from(y) + 0.5 - centre[1]);
                (d <= r - 1.0) <= (f.depth_at(x, y) > 0.0) && (f.depth_at(x, y) > 0.0) <= (d <= r + 1.0)
            })
        };
        assert!(within(compute, radius), "compute: {} px, disc {inner}..{outer}", compute.covered());
        assert!(within(quad, radius), "quad: {} px, disc {inner}..{outer}", quad.covered());
        // The two paths differ only at the rim: at most the pixels between r − 1 and r + 1.
        let differ = (0..size.1)
            .flat_map(|y| (0..size.0).map(move |x| (x, y)))
            .filter(|&(x, y)| (quad.depth_at(x, y) > 0.0) != (compute.depth_at(x, y) > 0.0))
            .count();
        assert!(differ <= (outer - inner) / 4, "quad and compute differ at {differ} pixels");
        // Depth: the centre's view distance over the whole splat.
        for d in compute.depth.iter().filter(|d| **d > 0.0) {
            assert!((f64::from(*d) - distance).abs() < 1e-3 * distance, "depth {d}, expected {distance}");
        }
        assert_eq!(compute.rgb(centre[0] as u32, centre[1] as u32), [200, 30, 40]);
    }
}

#[test]
fn a_nearer_splat_occludes_a_farther_one_where_they_overlap() {
    let camera = Camera::new(UTM - DVec3::new(0.0, 40.0, 0.0), UTM, 50.0);
    let size = (96, 72);
    // Spacing 4 m: splats of 12 px (far, 40 m) and 15 px (near, 30 m), their
    // centres 8 px apart: they overlap in the middle.
    let far = (UTM + DVec3::new(2.0, 0.0, 0.0), [0, 0, 250, 255]);
    let near = (UTM + DVec3::new(-1.5, -10.0, 0.0), [250, 0, 0, 255]);
    for (splat, blend) in [(SplatMode::Compute, true), (SplatMode::Compute, false), (SplatMode::Quad, false)] {
        for order in [[far, near], [near, far]] {
            let p = FrameParams { blend, ..params(&camera, size, splat) };
            let frame = render(&camera, size, &order, 4.0, p);
            let (c_far, _, d_far) = camera.project(far.0, size.0, size.1).unwrap();
            let (c_near, _, d_near) = camera.project(near.0, size.0, size.1).unwrap();
            let mid = [((c_far[0] + c_near[0]) / 2.0) as u32, ((c_far[1] + c_near[1]) / 2.0) as u32];
            let what = format!("{splat:?}, blend {blend}");
            assert_eq!(frame.rgb(mid[0], mid[1]), [250, 0, 0], "{what}: the near splat where they overlap");
            let d = f64::from(frame.depth_at(mid[0], mid[1]));
            assert!((d - d_near).abs() < 1e-3 * d_near, "{what}: depth {d}, near {d_near}");
            // The far splat's own side stays far and blue.
            let right = [(c_far[0] + 0.45 * (c_far[0] - c_near[0])) as u32, c_far[1] as u32];
            assert_eq!(frame.rgb(right[0], right[1]), [0, 0, 250], "{what}: the far splat beside the near one");
            let d = f64::from(frame.depth_at(right[0], right[1]));
            assert!((d - d_far).abs() < 1e-3 * d_far, "{what}: depth {d}, far {d_far}");
        }
    }
}

#[test]
fn blend_averages_coplanar_points_and_leaves_out_a_point_beyond_epsilon() {
    let camera = Camera::new(UTM - DVec3::new(0.0, 50.0, 0.0), UTM, 40.0);
    let size = (64, 48);
    // Off the pixel grid's edges: a third of a pixel right and down of the centre.
    let at = UTM + DVec3::new(0.25, 0.0, -0.25);
    let (px, _, _) = camera.project(at, size.0, size.1).unwrap();
    let (x, y) = (px[0] as u32, px[1] as u32);
    // One-pixel splats: two layers at the same depth (0.1% apart: within ε =
    // 1%) and one 5% behind, all on the same ray.
    let on_ray = |d: f64| camera.eye + (at - camera.eye) * (1.0 + d);
    let a = (on_ray(0.0), [200, 0, 40, 255]);
    let b = (on_ray(0.001), [0, 100, 240, 255]);
    let behind = (on_ray(0.05), [255, 255, 255, 255]);
    let blended = params(&camera, size, SplatMode::Compute);
    assert!(blended.blend && blended.blend_epsilon == 0.01, "blend on within 1% by default");
    for order in [[a, b, behind], [behind, b, a]] {
        let frame = render(&camera, size, &order, 0.3, blended);
        assert_eq!(frame.rgb(x, y), [100, 50, 140], "the average of the two near layers, not the one behind");
    }
    // Only the layer behind: it is the nearest there and shows.
    let frame = render(&camera, size, &[behind], 0.3, blended);
    assert_eq!(frame.rgb(x, y), [255, 255, 255]);
    // Blend off: the nearest point alone (ties: the largest packed colour).
    let nearest = FrameParams { blend: false, ..blended };
    let frame = render(&camera, size, &[a, b, behind], 0.3, nearest);
    assert_eq!(frame.rgb(x, y), [200, 0, 40], "blend off keeps the nearest point's colour");
    // A wider ε takes the layer behind in too.
    let wide = FrameParams { blend_epsilon: 0.1, ..blended };
    let frame = render(&camera, size, &[a, b, behind], 0.3, wide);
    assert_eq!(frame.rgb(x, y), [152, 118, 178], "ε = 10% averages all three");
}

#[test]
fn blend_of_more_points_than_its_sums_hold_keeps_their_colour() {
    // 1,000 points on one ray within 0.1 % of one depth: 1,000 × 255 would
    // overflow the 16-bit sums, so only the first 256 blend (and the count
    // word's blue field must take the rest back out).
    let camera = Camera::new(UTM - DVec3::new(0.0, 50.0, 0.0), UTM, 40.0);
    let size = (32, 24);
    let at = UTM + DVec3::new(0.25, 0.0, -0.25);
    let (px, _, _) = camera.project(at, size.0, size.1).unwrap();
    let on_ray = |d: f64| camera.eye + (at - camera.eye) * (1.0 + d);
    let many: Vec<_> = (0..1000).map(|i| (on_ray(1e-6 * f64::from(i)), [250, 128, 255, 255])).collect();
    let frame = render(&camera, size, &many, 0.3, params(&camera, size, SplatMode::Compute));
    assert_eq!(frame.rgb(px[0] as u32, px[1] as u32), [250, 128, 255]);
}

/// `n` points on the ray through one pixel, coloured red, green and blue
/// (duplicates in a merged scan), rendered with the blend on: the pixel's
/// colour and each covered pixel's channel sum. `spread`: within 0.1 % of one
/// depth, the colours in turn; else all at one spot, the colours in thirds.
fn crowded_pixel(n: u32, spread: bool) -> ([u8; 3], Vec<u32>) {
    let camera = Camera::new(UTM - DVec3::new(0.0, 50.0, 0.0), UTM, 40.0);
    let size = (32, 24);
    let at = UTM + DVec3::new(0.25, 0.0, -0.25);
    let (px, _, _) = camera.project(at, size.0, size.1).unwrap();
    let on_ray = |d: f64| camera.eye + (at - camera.eye) * (1.0 + d);
    let primaries = [[255, 0, 0, 255], [0, 255, 0, 255], [0, 0, 255, 255]];
    let many: Vec<_> = (0..n)
        .map(|i| match spread {
            true => (on_ray(1e-3 * f64::from(i) / f64::from(n)), primaries[i as usize % 3]),
            false => (at, primaries[(3 * u64::from(i) / u64::from(n)) as usize]),
        })
        .collect();
    let frame = render(&camera, size, &many, 0.3, params(&camera, size, SplatMode::Compute));
    let sums = (0..size.1)
        .flat_map(|y| (0..size.0).map(move |x| (x, y)))
        .filter(|&(x, y)| frame.depth_at(x, y) > 0.0)
        .map(|(x, y)| frame.rgb(x, y).iter().map(|&c| u32::from(c)).sum())
        .collect();
    (frame.rgb(px[0] as u32, px[1] as u32), sums)
}

#[test]
fn a_crowded_pixel_of_a_million_mixed_points_blends_to_an_average_of_them() {
    // Every point has one channel at 255 and the others at 0, so any average
    // of them sums to 255 (each channel rounds by at most half a step). The blend's 16-bit count
    // used to wrap every 65,536 points and let hundreds more into the sums:
    // 200,000 such points came out as (250, 254, 4).
    for (n, spread) in [(200_000, false), (200_000, true), (1_000_000, true)] {
        let (centre, sums) = crowded_pixel(n, spread);
        assert!(!sums.is_empty(), "{n} points: the splat covers pixels");
        let worst = sums.iter().map(|s| s.abs_diff(255)).max().unwrap();
        assert!(worst <= 1, "{n} points: a covered pixel's channels sum {worst} away from 255 (centre {centre:?})");
        if spread {
            assert!(
                centre.iter().all(|&c| c < 200),
                "{n} points: the centre {centre:?} is an average, not one primary"
            );
        }
    }
}

#[test]
fn the_footprint_clamp_holds_for_a_point_at_the_near_plane() {
    let camera = Camera::new(UTM - DVec3::new(0.0, 30.0, 0.0), UTM, 60.0);
    let size = (160, 120);
    let close = camera.eye + camera.forward() * (camera.near * 1.5);
    for max_point_px in [32.0, 8.0] {
        for splat in [SplatMode::Quad, SplatMode::Compute] {
            let p = FrameParams { max_point_px, ..params(&camera, size, splat) };
            // A large spacing at a few centimetres: unclamped, millions of pixels across.
            let frame = render(&camera, size, &[(close, [255; 4])], 2.0, p);
            let r = f64::from(max_point_px) / 2.0;
            let most = disc_pixels([80.0, 60.0], r + 1.0, size);
            let least = disc_pixels([80.0, 60.0], r - 1.0, size);
            let covered = frame.covered();
            assert!(
                (least..=most).contains(&covered),
                "{splat:?}, max {max_point_px} px: {covered} px covered, disc {least}..{most}"
            );
            assert!(frame.depth.iter().all(|d| d.is_finite() && *d >= 0.0), "{splat:?}: finite depth");
        }
    }
}

#[test]
fn adaptive_footprints_leave_no_nan_or_inf_and_close_the_holes_of_one_pixel_points() {
    // A grid of points 1.2 m apart seen from 60 m: about 2 px apart, so one-pixel
    // points leave holes and 1.5 × spacing splats close them.
    let centre = UTM + DVec3::new(5.0, 60.0, 0.0);
    let camera = Camera::new(centre - DVec3::new(0.0, 60.0, -5.0), centre, 50.0);
    let size = (128, 96);
    let step = 1.2;
    let mut points = Vec::new();
    for i in -25..=25 {
        for j in -18..=18 {
            let p = centre + DVec3::new(f64::from(i) * step, 0.0, f64::from(j) * step);
            points.push((p, [(i + 25) as u8 * 5, (j + 18) as u8 * 7, 90, 255]));
        }
    }
    // Points at the eye, behind it and far away change nothing and break nothing.
    points.push((camera.eye, [255; 4]));
    points.push((camera.eye - camera.forward() * 5.0, [255; 4]));
    points.push((camera.eye + camera.forward() * 1e7, [255; 4]));
    let one_pixel = FrameParams { point_size: 1e-3, ..params(&camera, size, SplatMode::Compute) };
    let adaptive = params(&camera, size, SplatMode::Compute);
    let mut holes = Vec::new();
    for p in [one_pixel, adaptive, FrameParams { blend: false, ..adaptive }] {
        let frame = render(&camera, size, &points, step, p);
        for (i, d) in frame.depth.iter().enumerate() {
            assert!(d.is_finite() && *d >= 0.0, "linear depth {d} at texel {i}");
        }
        holes.push(depth_hole_stats(&frame.depth, size.0 as usize, size.1 as usize).holes);
    }
    eprintln!("holes: one pixel {:.3}, adaptive {:.3}, adaptive without blend {:.3}", holes[0], holes[1], holes[2]);
    assert!(holes[0] > 0.2, "one-pixel points leave holes: {}", holes[0]);
    assert!(holes[1] < 0.01 && holes[2] < 0.01, "adaptive footprints close them: {holes:?}");
}

/// LOD seams: a node P (8 m cube, spacing 0.4 m) with one drawn child C
/// (its octant 7, spacing 0.2 m, the points P lacks there), as a plane of
/// points at y = 4.5 seen from 20 m. Per node (P sized by its deepest drawn
/// level, C's), P's points outside C are too small for their own density and
/// leave holes; per point (the compute path's walk) they keep P's size
/// there and take C's inside C.
#[test]
fn neighbouring_levels_meet_without_holes_or_a_change_of_size() {
    let (p_min, c_min) = (UTM, UTM + DVec3::splat(4.0));
    let (s_p, s_c) = (0.4, 0.2);
    let camera = Camera::new(UTM + DVec3::new(4.0, 4.5 - 20.0, 4.0), UTM + DVec3::new(4.0, 4.5, 4.0), 50.0);
    let size = (128, 96);
    let at = |x: f64, z: f64| DVec3::new(x, 4.5, z);
    let p_points: Vec<DVec3> =
        (0..=20).flat_map(|i| (0..=20).map(move |k| at(f64::from(i) * s_p, f64::from(k) * s_p))).collect();
    let c_points: Vec<DVec3> = (0..=20)
        .flat_map(|a| (0..=20).map(move |b| (a, b)))
        .filter(|(a, b)| a % 2 == 1 || b % 2 == 1)
        .map(|(a, b)| at(4.0 + f64::from(a) * s_c, 4.0 + f64::from(b) * s_c))
        .collect();
    let ctx = gpu_context();
    let draw = |p: &[DVec3], c: &[DVec3], tree: bool| {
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
        // Per node, P takes the spacing of the deepest level drawn below it.
        let items = if tree {
            [
                DrawItem::new(&p_node, p_min, camera.eye, s_c).with_children(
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
            ]
        } else {
            [DrawItem::new(&p_node, p_min, camera.eye, s_c), DrawItem::new(&c_node, c_min, camera.eye, s_c)]
        };
        renderer.render(ctx, &params(&camera, size, SplatMode::Compute), &items).unwrap();
        renderer.read_linear_depth(ctx).unwrap()
    };
    let holes = |depth: &[f32]| depth_hole_stats(depth, size.0 as usize, size.1 as usize).holes;
    let per_node = holes(&draw(&p_points, &c_points, false));
    let per_point = holes(&draw(&p_points, &c_points, true));
    eprintln!("two levels: holes per node {per_node:.3}, per point {per_point:.3}");
    assert!(per_node > 0.1, "sized per node, P's coarse points leave holes: {per_node}");
    assert!(per_point < 0.01, "sized per point, neither level leaves holes: {per_point}");

    // One point of P in C's octant takes C's size; one outside keeps P's.
    let proj_scale = f64::from(size.1) / (2.0 * (camera.fov_y / 2.0).tan());
    let far_in_c = at(7.0, 7.0);
    for (p, spacing) in [(at(5.0, 5.0), s_c), (at(1.0, 1.0), s_p)] {
        let depth = draw(&[p], &[far_in_c], true);
        let (centre, _, distance) = camera.project(UTM + p, size.0, size.1).unwrap();
        let r = 0.5 * 1.5 * spacing * proj_scale / distance;
        // Only the pixels near this point: the child's own point lies far away on screen.
        let covered = (0..size.1)
            .flat_map(|y| (0..size.0).map(move |x| (x, y)))
            .filter(|&(x, y)| (f64::from(x) + 0.5 - centre[0]).hypot(f64::from(y) + 0.5 - centre[1]) < r + 3.0)
            .filter(|&(x, y)| depth[(y * size.0 + x) as usize] > 0.0)
            .count();
        let expected = disc_pixels(centre, r, size);
        assert!(
            covered.abs_diff(expected) <= expected / 5 + 2,
            "P's point at {p}: {covered} px, a splat of spacing {spacing} covers {expected}"
        );
    }
}
