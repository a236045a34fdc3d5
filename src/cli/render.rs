//! `pointao render`: one converged headless frame (or a camera path) to PNG.

use super::args::{AovArg, CameraArgs, RemoteArgs, ViewArgs};
use super::save_png;
use anyhow::{bail, Context, Result};
use clap::Args;
use pointao::bench::ao::Source;
use pointao::camera::{Camera, CameraPath};
use pointao::progress::{count, Progress};
use pointao::render::holes::depth_hole_stats;
use pointao::render::{RenderContext, Renderer};
use pointao::shading::ShadingPass;
use pointao::stream::{output_image, output_image_timed, Aov, Session};
use pointao::survey::SurveyFile;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Args)]
pub struct RenderArgs {
    /// Dataset folder (written by `pointao convert`), a COPC file (`.copc.laz`), or either at a URL.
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
    #[command(flatten)]
    remote: RemoteArgs,
    /// Print the frame's statistics as JSON, with coverage, holes and the
    /// shading pass's ms a frame (shading_ms: GPU timestamps, or on a CPU
    /// adapter the wall clock of 4 more frames; shading_timing says which)
    #[arg(long)]
    json: bool,
    /// Before the final frame, draw frames as the viewer does (never waiting
    /// for a load) until the view is complete, and report `first_frame_ms`
    /// (the first frame with points) and `settled_ms` (every selected node drawn).
    #[arg(long)]
    streamed: bool,
    /// Draw the colour legend into the frame's bottom-left corner: the ramp
    /// with its range and unit, or each class in view with its ASPRS name and count.
    #[arg(long)]
    legend: bool,
    /// Draw the measurements of this GeoJSON file (as the viewer saves them) into the frame, with their labels.
    #[arg(long, value_name = "FILE.geojson")]
    measurements: Option<PathBuf>,
}

pub fn run(a: &RenderArgs) -> Result<()> {
    let started = Instant::now();
    a.view.validate()?;
    // A measurements file is read before anything is rendered: a bad one is one line, and no image.
    let survey = a.measurements.as_deref().map(pointao::survey::geojson::load).transpose()?;
    let mut session = Session::open_with(&a.dataset, a.view.session(), &a.remote.options())?;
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
    let timing = if a.streamed {
        Some(stream_until_settled(&mut session, &ctx, &mut renderer, &camera, &params, started)?)
    } else {
        None
    };
    let stats = session.converge(&ctx, &mut renderer, &camera, &params)?;
    // A node that cannot be loaded leaves the frame incomplete: no image, a non-zero exit naming it.
    let failed = stats.load_error();
    // The shading pass's cost a frame and its clock, when it ran and --json asks.
    let mut shading_time = None;
    if failed.is_none() {
        let shade = a.view.shading.params(params.fov_y);
        let mut pass = None;
        let (mut image, _) = output_image_timed(&ctx, &renderer, &mut pass, &shade, a.aov.into())?;
        if let Some(survey) = &survey {
            draw_measurements(&mut image, &camera, survey, &session)?;
        }
        if a.legend {
            draw_legend(&mut image, session.legend())?;
        }
        save_png(image, &a.output)?;
        if let (true, Some(pass)) = (a.json, pass.as_mut()) {
            shading_time = Some(pointao::bench::ao::time(&ctx, pass, Source::Renderer(&renderer), &shade)?);
        }
    }
    let holes = depth_hole_stats(&renderer.read_linear_depth(&ctx)?, w as usize, h as usize);
    if a.json {
        let mut v = serde_json::to_value(&stats)?;
        v["coverage"] = serde_json::json!(holes.coverage);
        v["holes"] = serde_json::json!(holes.holes);
        // The shading pass alone as `bench ao` times it (null when no
        // shading ran): GPU timestamps, or on a CPU adapter, whose
        // timestamps do not follow the work, the wall clock.
        v["shading_ms"] = serde_json::json!(shading_time.map(|t| t.0));
        v["shading_timing"] = serde_json::json!(shading_time.map(|t| t.1));
        v["shading_gpu_ms"] = serde_json::json!(shading_time.filter(|t| t.1 == "gpu").map(|t| t.0));
        if let Some(t) = timing {
            v["first_frame_ms"] = serde_json::json!(t.first_frame_ms);
            v["settled_ms"] = serde_json::json!(t.settled_ms);
            v["streamed_frames"] = serde_json::json!(t.frames);
        }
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

/// How long a streamed view took to show points and to settle, from the command's start.
#[derive(Clone, Copy)]
struct StreamTiming {
    /// The first frame that drew points; `None` if none did.
    first_frame_ms: Option<f64>,
    /// Every selected node drawn (or the failed ones known and nothing in flight).
    settled_ms: f64,
    frames: u64,
}

/// Most frames a streamed view may take to settle: a view that never does is an error, not a hang.
const MAX_STREAMED_FRAMES: u64 = 100_000;

/// Draws frames without waiting for loads, as the viewer's loop does, until the view settles.
fn stream_until_settled(
    session: &mut Session,
    ctx: &RenderContext,
    renderer: &mut Renderer,
    camera: &Camera,
    params: &pointao::render::FrameParams,
    started: Instant,
) -> Result<StreamTiming> {
    let ms = || started.elapsed().as_secs_f64() * 1e3;
    let mut first_frame_ms = None;
    for frames in 1..=MAX_STREAMED_FRAMES {
        let s = session.frame(ctx, renderer, camera, params, false)?;
        if s.points_drawn > 0 && first_frame_ms.is_none() {
            first_frame_ms = Some(ms());
        }
        let idle = s.loads_in_flight == 0 && s.pages_arrived == 0;
        if s.complete || (!s.failed_nodes.is_empty() && idle) {
            return Ok(StreamTiming { first_frame_ms, settled_ms: ms(), frames });
        }
    }
    bail!("the view did not settle in {MAX_STREAMED_FRAMES} frames")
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

/// `render --measurements`: a survey file's measurements drawn into the frame of `camera`.
#[cfg(feature = "figures")]
fn draw_measurements(
    image: &mut image::RgbaImage,
    camera: &Camera,
    survey: &SurveyFile,
    session: &Session,
) -> Result<()> {
    let unit = pointao::survey::measure::LinearUnit::of(session.dataset.metadata.crs.as_ref());
    pointao::survey::overlay::draw_measurements(image, camera, &survey.measurements, &unit)?;
    Ok(())
}

#[cfg(not(feature = "figures"))]
fn draw_measurements(_: &mut image::RgbaImage, _: &Camera, _: &SurveyFile, _: &Session) -> Result<()> {
    bail!("render --measurements draws text: build with the `figures` feature (on by default)")
}

/// `render --legend`: the legend of the colours in effect into the frame (RGB has none).
#[cfg(feature = "figures")]
fn draw_legend(image: &mut image::RgbaImage, legend: Option<pointao::stream::Legend>) -> Result<()> {
    if let Some(legend) = legend {
        pointao::stream::colour_legend::draw_legend(image, &legend)?;
    }
    Ok(())
}

#[cfg(not(feature = "figures"))]
fn draw_legend(_: &mut image::RgbaImage, _: Option<pointao::stream::Legend>) -> Result<()> {
    bail!("render --legend draws text: build with the `figures` feature (on by default)")
}
