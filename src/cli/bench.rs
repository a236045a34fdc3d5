//! `pointao bench …`: convert, render, LOD and AO benchmarks, each a table or `--json`.

use super::args::{CameraArgs, RemoteArgs, SplatArg, ViewArgs};
use super::convert::ConvertSettings;
use super::synth::SceneArg;
#[cfg(feature = "figures")]
use super::{save_png, sibling_png};
use anyhow::{Context, Result};
use clap::Subcommand;
use pointao::camera::{Camera, CameraPath};
use pointao::dataset::Dataset;
use pointao::progress::{count, Progress};
use pointao::remote::RemoteOptions;
use pointao::render::RenderContext;
use pointao::stream::Session;
use std::path::{Path, PathBuf};

#[derive(Subcommand)]
pub enum BenchCommand {
    /// Point budget against accuracy: per budget, the converged frame's time and its error against the full-detail image.
    Lod {
        /// Dataset folder (written by `pointao convert`), or a COPC file (`.copc.laz`).
        dataset: PathBuf,
        #[command(flatten)]
        camera: CameraArgs,
        /// Budgets to measure, comma-separated.
        #[arg(long, value_delimiter = ',', default_values_t = [100_000u64, 250_000, 500_000, 1_000_000, 2_000_000, 5_000_000])]
        budgets: Vec<u64>,
        /// Still frames timed per budget (the median is kept).
        #[arg(long, default_value_t = 3)]
        repeats: usize,
        #[command(flatten)]
        view: ViewArgs,
        /// Print the rows as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Shading cost against accuracy: every PointAO/SSAO/EDL setting of a grid on one converged view, timed, and
    /// compared with a ray-traced ground truth and with a converged PointAO (S_h = 1024).
    Ao {
        /// Dataset folder (written by `pointao convert`), or a COPC file (`.copc.laz`).
        dataset: PathBuf,
        #[command(flatten)]
        camera: CameraArgs,
        /// Rays per pixel of the ground truth.
        #[arg(long, default_value_t = 64)]
        rays: u32,
        /// Ground truth: occluders farther than this from the surface (world units, metres) do not count.
        /// Unset: any occluder counts (global AO). A few metres measures local detail only.
        #[arg(long)]
        truth_distance: Option<f64>,
        /// Timed rounds over the grid, every setting once a round (each keeps its median).
        #[arg(long, default_value_t = 3)]
        repeats: u32,
        /// Write the error-against-ms plot here (PNG), beside it NAME_converged.png against the converged PointAO,
        /// and NAME_terms.png: the truth beside the default PointAO, SSAO and EDL terms after their fit.
        #[arg(long)]
        plot: Option<PathBuf>,
        /// Size of the plots, WIDTHxHEIGHT (at least 480x300).
        #[arg(long, default_value = "900x560", value_parser = super::args::parse_size)]
        plot_size: (u32, u32),
        #[command(flatten)]
        view: ViewArgs,
        /// Print the rows as JSON.
        #[arg(long)]
        json: bool,
    },
    /// The methods on an analytic scene's exact G-buffer (no points, no GPU): each default term's CPU reference
    /// (and PointAO with --ao-solid on) against the exact AO cast at the scene's boxes, per region (all, crease,
    /// open ground, behind nearer objects).
    Analytic {
        /// The scenes (as `synth --scene` writes them, at the default offset), comma-separated.
        #[arg(long, value_enum, value_delimiter = ',', default_values_t = [SceneArg::Box])]
        scene: Vec<SceneArg>,
        /// Camera position and target in world coordinates, for every scene (default: each scene's own view).
        #[command(flatten)]
        camera: CameraArgs,
        /// Image size, WIDTHxHEIGHT.
        #[arg(long, default_value = "320x180", value_parser = super::args::parse_size)]
        size: (u32, u32),
        /// Vertical field of view, degrees.
        #[arg(long, default_value_t = 60.0)]
        fov: f64,
        /// Occlusion rays per pixel of the truth.
        #[arg(long, default_value_t = 256)]
        rays: u32,
        /// Truth: occluders farther than this from the surface (metres) do not count. Unset: any counts.
        #[arg(long)]
        truth_distance: Option<f64>,
        /// Write the truth as a grey visibility image (PNG; white = open, background black);
        /// with several scenes, one NAME_SCENE.png each.
        #[arg(long)]
        truth_png: Option<PathBuf>,
        /// Write a contact sheet (PNG), a row per scene: the exact AO beside PointAO (default, then with
        /// `--ao-solid on`), SSAO with a small and a large hemisphere, EDL and Phong, each term fitted to the
        /// truth (a·term + b) and drawn on its grey scale.
        #[arg(long)]
        sheet: Option<PathBuf>,
        /// Write a bar plot of each method's Pearson r per region (all, crease, behind), a panel per scene (PNG).
        #[arg(long)]
        plot: Option<PathBuf>,
        /// Also time every setting of `bench ao`'s grid on the GPU over each scene's exact G-buffer and write its
        /// error against ms (PNG; with several scenes, one NAME_SCENE.png each); the report gives each method's
        /// front and whether PointAO's lies below SSAO's and EDL's.
        #[arg(long)]
        front: Option<PathBuf>,
        /// Timed rounds over the grid with --front, every setting once a round (each keeps its median).
        #[arg(long, default_value_t = 5)]
        repeats: u32,
        /// Size of the plot, WIDTHxHEIGHT (at least 420x280; default 900x520, 450 wider a scene past two).
        #[arg(long, value_parser = super::args::parse_size)]
        plot_size: Option<(u32, u32)>,
        /// Print the scores as JSON (with several scenes, an array of one report each).
        #[arg(long)]
        json: bool,
    },
    /// Choose the shading defaults by measurement: PointAO and SSAO settings over a grid, each scored against the exact
    /// AO of the stairs, trench and tower from five views (the box held out and reported beside), on the G-buffer the
    /// renderer splats from the scenes' points and on their exact one. Prints the best settings and the defaults' rank.
    Tune {
        /// Which G-buffers the terms read: the renderer's, splatted from points (what a user sees), the exact one (the
        /// methods' own error), or both, ranked by the mean of their r.
        #[arg(long, value_enum, default_value_t = PipelineArg::Both)]
        pipeline: PipelineArg,
        /// Which methods' grids to run.
        #[arg(long, value_enum, value_delimiter = ',', default_values_t = [MethodArg::Pointao, MethodArg::Ssao])]
        method: Vec<MethodArg>,
        /// Image size, WIDTHxHEIGHT.
        #[arg(long, default_value = "320x180", value_parser = super::args::parse_size)]
        size: (u32, u32),
        /// Occlusion rays per pixel of the truth.
        #[arg(long, default_value_t = 256)]
        rays: u32,
        /// Truth: occluders farther than this from the surface count not (metres; the box's height).
        #[arg(long, default_value_t = 2.0)]
        truth_distance: f64,
        /// Rows printed per method (the default's row is printed too).
        #[arg(long, default_value_t = 8)]
        top: usize,
        /// Folder for the scenes' LAS files and datasets (default: a temporary folder, removed after).
        #[arg(long)]
        scratch: Option<PathBuf>,
        /// Print every setting's scores as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Fly a camera path through a dataset from a cold start: per frame ms, points, nodes, bytes uploaded; median and p95 per splat path.
    Render {
        /// Dataset folder (written by `pointao convert`), a COPC file (`.copc.laz`), or either at a URL.
        dataset: PathBuf,
        /// Camera path JSON (default: a fly-through across the scan).
        #[arg(long)]
        path: Option<PathBuf>,
        /// Frames along the path.
        #[arg(long, default_value_t = 120)]
        frames: usize,
        /// Splat paths to measure (default: both).
        #[arg(long, value_enum, value_delimiter = ',', default_values_t = [SplatArg::Quad, SplatArg::Compute])]
        splats: Vec<SplatArg>,
        #[command(flatten)]
        view: ViewArgs,
        #[command(flatten)]
        remote: RemoteArgs,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// The default synthetic scene at several sizes, each converted and flown through: time, peak RSS and bytes a point against N, frame time at a fixed budget, a table and a plot.
    Scale {
        /// Input sizes in points, comma-separated (500e6 writes 18 GB of LAS).
        #[arg(long, value_delimiter = ',', default_values_t = [15_000_000u64, 150_000_000], value_parser = super::args::parse_count)]
        points: Vec<u64>,
        /// Folder for the LAS inputs (kept, and reused by the next run when they are the same scene) and the datasets.
        #[arg(long)]
        scratch: PathBuf,
        /// Conversions per size (the median is reported).
        #[arg(long, default_value_t = 1)]
        runs: usize,
        /// Frames along the fly-through at each size.
        #[arg(long, default_value_t = 30)]
        frames: usize,
        /// Keep each size's dataset in the scratch folder (default: removed once measured).
        #[arg(long)]
        keep_datasets: bool,
        /// Write the four panels (time, RSS, bytes a point, frame time against N) as a PNG.
        #[arg(long)]
        plot: Option<PathBuf>,
        /// Plot size, WIDTHxHEIGHT.
        #[arg(long, default_value = "1000x700", value_parser = super::args::parse_size)]
        plot_size: (u32, u32),
        #[command(flatten)]
        settings: ConvertSettings,
        #[command(flatten)]
        view: ViewArgs,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Convert a LAS/LAZ input several times: points/s, seconds per phase, peak RSS, bytes per point.
    Convert {
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        /// Number of runs (the median is reported).
        #[arg(long, default_value_t = 3)]
        runs: usize,
        /// Folder for the scratch dataset (default: the system temp folder).
        #[arg(long)]
        scratch: Option<PathBuf>,
        #[command(flatten)]
        settings: ConvertSettings,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
}

/// `bench tune --pipeline`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PipelineArg {
    /// Both, ranked by the mean of their r (how the defaults were chosen).
    Both,
    /// The renderer's G-buffer, splatted from the scenes written as points.
    Splatted,
    /// The truth's own depth and normals (the methods' error alone).
    Exact,
}

/// `bench tune --method`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MethodArg {
    Pointao,
    Ssao,
}

pub fn run(b: BenchCommand) -> Result<()> {
    match b {
        BenchCommand::Render { dataset, path, frames, splats, view, remote, json } => {
            view.validate()?;
            render(&dataset, path.as_deref(), frames, &splats, &view, &remote.options(), json)
        }
        BenchCommand::Lod { dataset, camera, budgets, repeats, view, json } => {
            view.validate()?;
            lod(&dataset, camera, &budgets, repeats, &view, json)
        }
        BenchCommand::Tune { pipeline, method, size, rays, truth_distance, top, scratch, json } => {
            if truth_distance.is_nan() || truth_distance <= 0.0 {
                anyhow::bail!("--truth-distance must be a positive number of metres, got {truth_distance}");
            }
            tune(pipeline, &method, size, rays, truth_distance, top, scratch.as_deref(), json)
        }
        BenchCommand::Convert { inputs, runs, scratch, settings, json } => {
            let opts = settings.options(false, true)?;
            let scratch = scratch.unwrap_or_else(std::env::temp_dir);
            let out = scratch.join(format!("pointao-bench-{}", std::process::id()));
            let b = pointao::bench::convert::bench_convert(&inputs, &out, &opts, runs, false)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&b)?);
            } else {
                println!("machine: {}", b.machine);
                println!("{}\n{}", b.table_header(), b.table_row());
            }
            Ok(())
        }
        figures => run_figures(figures),
    }
}

/// The benches that draw figures (`ao`, `analytic`, `scale`): the `figures` feature.
#[cfg(not(feature = "figures"))]
fn run_figures(_: BenchCommand) -> Result<()> {
    anyhow::bail!("this bench draws figures: this pointao was built without the `figures` feature (cargo build --features figures)")
}

#[cfg(feature = "figures")]
fn run_figures(b: BenchCommand) -> Result<()> {
    match b {
        BenchCommand::Ao { dataset, camera, rays, truth_distance, repeats, plot, plot_size, view, json } => {
            view.validate()?;
            check_plot_size(plot_size, pointao::bench::ao::MIN_PLOT_SIZE)?;
            let truth = pointao::shading::truth::TruthParams {
                rays,
                max_distance: truth_distance.unwrap_or(f64::INFINITY),
                ..Default::default()
            };
            if truth.max_distance.is_nan() || truth.max_distance <= 0.0 {
                anyhow::bail!("--truth-distance must be a positive number of metres");
            }
            ao(&dataset, camera, &truth, repeats, plot.as_deref().map(|p| (p, plot_size)), &view, json)
        }
        BenchCommand::Analytic {
            scene,
            camera,
            size,
            fov,
            rays,
            truth_distance,
            truth_png,
            sheet,
            plot,
            front,
            repeats,
            plot_size,
            json,
        } => {
            let Some(kinds) = scene.iter().map(|s| s.analytic()).collect::<Option<Vec<_>>>() else {
                anyhow::bail!(
                    "bench analytic needs analytic scenes (box, stairs, trench, tower), not the airborne scan"
                );
            };
            let distance = truth_distance.unwrap_or(f64::INFINITY);
            if distance.is_nan() || distance <= 0.0 {
                anyhow::bail!("--truth-distance must be a positive number of metres");
            }
            if !(fov > 0.0 && fov < 180.0) {
                anyhow::bail!("--fov must be between 0 and 180 degrees, got {fov}");
            }
            let (w, h) = pointao::bench::analytic::PLOT_SIZE;
            let plot_size = plot_size.unwrap_or((w.max(450 * kinds.len() as u32), h));
            check_plot_size(plot_size, pointao::bench::analytic::MIN_PLOT_SIZE)?;
            let truth = pointao::shading::truth::TruthParams { rays, max_distance: distance, ..Default::default() };
            let views = kinds
                .into_iter()
                .map(|kind| {
                    let config = pointao::synth::AnalyticConfig { scene: kind, ..Default::default() };
                    let (eye, target) =
                        camera.eye_target().map_or_else(|| config.world_view(), |(e, t)| (e.into(), t.into()));
                    (config, Camera::new(eye, target, fov))
                })
                .collect::<Vec<_>>();
            let outputs = AnalyticOutputs {
                truth_png: truth_png.as_deref(),
                sheet: sheet.as_deref(),
                plot: plot.as_deref().map(|p| (p, plot_size)),
                front: front.as_deref().map(|p| (p, repeats)),
            };
            analytic(&views, size, &truth, &outputs, json)
        }
        BenchCommand::Scale { points, scratch, runs, frames, keep_datasets, plot, plot_size, settings, view, json } => {
            view.validate()?;
            check_plot_size(plot_size, pointao::bench::scale::MIN_PLOT_SIZE)?;
            let opts = pointao::bench::scale::ScaleOptions {
                sizes: points,
                scratch,
                convert: settings.options(false, true)?,
                runs,
                frames,
                image: view.size,
                splat: view.splat.into(),
                session: view.session(),
                frame: view.frame_settings(),
                shade: view.shading.params(0.0),
                remove_datasets: !keep_datasets,
                progress: !json,
            };
            let b = pointao::bench::scale::bench_scale(RenderContext::headless, &opts)?;
            if let Some(p) = &plot {
                save_png(pointao::bench::scale::plot(&b, plot_size)?, p)?;
            }
            if json {
                println!("{}", serde_json::to_string_pretty(&b)?);
            } else {
                let adapter = b.rows.first().map_or("", |r| r.render.adapter.as_str());
                println!("machine: {}\nadapter: {adapter}", b.machine);
                print!("{}", b.table());
            }
            Ok(())
        }
        _ => unreachable!("run() dispatches the benches that draw no figure"),
    }
}

fn render(
    dataset: &Path,
    path: Option<&Path>,
    frames: usize,
    splats: &[SplatArg],
    view: &ViewArgs,
    remote: &RemoteOptions,
    json: bool,
) -> Result<()> {
    // Paged: each splat path opens the dataset anew and reads only the pages its view reaches.
    let open = || -> Result<_> { Ok(std::sync::Arc::new(Dataset::open_paged_with(dataset, remote)?)) };
    let path = match path {
        Some(p) => CameraPath::load(p)?,
        None => {
            let b = open()?.metadata.bounds.context("the dataset has no points")?;
            CameraPath::flythrough(b.min.into(), b.max.into())
        }
    };
    let ctx = RenderContext::headless()?;
    let splats: Vec<_> = splats.iter().map(|&s| s.into()).collect();
    let b = pointao::bench::render::bench_render(
        &ctx,
        open,
        &path,
        frames,
        view.size,
        &splats,
        view.session(),
        view.frame_settings(),
        &view.shading.params(0.0),
    )?;
    if json {
        println!("{}", serde_json::to_string_pretty(&b)?);
    } else {
        println!(
            "adapter: {}\nmachine: {}\n{}x{}, point budget {}, blend {}, fill {}, normals {}",
            b.adapter,
            b.machine,
            b.width,
            b.height,
            count(b.point_budget),
            if b.blend { "on" } else { "off" },
            if b.fill { "on" } else { "off" },
            if b.normals { "fitted" } else { "skipped (the shading reads none)" }
        );
        print!("{}", b.table());
    }
    Ok(())
}

fn lod(dataset: &Path, camera: CameraArgs, budgets: &[u64], repeats: usize, view: &ViewArgs, json: bool) -> Result<()> {
    let mut session = Session::open(dataset, view.session())?;
    let camera = bench_camera(&session, camera, view.fov)?;
    let ctx = RenderContext::headless()?;
    let params = view.frame_params(&camera);
    let shade = view.shading.params(params.fov_y);
    let rows =
        pointao::bench::lod::bench_lod(&ctx, &mut session, &camera, &params, &shade, view.size, budgets, repeats)?;
    if json {
        let v = serde_json::json!({
            "dataset": dataset.display().to_string(),
            "adapter": ctx.describe(),
            "machine": pointao::bench::machine(),
            "size": [view.size.0, view.size.1],
            "shading": shade.shading.name(),
            "rows": rows,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!("adapter: {}\nmachine: {}", ctx.describe(), pointao::bench::machine());
        print!("{}", pointao::bench::lod::table(&rows));
    }
    Ok(())
}

/// The camera of the shading and LOD benches: as given, or a low view from the default fly-through.
fn bench_camera(session: &Session, camera: CameraArgs, fov: f64) -> Result<Camera> {
    Ok(match camera.eye_target() {
        Some((e, t)) => Camera::new(e.into(), t.into(), fov),
        None => {
            let b = session.dataset.metadata.bounds.context("the dataset has no points")?;
            let k = CameraPath::flythrough(b.min.into(), b.max.into()).keyframes[2];
            Camera::new(k.eye.into(), k.target.into(), fov)
        }
    })
}

#[cfg(feature = "figures")]
fn ao(
    dataset: &Path,
    camera: CameraArgs,
    truth_params: &pointao::shading::truth::TruthParams,
    repeats: u32,
    plot: Option<(&Path, (u32, u32))>,
    view: &ViewArgs,
    json: bool,
) -> Result<()> {
    use pointao::bench::ao_scan::{bench_scan, ScanAoError};
    let mut session = Session::open(dataset, view.session())?;
    let camera = bench_camera(&session, camera, view.fov)?;
    let ctx = RenderContext::headless()?;
    let params = view.frame_params(&camera);
    let plot_size = plot.map(|(_, size)| size);
    let run = bench_scan(&ctx, &mut session, &camera, &params, view.size, truth_params, repeats, plot_size, !json);
    let (b, figures) = run.map_err(|e| match (e, plot) {
        (ScanAoError::Plot(e), Some((p, _))) => anyhow::anyhow!("cannot draw {}: {e}", p.display()),
        (e, _) => e.into(),
    })?;
    if let (Some((p, _)), Some(f)) = (plot, figures) {
        save_png(f.errors, p)?;
        save_png(f.converged, &sibling_png(p, "converged"))?;
        save_png(f.terms, &sibling_png(p, "terms"))?;
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&b.json(&dataset.display().to_string()))?);
    } else {
        print!("{}", b.report());
    }
    Ok(())
}

#[cfg(feature = "figures")]
/// The plot sizes are checked before any work, so a bad one costs nothing.
fn check_plot_size((w, h): (u32, u32), (min_w, min_h): (u32, u32)) -> Result<()> {
    if w < min_w || h < min_h {
        anyhow::bail!("--plot-size {w}x{h} is too small for the plot's labels: it must be at least {min_w}x{min_h}");
    }
    Ok(())
}

#[cfg(feature = "figures")]
/// The images `bench analytic` writes, each where asked.
struct AnalyticOutputs<'a> {
    truth_png: Option<&'a Path>,
    sheet: Option<&'a Path>,
    plot: Option<(&'a Path, (u32, u32))>,
    /// The error-against-ms plot and the timed runs a setting.
    front: Option<(&'a Path, u32)>,
}

#[cfg(feature = "figures")]
fn analytic(
    views: &[(pointao::synth::AnalyticConfig, Camera)],
    size: (u32, u32),
    params: &pointao::shading::truth::TruthParams,
    outputs: &AnalyticOutputs<'_>,
    json: bool,
) -> Result<()> {
    use pointao::bench::analytic;
    let benches: Vec<_> =
        views.iter().map(|(config, camera)| analytic::bench_analytic(config, camera, size, params)).collect();
    // Everything is drawn before anything is written, so a failure leaves no partial output.
    let cannot_draw = |p: &Path| format!("cannot draw {}", p.display());
    let figure = outputs
        .plot
        .map(|(p, plot_size)| analytic::plot(&benches, plot_size).with_context(|| cannot_draw(p)).map(|f| (p, f)))
        .transpose()?;
    let sheet =
        outputs.sheet.map(|p| analytic::sheet(&benches).with_context(|| cannot_draw(p)).map(|f| (p, f))).transpose()?;
    if let Some((p, sheet)) = sheet {
        save_png(sheet, p)?;
    }
    let path_of = |p: &Path, b: &analytic::AnalyticBench| {
        if benches.len() == 1 {
            p.to_path_buf()
        } else {
            sibling_png(p, b.scene)
        }
    };
    if let Some(p) = outputs.truth_png {
        for b in &benches {
            save_png(b.truth_image(), &path_of(p, b))?;
        }
    }
    let (mut fronts, mut front_figures) = (Vec::new(), Vec::new());
    if let Some((p, repeats)) = outputs.front {
        let ctx = RenderContext::headless()?;
        for b in &benches {
            let grid = pointao::bench::ao::default_grid(b.camera.fov_y as f32);
            let f = analytic::front(&ctx, b, &grid, repeats)?;
            let figure = f.plot(b).map_err(|e| anyhow::anyhow!("{}: {e}", cannot_draw(p)))?;
            front_figures.push((figure, path_of(p, b)));
            fronts.push(f);
        }
    }
    if let Some((p, figure)) = figure {
        save_png(figure, p)?;
    }
    for (figure, path) in front_figures {
        save_png(figure, &path)?;
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&analytic::json(&benches, &fronts))?);
    } else {
        for b in &benches {
            print!("{}", b.table());
        }
        for f in &fronts {
            print!("{}", f.table());
        }
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn tune(
    pipeline: PipelineArg,
    methods: &[MethodArg],
    size: (u32, u32),
    rays: u32,
    truth_distance: f64,
    top: usize,
    scratch: Option<&Path>,
    json: bool,
) -> Result<()> {
    use pointao::bench::tune;
    let truth = pointao::shading::truth::TruthParams { rays, max_distance: truth_distance, ..Default::default() };
    let progress = Progress::new(!json);
    progress.println("casting the truth and drawing the G-buffers of 4 scenes × 5 views …");
    let temp = tempdir_for_tune(scratch)?;
    let ctx = match pipeline {
        PipelineArg::Both | PipelineArg::Splatted => Some(RenderContext::headless()?),
        PipelineArg::Exact => None,
    };
    let splatting = ctx.as_ref().map(|ctx| tune::Splatting { ctx, scratch: temp.path() });
    let fov = pointao::camera::DEFAULT_FOV_DEGREES;
    let sets = tune::sets(size, fov, &truth, splatting.as_ref(), pipeline == PipelineArg::Both)?;
    let rankings: Vec<_> = methods
        .iter()
        .map(|m| {
            let method = match m {
                MethodArg::Pointao => tune::Method::PointAo,
                MethodArg::Ssao => tune::Method::Ssao,
            };
            tune::rank_method(&sets, method, &progress)
        })
        .collect();
    progress.finish();
    if json {
        let name = format!("{pipeline:?}").to_lowercase();
        let v: Vec<_> = rankings.iter().map(|r| r.json(&name)).collect();
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        print!("{}", tune::table(&sets, &rankings, top, size, &truth));
    }
    Ok(())
}

/// The folder `bench tune` writes the scenes to: the user's, kept, or a temporary one.
fn tempdir_for_tune(scratch: Option<&Path>) -> Result<TuneScratch> {
    Ok(match scratch {
        Some(p) => {
            std::fs::create_dir_all(p).with_context(|| format!("cannot create {}", p.display()))?;
            TuneScratch::Kept(p.to_path_buf())
        }
        None => TuneScratch::Temp(tempfile::tempdir().context("cannot create a temporary folder")?),
    })
}

enum TuneScratch {
    Kept(PathBuf),
    Temp(tempfile::TempDir),
}

impl TuneScratch {
    fn path(&self) -> &Path {
        match self {
            TuneScratch::Kept(p) => p,
            TuneScratch::Temp(t) => t.path(),
        }
    }
}
