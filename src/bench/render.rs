//! `pointao bench render`: a fly-through, frame by frame, per splat path.
//!
//! Each path starts from a cold session on a freshly opened dataset (nothing
//! resident, only the root hierarchy page read), so streaming, hierarchy
//! pages included, is part of the measurement: a stall while nodes load shows up as a p95 far
//! above the median. Frame time is wall time from selection to the GPU being
//! done (the bench waits for the device after each frame).
//!
//! Beside that cold fly-through each path reports a *settled* median: the
//! path's last view once everything it selects is loaded, timed over
//! [`SETTLED_FRAMES`] frames, so a frame figure does not depend on how much
//! of the run was spent loading. A comparison quotes both, from one run.
//!
//! Every frame is shaded as the view's `--shading` says, inside the timed
//! span: a frame figure is the whole frame a user sees (EDL, PointAO, ...),
//! as a peer's frame with its shading on is. The settled frames also give
//! their parts (splat, fill, normals on the GPU clock where the adapter has
//! one; the shading by the wall clock), so a change can be told by the pass
//! it moved.

use super::median;
use crate::camera::CameraPath;
use crate::dataset::{Dataset, HierarchyLoaded};
use crate::render::holes::{depth_hole_stats, HoleStats};
use crate::render::{FrameSettings, RenderContext, RenderError, Renderer, SplatMode};
use crate::shading::{ShadeParams, ShadingPass};
use crate::stream::{FrameStats, Session, SessionOptions};
use serde::Serialize;
use std::sync::Arc;
use std::time::Instant;

#[derive(Debug, Clone, Serialize)]
pub struct PathSummary {
    pub splat: String,
    pub frames: Vec<FrameStats>,
    pub median_frame_ms: f64,
    pub p95_frame_ms: f64,
    pub median_gpu_ms: Option<f64>,
    /// Median GPU time of the splat work alone (no normal pass).
    pub median_splat_gpu_ms: Option<f64>,
    /// Median GPU time of the fill pass; the frame's GPU time less splats
    /// and fill is the normal pass.
    pub median_fill_gpu_ms: Option<f64>,
    /// Median over frames of points drawn / frame time.
    pub points_per_second: f64,
    /// Median over frames of points drawn / splat GPU time: the splat path's
    /// own throughput, without the per-frame costs both paths share.
    pub splat_points_per_second: Option<f64>,
    pub median_points_drawn: f64,
    pub total_bytes_uploaded: u64,
    /// Median over frames of the hole fraction ([`crate::render::holes`]): how see-through the path's frames are.
    pub median_holes: f64,
    /// Median over frames of the covered fraction of the image.
    pub median_coverage: f64,
    /// The hierarchy read by the end of the path (pages load as the view reaches them).
    pub hierarchy: HierarchyLoaded,
    /// Median frame time of the path's last view with nothing left to load.
    pub settled_median_frame_ms: f64,
    /// Points those settled frames drew.
    pub settled_points_drawn: u64,
    /// The settled frames' parts, medians.
    pub settled: SettledParts,
}

/// Where a settled frame's time goes, medians over [`SETTLED_FRAMES`]: GPU
/// figures where the adapter has timestamp queries.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SettledParts {
    /// The renderer's frame (splats, fill, normals), GPU clock.
    pub gpu_ms: Option<f64>,
    pub splat_gpu_ms: Option<f64>,
    pub fill_gpu_ms: Option<f64>,
    /// The shading pass, wall clock from the G-buffer done to the shaded image done.
    pub shade_ms: f64,
    /// The process's CPU time a settled frame (all threads: on a CPU adapter,
    /// the rasterizer's), which other jobs on a shared machine do not
    /// inflate as they do the wall clock.
    pub cpu_ms: f64,
    /// The hole fraction of the settled view.
    pub holes: f64,
}

/// Frames timed at the path's end once its view is loaded (the settled median).
pub const SETTLED_FRAMES: usize = 5;

#[derive(Debug, Clone, Serialize)]
pub struct RenderBench {
    pub dataset: String,
    pub adapter: String,
    pub machine: String,
    pub width: u32,
    pub height: u32,
    pub point_budget: u64,
    /// Whether the compute path blended (`--blend`).
    pub blend: bool,
    /// Whether the hole fill ran (`--fill`).
    pub fill: bool,
    /// Whether the frames fitted normals (the view's `--shading` reads them).
    pub normals: bool,
    pub paths: Vec<PathSummary>,
}

/// The 95th percentile (nearest rank).
pub fn p95(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    v.get(((v.len() as f64 * 0.95).ceil() as usize).saturating_sub(1)).copied().unwrap_or(f64::NAN)
}

/// Flies `path` once per splat path, each on the dataset `open` returns
/// (called once a path, so each starts cold).
#[allow(clippy::too_many_arguments)]
pub fn bench_render<E: From<RenderError>>(
    ctx: &RenderContext,
    open: impl Fn() -> Result<Arc<Dataset>, E>,
    path: &CameraPath,
    frames: usize,
    size: (u32, u32),
    splats: &[SplatMode],
    options: SessionOptions,
    settings: FrameSettings,
    // Its field of view is each frame's own.
    shade: &ShadeParams,
) -> Result<RenderBench, E> {
    let mut paths = Vec::new();
    let mut dataset = String::new();
    for &splat in splats {
        let ds = open()?;
        dataset = ds.path.display().to_string();
        let mut session = Session::new(ds, options);
        let mut renderer = Renderer::new(ctx, size.0, size.1);
        let mut shading = ShadingPass::new(ctx, size.0, size.1);
        let mut stats = Vec::with_capacity(frames);
        let mut pictures: Vec<HoleStats> = Vec::with_capacity(frames);
        for i in 0..frames.max(1) {
            let t = if frames > 1 { i as f64 / (frames - 1) as f64 } else { 0.0 };
            let camera = path.sample(t);
            let params = settings.params(&camera, size, splat).with_filter(&options.filter, camera.eye);
            let started = Instant::now();
            let mut s = session.frame(ctx, &mut renderer, &camera, &params, false)?;
            shading.run(ctx, &renderer, &ShadeParams { fov_y: params.fov_y, ..*shade })?;
            let _ = ctx.device.poll(wgpu::PollType::wait_indefinitely());
            s.frame_ms = started.elapsed().as_secs_f64() * 1e3;
            // Outside the timed span: the picture's quality beside its cost.
            let depth = renderer.read_linear_depth(ctx)?;
            pictures.push(depth_hole_stats(&depth, size.0 as usize, size.1 as usize));
            stats.push(s);
        }
        let ms: Vec<f64> = stats.iter().map(|s| s.frame_ms).collect();
        let gpu: Vec<f64> = stats.iter().filter_map(|s| s.gpu_ms).collect();
        let splat_gpu: Vec<f64> = stats.iter().filter_map(|s| s.splat_gpu_ms).collect();
        let fill_gpu: Vec<f64> = stats.iter().filter_map(|s| s.fill_gpu_ms).collect();
        let per_second = |points: u64, ms: f64| points as f64 / (ms * 1e-3).max(1e-9);
        let pps: Vec<f64> = stats.iter().map(|s| per_second(s.points_drawn, s.frame_ms)).collect();
        let splat_pps: Vec<f64> = stats
            .iter()
            .filter(|s| s.points_drawn > 0)
            .filter_map(|s| Some(per_second(s.points_drawn, s.splat_gpu_ms?)))
            .collect();
        let drawn: Vec<f64> = stats.iter().map(|s| s.points_drawn as f64).collect();
        // Settled: the last view converged, then timed with nothing to load.
        let camera = path.sample(1.0);
        let params = settings.params(&camera, size, splat).with_filter(&options.filter, camera.eye);
        let converged = session.converge(ctx, &mut renderer, &camera, &params)?;
        let settled_shade = ShadeParams { fov_y: params.fov_y, ..*shade };
        let mut settled = Vec::with_capacity(SETTLED_FRAMES);
        let mut settled_stats = Vec::with_capacity(SETTLED_FRAMES);
        let mut shade_ms = Vec::with_capacity(SETTLED_FRAMES);
        let mut cpu_ms = Vec::with_capacity(SETTLED_FRAMES);
        for _ in 0..SETTLED_FRAMES {
            let started = Instant::now();
            let cpu_started = super::process_cpu_seconds();
            let s = session.frame(ctx, &mut renderer, &camera, &params, false)?;
            // A wait between the two parts, so the shading's share can be told.
            let _ = ctx.device.poll(wgpu::PollType::wait_indefinitely());
            let shading_started = Instant::now();
            shading.run(ctx, &renderer, &settled_shade)?;
            let _ = ctx.device.poll(wgpu::PollType::wait_indefinitely());
            settled.push(started.elapsed().as_secs_f64() * 1e3);
            shade_ms.push(shading_started.elapsed().as_secs_f64() * 1e3);
            cpu_ms.push((super::process_cpu_seconds() - cpu_started) * 1e3);
            settled_stats.push(s);
        }
        let depth = renderer.read_linear_depth(ctx)?;
        let settled_parts = SettledParts {
            gpu_ms: median(&settled_stats.iter().filter_map(|s| s.gpu_ms).collect::<Vec<_>>()),
            splat_gpu_ms: median(&settled_stats.iter().filter_map(|s| s.splat_gpu_ms).collect::<Vec<_>>()),
            fill_gpu_ms: median(&settled_stats.iter().filter_map(|s| s.fill_gpu_ms).collect::<Vec<_>>()),
            shade_ms: median(&shade_ms).unwrap_or_default(),
            cpu_ms: median(&cpu_ms).unwrap_or_default(),
            holes: depth_hole_stats(&depth, size.0 as usize, size.1 as usize).holes,
        };
        paths.push(PathSummary {
            splat: format!("{splat:?}").to_lowercase(),
            // At least one frame, so the medians over every frame exist.
            median_frame_ms: median(&ms).unwrap_or_default(),
            p95_frame_ms: p95(&ms),
            median_gpu_ms: median(&gpu),
            median_splat_gpu_ms: median(&splat_gpu),
            median_fill_gpu_ms: median(&fill_gpu),
            points_per_second: median(&pps).unwrap_or_default(),
            splat_points_per_second: median(&splat_pps),
            median_points_drawn: median(&drawn).unwrap_or_default(),
            total_bytes_uploaded: stats.iter().map(|s| s.bytes_uploaded).sum(),
            median_holes: median(&pictures.iter().map(|p| p.holes).collect::<Vec<_>>()).unwrap_or_default(),
            median_coverage: median(&pictures.iter().map(|p| p.coverage).collect::<Vec<_>>()).unwrap_or_default(),
            hierarchy: session.hierarchy_loaded(),
            settled_median_frame_ms: median(&settled).unwrap_or_default(),
            settled_points_drawn: converged.points_drawn,
            settled: settled_parts,
            frames: stats,
        });
    }
    Ok(RenderBench {
        dataset,
        adapter: ctx.describe(),
        machine: super::machine(),
        width: size.0,
        height: size.1,
        point_budget: options.point_budget,
        blend: settings.blend,
        fill: settings.fill,
        normals: settings.normals,
        paths,
    })
}

impl RenderBench {
    pub fn table(&self) -> String {
        let mut out = String::from(
            "| splat | frames | median ms | p95 ms | p95/median | settled median ms | settled splat / fill / shade ms | settled holes | median GPU ms | median splat GPU ms | median fill GPU ms | median points drawn | M points/s | splat M points/s | MB uploaded | holes | coverage | hierarchy KB read |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
        );
        for p in &self.paths {
            out += &format!(
                "| {} | {} | {:.1} | {:.1} | {:.2} | {:.1} | {} / {} / {:.1} | {:.2} % | {} | {} | {} | {:.0} | {:.2} | {} | {:.1} | {:.1} % | {:.1} % | {:.0} of {:.0} |\n",
                p.splat,
                p.frames.len(),
                p.median_frame_ms,
                p.p95_frame_ms,
                p.p95_frame_ms / p.median_frame_ms,
                p.settled_median_frame_ms,
                ms_or_dash(p.settled.splat_gpu_ms),
                ms_or_dash(p.settled.fill_gpu_ms),
                p.settled.shade_ms,
                100.0 * p.settled.holes,
                ms_or_dash(p.median_gpu_ms),
                ms_or_dash(p.median_splat_gpu_ms),
                ms_or_dash(p.median_fill_gpu_ms),
                p.median_points_drawn,
                p.points_per_second / 1e6,
                p.splat_points_per_second.map_or_else(|| "-".into(), |v| format!("{:.2}", v / 1e6)),
                p.total_bytes_uploaded as f64 / 1e6,
                100.0 * p.median_holes,
                100.0 * p.median_coverage,
                p.hierarchy.hierarchy_bytes_loaded as f64 / 1e3,
                p.hierarchy.hierarchy_bytes as f64 / 1e3,
            );
        }
        out
    }
}

fn ms_or_dash(ms: Option<f64>) -> String {
    ms.map_or_else(|| "-".into(), |g| format!("{g:.1}"))
}
