//! `pointao render`: one converged headless frame (or a camera path) to PNG.

use super::args::{AovArg, CameraArgs, ViewArgs};
use super::save_png;
use anyhow::{bail, Context, Result};
use clap::Args;
use pointao::camera::{Camera, CameraPath};
use pointao::progress::{count, Progress};
use pointao::render::holes::depth_hole_stats;
use pointao::render::{RenderContext, Renderer};
use pointao::session::{output_image, output_image_timed, Aov, Session};
use pointao::shading::ShadingPass;
use std::path::{Path, PathBuf};

#[derive(Args)]
pub struct RenderArgs {
    /// Dataset folder (written by `pointao convert`), or a COPC file (`.copc.laz`).
    dataset: PathBuf,
    /// Output PNG, or a folder for `--path` frames.
    #[arg(short, long)]
    output: PathBuf,
    #[command(flatten)]
    camera: CameraArgs,
    /// Render a camera path (JSON keyframes) as numbered PNGs into the output folder.
    #[arg(long)]
    path: Option<PathBuf>,
    /// Frames along `--path`.
    #[arg(long, default_value_t = 60)]
    frames: usize,
    /// Which G-buffer layer to write.
    #[arg(long, value_enum, default_value_t = AovArg::Color)]
    aov: AovArg,
    #[command(flatten)]
    view: ViewArgs,
    /// Print the frame's statistics as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(a: &RenderArgs) -> Result<()> {
    a.view.validate()?;
    let mut session = Session::open(&a.dataset, a.view.session())?;
    let ctx = RenderContext::headless()?;
    let (w, h) = a.view.size;
    let mut renderer = Renderer::new(&ctx, w, h);
    let aspect = f64::from(w) / f64::from(h);
    if let Some(path_file) = &a.path {
        let path = CameraPath::load(path_file)?;
        render_path(&mut session, &ctx, &mut renderer, &path, a.frames, &a.output, a.aov.into(), &a.view)?;
        println!("rendered {} frames into {} on {}", a.frames.max(1), a.output.display(), ctx.describe());
        return Ok(());
    }
    let camera = match a.camera.eye_target() {
        Some((e, t)) => Camera::new(e.into(), t.into(), a.view.fov),
        None => session.framing_camera(a.view.fov, aspect),
    };
    let params = a.view.frame_params(&camera);
    let stats = session.converge(&ctx, &mut renderer, &camera, &params)?;
    // A node that cannot be loaded leaves the frame incomplete: no image, a non-zero exit naming it.
    let failed = stats.load_error();
    let mut shading_gpu_ms = None;
    if failed.is_none() {
        let shade = a.view.shading.params(params.fov_y);
        let (image, ms) = output_image_timed(&ctx, &renderer, &mut None, &shade, a.aov.into())?;
        shading_gpu_ms = ms;
        save_png(image, &a.output)?;
    }
    let holes = depth_hole_stats(&renderer.read_linear_depth(&ctx)?, w as usize, h as usize);
    if a.json {
        let mut v = serde_json::to_value(&stats)?;
        v["coverage"] = serde_json::json!(holes.coverage);
        v["holes"] = serde_json::json!(holes.holes);
        // The shading pass alone (null when no shading ran or the adapter has no timestamps).
        v["shading_gpu_ms"] = serde_json::json!(shading_gpu_ms);
        v["adapter"] = serde_json::json!(ctx.describe());
        v["output"] = serde_json::json!(a.output.display().to_string());
        v["eye"] = serde_json::json!(camera.eye.to_array());
        v["target"] = serde_json::json!(camera.target.to_array());
        println!("{}", serde_json::to_string_pretty(&v)?);
    }
    if let Some(e) = failed {
        bail!("{e}; {} not written", a.output.display());
    }
    if a.json {
        return Ok(());
    }
    println!(
        "rendered {} points in {} nodes to {} ({}x{}, {:?} splats; coverage {:.1}%, holes {:.1}%) on {}",
        count(stats.points_drawn),
        stats.nodes_drawn,
        a.output.display(),
        w,
        h,
        a.view.splat,
        holes.coverage * 100.0,
        holes.holes * 100.0,
        ctx.describe()
    );
    Ok(())
}

/// Renders `frames` converged frames along `path` as `DIR/frame_NNNN.png`.
#[allow(clippy::too_many_arguments)]
pub fn render_path(
    session: &mut Session,
    ctx: &RenderContext,
    renderer: &mut Renderer,
    path: &CameraPath,
    frames: usize,
    dir: &Path,
    aov: Aov,
    view: &ViewArgs,
) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let frames = frames.max(1);
    let progress = Progress::new(true);
    progress.phase("rendering", frames as u64);
    let mut pass: Option<ShadingPass> = None;
    for i in 0..frames {
        let t = if frames > 1 { i as f64 / (frames - 1) as f64 } else { 0.0 };
        let camera = path.sample(t);
        let params = view.frame_params(&camera);
        if let Some(e) = session.converge(ctx, renderer, &camera, &params)?.load_error() {
            bail!("{e}; frame {i} not written");
        }
        let image = output_image(ctx, renderer, &mut pass, &view.shading.params(params.fov_y), aov)?;
        save_png(image, &dir.join(format!("frame_{i:04}.png")))?;
        progress.inc(1);
    }
    progress.finish();
    Ok(())
}
