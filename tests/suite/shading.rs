//! The shading stage (PointAO, SSAO, EDL, Phong, blur, compose) on whatever
//! adapter `RenderContext::headless()` finds (lavapipe on a machine without a
//! GPU); without an adapter the GPU tests fail, they never skip.
//!
//! Every GPU pass is compared per pixel with its CPU reference
//! (`pointao::shading::cpu`) on synthetic G-buffers (analytic planes with
//! bumps and holes), at several settings including the extremes. Targets are
//! small (≤ 160 × 120).

use crate::common;
use common::gbuffer::*;
use common::gpu_context;

use glam::DVec3;
use pointao::camera::Camera;
use pointao::render::shader_structs::PointVertex;
use pointao::render::{DrawItem, FrameParams, Renderer};
use pointao::shading::{cpu, AoParams, EdlParams, ShadeParams, Shading, ShadingPass, SsaoParams};

fn with_ao(ao: AoParams) -> ShadeParams {
    ShadeParams { ao, ..ShadeParams::new(Shading::PointAo, FOV) }
}

#[test]
fn pointao_gpu_matches_cpu_at_every_setting() {
    let scene = crack_scene(96, 72);
    let d = AoParams::default();
    let cases = [
        ("default", d),
        ("S_r = 1", AoParams { hemispheres: 1, ..d }),
        ("S_h = 1", AoParams { samples: 1, ..d }),
        ("S_r = 1, S_h = 1", AoParams { hemispheres: 1, samples: 1, ..d }),
        ("r0 = 0", AoParams { r0: 0.0, ..d }),
        ("huge radius", AoParams { radius: 10.0, ..d }),
        ("tiny radius", AoParams { radius: 1e-9, ..d }),
        ("radius 0.03", AoParams { radius: 0.03, ..d }),
        ("S_r = 8, S_h = 12", AoParams { hemispheres: 8, samples: 12, radius: 0.01, ..d }),
        ("δ0 above δ(l)", AoParams { delta0: 0.5, ..d }),
        ("δ0 = 0", AoParams { delta0: 0.0, ..d }),
        ("blur", AoParams { blur: true, radius: 0.02, ..d }),
        ("strength 3", AoParams { strength: 3.0, ..d }),
        ("plane reference", AoParams { plane_reference: true, ..d }),
        ("plane reference, δ0 = 0", AoParams { plane_reference: true, delta0: 0.0, ..d }),
        ("plane reference, δ0 = 0.05, S_r = 1", AoParams { plane_reference: true, delta0: 0.05, hemispheres: 1, ..d }),
        ("plane reference, blur", AoParams { plane_reference: true, blur: true, ..d }),
        ("solid", AoParams { solid: true, ..d }),
        ("solid, the slides' form", AoParams { solid: true, ..AoParams::slides() }),
        ("solid, huge radius", AoParams { solid: true, radius: 10.0, ..d }),
        ("solid, S_r = 8, S_h = 12", AoParams { solid: true, hemispheres: 8, samples: 12, radius: 0.01, ..d }),
    ];
    for (what, ao) in cases {
        let what = format!("pointao {what}");
        // A radius far under a pixel occludes nothing: blank on both sides.
        if ao.radius < 1e-6 {
            let term = assert_matches_or_blank(&scene, &with_ao(ao), &what);
            assert!(term.iter().all(|&t| t == 0.0), "{what}: no occlusion");
        } else {
            assert_matches(&scene, &with_ao(ao), &what);
        }
    }
}

#[test]
fn ssao_gpu_matches_cpu_at_every_setting() {
    let scene = crack_scene(96, 72);
    let d = SsaoParams::default();
    let cases = [
        ("default", d),
        ("96 samples", SsaoParams { samples: 96, ..d }),
        ("1 sample", SsaoParams { samples: 1, ..d }),
        ("huge radius", SsaoParams { radius: 10.0, ..d }),
        ("tiny radius", SsaoParams { radius: 1e-9, ..d }),
        ("no bias", SsaoParams { bias: 0.0, ..d }),
        ("blur", SsaoParams { blur: true, ..d }),
    ];
    for (what, ssao) in cases {
        let (what, params) = (format!("ssao {what}"), ShadeParams { ssao, ..ShadeParams::new(Shading::Ssao, FOV) });
        if ssao.radius < 1e-6 {
            let term = assert_matches_or_blank(&scene, &params, &what);
            assert!(term.iter().all(|&t| t == 0.0), "{what}: no occlusion");
        } else {
            assert_matches(&scene, &params, &what);
        }
    }
}

#[test]
fn edl_phong_and_none_gpu_match_cpu() {
    let scene = crack_scene(96, 72);
    let d = EdlParams::default();
    for (what, edl) in [
        ("default", d),
        ("radius 0", EdlParams { radius: 0.0, ..d }),
        ("radius 6", EdlParams { radius: 6.0, ..d }),
        ("huge radius", EdlParams { radius: 1e6, ..d }),
        ("strength 0", EdlParams { strength: 0.0, ..d }),
        ("strength 5", EdlParams { strength: 5.0, ..d }),
    ] {
        let (what, params) = (format!("edl {what}"), ShadeParams { edl, ..ShadeParams::new(Shading::Edl, FOV) });
        // No neighbours (radius 0, or all off the image), no strength: no darkening at all.
        if edl.radius == 0.0 || edl.radius > 1e5 || edl.strength == 0.0 {
            let term = assert_matches_or_blank(&scene, &params, &what);
            assert!(term.iter().all(|&t| t == 0.0), "{what}: no darkening");
        } else {
            assert_matches(&scene, &params, &what);
        }
    }
    assert_matches(&scene, &ShadeParams::new(Shading::Phong, FOV), "phong");
    let (term, shaded) = gpu(&scene, &ShadeParams::new(Shading::None, FOV));
    assert!(term.iter().all(|&t| t == 0.0), "none: the term is 0");
    assert_eq!(shaded, scene.color, "none: the colour as it is");
}

/// Depth buffers that stress the arithmetic: all zero, one point, the near
/// plane next to 1e7 m, denormal-small and huge depths, random normals.
fn extreme_scenes(w: u32, h: u32) -> Vec<(&'static str, Scene)> {
    let n = (w * h) as usize;
    let color = image::RgbaImage::from_pixel(w, h, image::Rgba([128, 128, 128, 255]));
    let scene = |depth: Vec<f32>, normals: Vec<[f32; 3]>| Scene { color: color.clone(), depth, normals };
    let facing = vec![[0.0, 0.0, 1.0]; n];
    let mut one = vec![0.0; n];
    one[n / 2 + w as usize / 2] = 5.0;
    let mut seed = 12345u64;
    let mut rnd = || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let mixed: Vec<f32> = (0..n)
        .map(|i| match i % 5 {
            0 => 0.05,
            1 => 1e7,
            2 => 0.0,
            3 => 1e-30,
            _ => 3e38,
        })
        .collect();
    let random_normals: Vec<[f32; 3]> = (0..n)
        .map(|_| {
            let v = [rnd() - 0.5, rnd() - 0.5, rnd() - 0.5];
            let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt().max(1e-9);
            [(v[0] / l) as f32, (v[1] / l) as f32, (v[2] / l) as f32]
        })
        .collect();
    let random_depth: Vec<f32> = (0..n).map(|_| 10f64.powf(rnd() * 9.0 - 2.0) as f32).collect();
    vec![
        ("empty frame", scene(vec![0.0; n], vec![[0.0; 3]; n])),
        ("single point", scene(one, facing.clone())),
        ("near plane and 1e7 m", scene(mixed, random_normals.clone())),
        ("random depths 1 cm … 10,000 km", scene(random_depth, random_normals)),
        ("no normals", scene(vec![3.0; n], vec![[0.0; 3]; n])),
    ]
}

#[test]
fn no_nan_or_inf_for_extreme_depths_and_gpu_still_matches_cpu() {
    // Finiteness and the match are the point here: these scenes (empty, one
    // point, no normals) may leave nothing occluded.
    for (what, scene) in extreme_scenes(48, 40) {
        for shading in [Shading::PointAo, Shading::Ssao, Shading::Edl, Shading::Phong] {
            for blur in [false, true] {
                let mut params = ShadeParams::new(shading, FOV);
                params.ao.blur = blur;
                params.ssao.blur = blur;
                assert_matches_or_blank(&scene, &params, &format!("{what}, {shading:?}, blur {blur}"));
                if shading == Shading::PointAo {
                    params.ao.plane_reference = true;
                    assert_matches_or_blank(&scene, &params, &format!("{what}, PointAO plane reference, blur {blur}"));
                    params.ao.solid = true;
                    assert_matches_or_blank(&scene, &params, &format!("{what}, PointAO solid, blur {blur}"));
                }
            }
        }
    }
}

#[test]
fn a_flat_plane_facing_the_camera_is_unoccluded() {
    let scene = planes_scene(96, 72, &[([0.0, 0.0, 1.0], -20.0)], 0.0, false);
    for ao in [AoParams::default(), AoParams { radius: 0.03, hemispheres: 5, ..Default::default() }] {
        let (term, _) = gpu(&scene, &with_ao(ao));
        let max = term.iter().cloned().fold(0.0f32, f32::max);
        assert!(max < 1e-3, "facing plane: PointAO up to {max}");
    }
    let (term, _) = gpu(&scene, &ShadeParams::new(Shading::Ssao, FOV));
    let mean = term.iter().sum::<f32>() / term.len() as f32;
    assert!(mean < 0.02, "facing plane: SSAO mean {mean}");
}

#[test]
fn with_the_plane_reference_a_tilted_open_plane_is_unoccluded_and_the_crack_still_dark() {
    let a = 50f64.to_radians();
    let tilted = planes_scene(96, 72, &[([a.sin(), 0.3, a.cos()], -12.0)], 0.0, false);
    let slides = gpu(&tilted, &with_ao(AoParams::slides())).0;
    let plane = gpu(&tilted, &with_ao(AoParams { plane_reference: true, ..AoParams::slides() })).0;
    let mean = |t: &[f32]| t.iter().sum::<f32>() / t.len() as f32;
    eprintln!("tilted plane: slides' form {:.3}, plane reference {:.4}", mean(&slides), mean(&plane));
    assert!(
        mean(&plane) < 0.01 && mean(&plane) < 0.2 * mean(&slides),
        "tilted plane {} vs {}",
        mean(&plane),
        mean(&slides)
    );
    let (w, h) = (128, 96);
    let scene = crack_scene_with(w, h, 0.0);
    let (term, _) = gpu(&scene, &with_ao(AoParams { radius: 0.01, plane_reference: true, ..Default::default() }));
    let crack = mean_over(&term, &scene.depth, w, w / 2 - 3..w / 2 + 3);
    let open = (mean_over(&term, &scene.depth, w, 8..32) + mean_over(&term, &scene.depth, w, w - 32..w - 8)) / 2.0;
    eprintln!("PointAO plane reference: crack {crack:.3}, open wall {open:.3}");
    assert!(crack > open + 0.05 && crack > 3.0 * open, "crack {crack} vs open wall {open}");
}

/// Mean term over the pixels whose column is in `cols` (rows below the background band).
fn mean_over(term: &[f32], depth: &[f32], w: u32, cols: std::ops::Range<u32>) -> f32 {
    let (mut sum, mut n) = (0.0, 0);
    for (i, (&t, &d)) in term.iter().zip(depth).enumerate() {
        let x = i as u32 % w;
        if cols.contains(&x) && d > 0.0 && i as u32 / w > 10 {
            sum += t;
            n += 1;
        }
    }
    sum / n.max(1) as f32
}

#[test]
fn a_crack_between_two_walls_is_darker_than_the_open_wall() {
    let (w, h) = (128, 96);
    let scene = crack_scene(w, h);
    let params = with_ao(AoParams { radius: 0.01, ..Default::default() });
    let (term, shaded) = gpu(&scene, &params);
    let crack = mean_over(&term, &scene.depth, w, w / 2 - 3..w / 2 + 3);
    let open = (mean_over(&term, &scene.depth, w, 8..32) + mean_over(&term, &scene.depth, w, w - 32..w - 8)) / 2.0;
    eprintln!("PointAO: crack {crack:.3}, open wall {open:.3}");
    assert!(crack > open + 0.05 && crack > 1.5 * open, "crack {crack} vs open wall {open}");
    let luma = |x0: u32, x1: u32| {
        let (mut s, mut n) = (0.0, 0);
        for y in 20..h {
            for x in x0..x1 {
                if scene.depth[(y * w + x) as usize] > 0.0 {
                    s += f64::from(shaded.get_pixel(x, y).0[0]) / f64::from(scene.color.get_pixel(x, y).0[0]);
                    n += 1;
                }
            }
        }
        s / f64::from(n.max(1))
    };
    assert!(luma(w / 2 - 3, w / 2 + 3) < luma(8, 32), "the shaded crack is darker");
}

#[test]
fn shading_the_renderers_gbuffer_runs_for_points_at_the_near_plane_far_away_alone_and_for_nothing() {
    let ctx = gpu_context();
    let (w, h) = (64u32, 48u32);
    let mut renderer = Renderer::new(ctx, w, h);
    let camera = Camera::new(DVec3::ZERO, DVec3::new(0.0, 10.0, 0.0), 60.0);
    let frame = FrameParams::new(&camera, w, h);
    let grid = |distance: f64, extent: f64| -> Vec<PointVertex> {
        let mut v = Vec::new();
        for i in 0..40 {
            for k in 0..40 {
                let p = [(f64::from(i) / 39.0 - 0.5) * extent, distance, (f64::from(k) / 39.0 - 0.5) * extent];
                v.push(PointVertex::new([p[0] as f32, p[1] as f32, p[2] as f32], [180, 160, 140, 255]));
            }
        }
        v
    };
    let near = camera.near * 1.01;
    let scenes: Vec<(&str, Vec<PointVertex>)> = vec![
        ("empty frame", vec![]),
        ("a single point", vec![PointVertex::new([0.0, 10.0, 0.0], [255; 4])]),
        ("points at the near plane", grid(near, near)),
        ("points at 1e7 m", grid(1e7, 1e7)),
    ];
    let mut pass = ShadingPass::new(ctx, w, h);
    for (what, points) in scenes {
        let node = renderer.upload(ctx, &points);
        let items = [DrawItem::new(&node, DVec3::ZERO, camera.eye, 0.01)];
        renderer.render(ctx, &frame, if points.is_empty() { &[] } else { &items }).unwrap();
        let depth = renderer.read_linear_depth(ctx).unwrap();
        let normals = renderer.read_normals(ctx).unwrap();
        let color = renderer.read_color(ctx).unwrap();
        for shading in Shading::ALL {
            for blur in [false, true] {
                let mut params = ShadeParams::new(shading, frame.fov_y);
                params.ao.blur = blur;
                params.ssao.blur = blur;
                pass.run(ctx, &renderer, &params).unwrap();
                let term = pass.read_ao(ctx).unwrap();
                assert!(
                    term.iter().all(|t| t.is_finite() && (0.0..=1.0).contains(t)),
                    "{what}, {shading:?}: term out of [0, 1] or not finite"
                );
                let (want, _) = cpu::shade(&color, &depth, &normals, &params);
                let e = term.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
                assert!(e <= 1e-3, "{what}, {shading:?}, blur {blur}: GPU vs CPU {e}");
                let _ = pass.read_shaded(ctx).unwrap();
            }
        }
    }
}

#[test]
fn every_shading_wgsl_file_validates_and_mirrors_the_uniform() {
    // Compiled in is the file on disk after the shade.wgsl (and shade_depth.wgsl) preludes.
    use pointao::shading::uniform::ShadeUniform;
    let shade = mirror!(
        "Shade",
        ShadeUniform,
        [
            width,
            height,
            rings,
            samples,
            tan_half_fov,
            aspect,
            delta0,
            k,
            bias,
            strength,
            ambient,
            diffuse,
            gain,
            plane,
            light,
            slope_bias,
            skip_rings,
            skip_far,
            solid,
            edl_offsets
        ]
    );
    common::validate_wgsl(pointao::shading::SHADERS, &[shade]);
}

/// Ground and a back wall of points meeting in a corner (the "crack").
fn corner_points() -> Vec<DVec3> {
    let mut p = Vec::new();
    for i in 0..40 {
        for k in 0..40 {
            let (u, v) = (f64::from(i) * 0.25 - 5.0, f64::from(k) * 0.25);
            p.push(DVec3::new(u, v - 8.0, 0.0)); // ground, y ∈ [−8, 2)
            if k < 24 {
                p.push(DVec3::new(u, 2.0, v)); // wall at y = 2, z ∈ [0, 6)
            }
        }
    }
    p
}

#[test]
fn ground_truth_ao_converges_two_seeds_agree() {
    use pointao::shading::truth::{ground_truth_ao, TruthParams};
    let camera = Camera::new(DVec3::new(0.0, -9.0, 3.0), DVec3::new(0.0, 2.0, 0.5), 50.0);
    let points = corner_points();
    let (w, h) = (32, 24);
    let rmse = |rays: u32| {
        let a = ground_truth_ao(
            &points,
            &camera,
            w,
            h,
            &TruthParams { splat_radius: 0.15, rays, seed: 1, ..Default::default() },
        );
        let b = ground_truth_ao(
            &points,
            &camera,
            w,
            h,
            &TruthParams { splat_radius: 0.15, rays, seed: 2, ..Default::default() },
        );
        assert_eq!(a.depth, b.depth, "primary hits do not depend on the seed");
        assert!(a.ao.iter().all(|v| v.is_finite() && (0.0..=1.0).contains(v)));
        let fg: Vec<usize> = (0..a.ao.len()).filter(|&i| a.depth[i] > 0.0).collect();
        assert!(fg.len() > a.ao.len() / 2, "the scene covers the view");
        let e = (fg.iter().map(|&i| f64::from(a.ao[i] - b.ao[i]).powi(2)).sum::<f64>() / fg.len() as f64).sqrt();
        (e, a)
    };
    let (coarse, _) = rmse(32);
    let (fine, image) = rmse(512);
    eprintln!("ground truth: seed-to-seed RMSE {coarse:.4} at 32 rays, {fine:.4} at 512");
    assert!(fine < 0.035, "512 rays: two seeds differ by RMSE {fine}");
    assert!(fine < 0.5 * coarse, "the error falls with the ray count: {coarse} → {fine}");
    // The corner (where ground meets wall) is more occluded than the open ground in front.
    let at = |p: DVec3| {
        let (px, _, _) = camera.project(p, w, h).unwrap();
        image.ao[(px[1] as u32 * w + px[0] as u32) as usize]
    };
    let corner = at(DVec3::new(0.0, 1.8, 0.1));
    let open = at(DVec3::new(0.0, -5.0, 0.0));
    eprintln!("ground truth: corner {corner:.3}, open ground {open:.3}");
    assert!(corner > open, "corner {corner} vs open ground {open}");
}

/// Per-point radii: the same radius for all traces the same image as one
/// radius (whatever `splat_radius` says); a point grown to cover a gap closes it (the primary ray that
/// passed through now hits), and the sampling-noise estimate of the truth's
/// baseline matches the seed-to-seed difference it predicts.
#[test]
fn ground_truth_takes_a_radius_per_point_and_knows_its_noise() {
    use pointao::bench::ao::truth_baseline;
    use pointao::shading::truth::{ground_truth_ao, ground_truth_ao_spheres, TruthParams};
    let camera = Camera::new(DVec3::new(0.0, -9.0, 3.0), DVec3::new(0.0, 2.0, 0.5), 50.0);
    let points = corner_points();
    let (w, h) = (32, 24);
    let params = TruthParams { splat_radius: 0.15, rays: 64, seed: 3, ..Default::default() };
    let one = ground_truth_ao(&points, &camera, w, h, &params);
    let spheres: Vec<(DVec3, f64)> = points.iter().map(|&p| (p, 0.15)).collect();
    // The per-point radii rule, not `splat_radius`.
    let each = ground_truth_ao_spheres(&spheres, &camera, w, h, &TruthParams { splat_radius: 0.5, ..params });
    assert_eq!(one, each, "uniform radii of 0.15 trace as one radius of 0.15");

    // One point far in front of the wall, tiny: the ray through the centre
    // pixel misses it; grown to 1 m it is the primary hit there.
    let (cx, cy) = (w / 2, h / 2);
    let dir = pointao::shading::truth::pixel_ray(&camera, cx, cy, w, h);
    let lone = camera.eye + dir * 4.0;
    let mut with_lone = spheres.clone();
    with_lone.push((lone + DVec3::new(0.3, 0.0, 0.3), 0.01));
    let missed = ground_truth_ao_spheres(&with_lone, &camera, w, h, &params);
    with_lone.last_mut().unwrap().1 = 1.0;
    let hit = ground_truth_ao_spheres(&with_lone, &camera, w, h, &params);
    let at = |img: &pointao::shading::truth::TruthImage| f64::from(img.depth[(cy * w + cx) as usize]);
    assert!(at(&missed) > 6.0, "a 1 cm sphere 0.4 m off the ray is missed: depth {}", at(&missed));
    assert!(at(&hit) < 4.5, "grown to 1 m it is hit: depth {}", at(&hit));

    // Two seeds differ by √2 × the noise of one.
    let other = ground_truth_ao(&points, &camera, w, h, &TruthParams { seed: 4, ..params });
    let base = truth_baseline(&one.ao, &one.depth, &one.depth, params.rays);
    let fg: Vec<usize> = (0..one.ao.len()).filter(|&i| one.depth[i] > 0.0).collect();
    let seed_rmse =
        (fg.iter().map(|&i| f64::from(one.ao[i] - other.ao[i]).powi(2)).sum::<f64>() / fg.len() as f64).sqrt();
    let predicted = std::f64::consts::SQRT_2 * base.noise_rmse;
    eprintln!(
        "truth noise: predicted seed-to-seed RMSE {predicted:.4}, measured {seed_rmse:.4}; constant {:.4}",
        base.constant_rmse
    );
    assert!((seed_rmse / predicted - 1.0).abs() < 0.3, "noise estimate {predicted} vs measured {seed_rmse}");
    assert!(base.constant_rmse > base.noise_rmse, "the scene has more structure than noise");
    assert_eq!(base.pixels, fg.len());
}

/// The corner scene plus a 2 m box on the ground, 0.125 m spacing.
fn bench_points() -> Vec<DVec3> {
    let mut p = Vec::new();
    let s = 0.125;
    for i in 0..80 {
        for k in 0..80 {
            let (u, v) = (f64::from(i) * s - 5.0, f64::from(k) * s);
            p.push(DVec3::new(u, v - 8.0, 0.0));
            if k < 48 {
                p.push(DVec3::new(u, 2.0, v));
            }
        }
    }
    for i in 0..16 {
        for k in 0..16 {
            let (a, b) = (f64::from(i) * s, f64::from(k) * s);
            p.push(DVec3::new(-3.0 + a, -3.0, b)); // front face
            p.push(DVec3::new(-3.0, -3.0 + a, b)); // left face
            p.push(DVec3::new(-1.0, -3.0 + a, b)); // right face
            p.push(DVec3::new(-3.0 + a, -3.0 + b, 2.0)); // top
        }
    }
    p
}

/// Renders `points` (one node at the origin) as splats of diameter 2 × spacing.
fn render_points(points: &[DVec3], camera: &Camera, w: u32, h: u32, spacing: f64) -> (Renderer, FrameParams) {
    let ctx = gpu_context();
    let mut renderer = Renderer::new(ctx, w, h);
    let vertices: Vec<PointVertex> =
        points.iter().map(|p| PointVertex::new(p.as_vec3().to_array(), [200, 190, 170, 255])).collect();
    let node = renderer.upload(ctx, &vertices);
    let frame = FrameParams { point_size: 2.0, ..FrameParams::new(camera, w, h) };
    renderer.render(ctx, &frame, &[DrawItem::new(&node, DVec3::ZERO, camera.eye, spacing)]).unwrap();
    (renderer, frame)
}

fn bench_report(w: u32, h: u32, rays: u32, grid: Option<Vec<pointao::bench::ao::AoSetting>>, out: Option<&str>) {
    use pointao::bench::ao::{self as bench, Source};
    use pointao::bench::sheet::contact_sheet;
    use pointao::shading::truth::{ground_truth_ao, TruthParams};
    let ctx = gpu_context();
    let camera = Camera::new(DVec3::new(1.0, -11.0, 4.0), DVec3::new(-0.5, 1.0, 0.8), 50.0);
    let points = bench_points();
    let (renderer, frame) = render_points(&points, &camera, w, h, 0.125);
    let depth = renderer.read_linear_depth(ctx).unwrap();
    let truth = ground_truth_ao(
        &points,
        &camera,
        w,
        h,
        &TruthParams { splat_radius: 0.125, rays, seed: 1, ..Default::default() },
    );
    let mut pass = ShadingPass::new(ctx, w, h);
    let grid = grid.unwrap_or_else(|| bench::default_grid(frame.fov_y));
    let rows = bench::bench_ao(
        ctx,
        &mut pass,
        Source::Renderer(&renderer),
        &depth,
        Some((&truth.ao, &truth.depth)),
        &grid,
        3,
        frame.fov_y,
    )
    .unwrap();
    assert_eq!(rows.len(), grid.len());
    for r in &rows {
        // Terms lie in [0, 1], so do their errors; SSIM in [-1, 1].
        assert!(r.ms > 0.0 && r.ms < 60_000.0, "{r:?}");
        assert!(r.rmse_truth.is_some_and(|e| (0.0..=1.0).contains(&e)), "{r:?}");
        assert!((0.0..=1.0).contains(&r.rmse_converged), "{r:?}");
        assert!(r.ssim_truth.is_some_and(|s| (-1.0 - 1e-9..=1.0 + 1e-9).contains(&s)), "{r:?}");
    }
    let table = bench::markdown_table(&rows, &ctx.describe());
    let base = bench::truth_baseline(&truth.ao, &truth.depth, &depth, rays);
    assert!(base.noise_rmse > 0.0 && base.noise_rmse < base.constant_rmse, "{base:?}");
    // After its fit, a term that follows the truth at all beats a constant image.
    let best = rows.iter().filter_map(|r| r.rmse_truth).fold(f64::INFINITY, f64::min);
    assert!(best < 0.95 * base.constant_rmse, "best RMSE {best:.4}, a constant's {:.4}", base.constant_rmse);
    let references = [("constant", base.constant_rmse), ("noise", base.noise_rmse)];
    let spec = bench::ErrorPlot {
        title: "bench ao: RMSE against the truth",
        error_label: "RMSE",
        references: &references,
        size: bench::PLOT_SIZE,
    };
    let plot = bench::plot(&rows, &spec, |r| r.rmse_truth).unwrap();
    let methods: std::collections::HashSet<&str> = grid.iter().map(|s| s.method.as_str()).collect();
    check_plot(&plot, methods.len());
    // The truth beside two fitted terms: three panels of the frame's size.
    let two: Vec<&bench::AoSetting> = grid.iter().take(2).collect();
    let terms =
        bench::fitted_terms(ctx, &mut pass, Source::Renderer(&renderer), &depth, (&truth.ao, &truth.depth), &two)
            .unwrap();
    let terms = contact_sheet(&terms).unwrap();
    assert_eq!(terms.width(), 3 * (w + 6) + 6);
    let panels = bench::shade_all(ctx, &mut pass, Source::Renderer(&renderer), frame.fov_y).unwrap();
    let mut panels = panels;
    panels.push((
        "truth".into(),
        image::DynamicImage::ImageLuma8(pointao::shading::term_to_grey(&truth.ao, w, h, 1.0)).to_rgba8(),
    ));
    let sheet = contact_sheet(&panels).unwrap();
    assert_eq!(sheet.height(), h + 5 * 2 + 12 + 6);
    if let Some(dir) = out {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(dir);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("bench_ao.md"), &table).unwrap();
        std::fs::write(dir.join("bench_ao.json"), serde_json::to_string_pretty(&rows).unwrap()).unwrap();
        plot.save(dir.join("bench_ao.png")).unwrap();
        sheet.save(dir.join("contact_sheet.png")).unwrap();
        let grey = pointao::shading::term_to_grey(&truth.ao, w, h, 1.0);
        grey.save(dir.join("truth_ao.png")).unwrap();
        // The AO term alone (`--aov ao`) of each method at its defaults.
        let mut terms = vec![("truth".to_string(), image::DynamicImage::ImageLuma8(grey).to_rgba8())];
        for shading in [Shading::Ssao, Shading::Edl, Shading::PointAo] {
            let params = ShadeParams::new(shading, frame.fov_y);
            pass.run(ctx, &renderer, &params).unwrap();
            let term = pointao::shading::term_to_grey(&pass.read_ao(ctx).unwrap(), w, h, params.gain());
            terms.push((shading.name().to_string(), image::DynamicImage::ImageLuma8(term).to_rgba8()));
        }
        contact_sheet(&terms).unwrap().save(dir.join("aov_ao.png")).unwrap();
        eprintln!("{table}");
    }
}

/// The plot as a user gets it: a PNG that decodes to the plot's 900 × 560
/// pixels, with each method's markers in its own colour inside the axes.
fn check_plot(plot: &image::RgbaImage, methods: usize) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bench_ao.png");
    plot.save(&path).unwrap();
    let back = image::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).to_rgba8();
    assert_eq!(back.dimensions(), (900, 560));
    assert!(back == *plot, "the PNG holds the plot");
    // The axes span x 80..700, y 40..500; grid lines, labels and references are grey or black.
    let mut colours: std::collections::HashMap<[u8; 3], usize> = std::collections::HashMap::new();
    for (x, y, p) in back.enumerate_pixels() {
        let [r, g, b, _] = p.0;
        if (80..700).contains(&x) && (40..500).contains(&y) && !(r == g && g == b) {
            *colours.entry([r, g, b]).or_default() += 1;
        }
    }
    let marked = colours.values().filter(|&&n| n >= 25).count();
    assert!(marked >= methods, "{marked} colours with markers for {methods} methods: {colours:?}");
}

#[test]
fn bench_ao_rows_plot_and_contact_sheet_on_a_small_scene() {
    use pointao::bench::ao::AoSetting;
    let fov = 50f32.to_radians();
    let mut pointao = ShadeParams::new(Shading::PointAo, fov);
    pointao.ao.samples = 8;
    let grid = vec![
        AoSetting { method: "pointao".into(), settings: "S_h=8".into(), params: pointao },
        AoSetting { method: "ssao".into(), settings: "default".into(), params: ShadeParams::new(Shading::Ssao, fov) },
        AoSetting { method: "edl".into(), settings: "default".into(), params: ShadeParams::new(Shading::Edl, fov) },
    ];
    bench_report(64, 48, 32, Some(grid), None);
}

/// The full grid at 320 × 240, written to target/shading_report/ (run with `--ignored`).
#[test]
#[ignore]
fn bench_ao_report() {
    bench_report(320, 240, 256, None, Some("target/shading_report"));
}
