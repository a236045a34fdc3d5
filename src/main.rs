//! The `pointao` command line: one subcommand per job, each a thin layer over the library.

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use pointao::camera::{Camera, CameraPath};
use pointao::convert::{ConvertOptions, Sampling};
use pointao::dataset::{AttributeKind, Dataset, ExportFilter};
use pointao::progress::{count, Progress};
use pointao::render::{FrameParams, RenderContext, Renderer, SplatMode};
use pointao::session::{output_image, Aov, Session, SessionOptions};
use pointao::shading::{AoParams, ShadeParams, Shading, ShadingPass};
use pointao::stream::ColorMode;
use pointao::synth::SynthConfig;
use std::path::{Path, PathBuf};

#[derive(Parser)]
#[command(name = "pointao", version, about = "Out-of-core LiDAR point cloud streaming renderer with PointAO")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Write a deterministic synthetic airborne LiDAR scene (terrain, river, buildings, trees, a suspension bridge).
    Synth(SynthArgs),
    /// Convert LAS/LAZ tiles (files or folders) into an octree dataset.
    Convert(ConvertArgs),
    /// Describe a LAS/LAZ file or a dataset folder.
    Info {
        path: PathBuf,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Write a dataset's points back to LAS/LAZ, optionally only a box or the top levels.
    Export(ExportArgs),
    /// Render a view (or a camera path) of a dataset to PNG, headless, after every node it needs is loaded.
    Render(RenderArgs),
    /// Fly through a dataset in a window: WASD/QE move, mouse drag looks, wheel sets speed; a panel and HUD.
    View(ViewArgs),
    /// Synthesise the default scene, convert it and describe the result.
    Demo(DemoArgs),
    /// Benchmarks.
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Args)]
struct SynthArgs {
    /// Output file; `.laz` compresses.
    #[arg(short, long)]
    output: PathBuf,
    /// Exact number of points.
    #[arg(long, default_value_t = 15_000_000)]
    points: u64,
    /// Scene seed; 1 is the headline scan (a Golden Gate-like bridge over a river).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// LAS offset X,Y,Z (default UTM-sized: 550000,4180000,0).
    #[arg(long, value_parser = parse_vec3)]
    offset: Option<[f64; 3]>,
    /// LAS scale for all axes, metres per integer step.
    #[arg(long, default_value_t = 0.001)]
    scale: f64,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Clone)]
struct ConvertSettings {
    /// Attributes to store besides positions, comma-separated (intensity, returns, classification,
    /// scan_angle, user_data, point_source_id, gps_time, rgb, nir, waveform, extra_bytes).
    /// Default: all the input has. Leave out extra_bytes to drop extra bytes.
    #[arg(long, value_delimiter = ',')]
    attributes: Option<Vec<String>>,
    /// How inner nodes pick their points: poisson (minimum distance, best quality) or random (faster).
    #[arg(long, value_enum, default_value_t = Sampling::Poisson)]
    sampling: Sampling,
    /// Peak memory to plan for, e.g. 2G, 512M, 1500000000.
    #[arg(long, default_value = "2G", value_parser = parse_bytes)]
    memory_limit: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Split nodes holding more points than this.
    #[arg(long, default_value_t = 20_000)]
    max_leaf_points: usize,
    /// Largest chunk indexed in memory (default: derived from --memory-limit). For tuning.
    #[arg(long, hide = true)]
    max_chunk_points: Option<u64>,
}

impl ConvertSettings {
    fn options(&self, progress: bool, force: bool) -> Result<ConvertOptions> {
        let attributes = match &self.attributes {
            None => None,
            Some(names) => Some(
                names
                    .iter()
                    .map(|n| AttributeKind::from_name(n).with_context(|| format!("unknown attribute {n:?}")))
                    .collect::<Result<Vec<_>>>()?,
            ),
        };
        if self.max_leaf_points == 0 {
            bail!("--max-leaf-points must be at least 1");
        }
        let defaults = ConvertOptions::default();
        Ok(ConvertOptions {
            attributes,
            sampling: self.sampling,
            memory_limit: self.memory_limit,
            threads: self.threads.unwrap_or(defaults.threads).max(1),
            force,
            progress,
            max_leaf_points: self.max_leaf_points,
            max_chunk_points: self.max_chunk_points,
        })
    }
}

#[derive(Args)]
struct ConvertArgs {
    /// LAS/LAZ files, or folders of them.
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Output dataset folder.
    #[arg(short, long)]
    output: PathBuf,
    /// Replace an existing dataset (kept until the new one is complete).
    #[arg(long)]
    force: bool,
    #[command(flatten)]
    settings: ConvertSettings,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct ExportArgs {
    dataset: PathBuf,
    /// Output file; `.laz` compresses.
    #[arg(short, long)]
    output: PathBuf,
    /// Keep points inside MINX,MINY,MINZ,MAXX,MAXY,MAXZ (world coordinates, inclusive).
    #[arg(long, value_delimiter = ',', num_args = 6)]
    bbox: Option<Vec<f64>>,
    /// Keep only levels 0..=L (a coarser cloud).
    #[arg(long)]
    max_level: Option<u8>,
    /// Replace an existing file.
    #[arg(long)]
    force: bool,
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Toggle {
    Off,
    On,
}

/// Shading settings shared by `render`, `view` and `demo`.
#[derive(Args, Clone)]
struct ShadingArgs {
    /// Shading of the G-buffer: PointAO (local detail and global relations at once), SSAO, Eye-Dome Lighting, Phong with a headlight, or none.
    #[arg(long, value_enum, default_value_t = Shading::PointAo)]
    shading: Shading,
    /// PointAO: hemispheres S_r (radii growing as j² + j·r0).
    #[arg(long, default_value_t = 3)]
    ao_hemispheres: u32,
    /// PointAO: samples per hemisphere S_h.
    #[arg(long, default_value_t = 32)]
    ao_samples: u32,
    /// PointAO: r0 of the radius factor j² + j·r0.
    #[arg(long, default_value_t = 1.0)]
    ao_r0: f32,
    /// PointAO: darkening, colour × (1 − strength × AO).
    #[arg(long, default_value_t = 1.0)]
    ao_strength: f32,
    /// PointAO: edge-aware blur of the AO term.
    #[arg(long, value_enum, default_value_t = Toggle::Off)]
    ao_blur: Toggle,
}

impl ShadingArgs {
    fn params(&self, fov_y: f32) -> ShadeParams {
        let mut p = ShadeParams::new(self.shading, fov_y);
        p.ao = AoParams {
            hemispheres: self.ao_hemispheres,
            samples: self.ao_samples,
            r0: self.ao_r0,
            strength: self.ao_strength,
            blur: self.ao_blur == Toggle::On,
            ..p.ao
        };
        p
    }
}

/// View settings shared by `render`, `view` and the render benchmark.
#[derive(Args, Clone)]
struct ViewSettings {
    /// Image size, WIDTHxHEIGHT.
    #[arg(long, default_value = "1280x720", value_parser = parse_size)]
    size: (u32, u32),
    /// Vertical field of view, degrees.
    #[arg(long, default_value_t = 60.0)]
    fov: f64,
    /// How points are coloured (rgb falls back to elevation where a scan has no colour).
    #[arg(long, value_enum, default_value_t = ColorMode::Rgb)]
    color: ColorMode,
    /// Splat path: instanced round quads, or the compute rasterizer for ~1-pixel points.
    #[arg(long, value_enum, default_value_t = SplatMode::Quad)]
    splat: SplatMode,
    /// Most points drawn per frame.
    #[arg(long, default_value_t = 5_000_000)]
    point_budget: u64,
    /// Nodes projecting smaller than this many pixels are skipped.
    #[arg(long, default_value_t = 40.0)]
    min_node_px: f64,
    #[command(flatten)]
    shading: ShadingArgs,
    /// Splat diameter as a multiple of the node spacing (quad path); poisson
    /// neighbours sit 1–1.5 spacings apart, so 1.5 closes most gaps.
    #[arg(long, default_value_t = 1.5)]
    point_size: f32,
}

impl ViewSettings {
    fn session(&self) -> SessionOptions {
        SessionOptions {
            point_budget: self.point_budget,
            min_node_px: self.min_node_px,
            color: self.color,
            ..SessionOptions::default()
        }
    }

    fn frame_params(&self, camera: &Camera) -> FrameParams {
        FrameParams {
            point_size: self.point_size,
            ..FrameParams::new(camera, self.size.0, self.size.1).with_splat(self.splat)
        }
    }
}

#[derive(Args)]
struct RenderArgs {
    dataset: PathBuf,
    /// Output PNG, or a folder for `--path` frames.
    #[arg(short, long)]
    output: PathBuf,
    /// Camera position X,Y,Z in the dataset's world coordinates (default: frame the whole scan).
    #[arg(long, value_parser = parse_vec3, requires = "target")]
    eye: Option<[f64; 3]>,
    /// Point the camera looks at, X,Y,Z.
    #[arg(long, value_parser = parse_vec3, requires = "eye")]
    target: Option<[f64; 3]>,
    /// Render a camera path (JSON keyframes) as numbered PNGs into the output folder.
    #[arg(long)]
    path: Option<PathBuf>,
    /// Frames along `--path`.
    #[arg(long, default_value_t = 60)]
    frames: usize,
    /// Which G-buffer layer to write.
    #[arg(long, value_enum, default_value_t = Aov::Color)]
    aov: Aov,
    #[command(flatten)]
    view: ViewSettings,
    /// Print the frame's statistics as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct ViewArgs {
    dataset: PathBuf,
    /// Scripted run (tests): render N frames along `--path` (default: a fly-through), save the last, exit.
    #[arg(long)]
    frames: Option<usize>,
    /// Where the scripted run saves its last frame (PNG).
    #[arg(long, requires = "frames")]
    screenshot: Option<PathBuf>,
    /// Camera path JSON for the scripted run.
    #[arg(long)]
    path: Option<PathBuf>,
    #[command(flatten)]
    view: ViewSettings,
}

impl ViewArgs {
    fn options(&self) -> Result<pointao::view::ViewerOptions> {
        let path = self.path.as_deref().map(CameraPath::load).transpose().map_err(anyhow::Error::msg)?;
        Ok(pointao::view::ViewerOptions {
            session: self.view.session(),
            splat: self.view.splat,
            point_size: self.view.point_size,
            fov_y_degrees: self.view.fov,
            size: self.view.size,
            frames: self.frames,
            path,
            screenshot: self.screenshot.clone(),
            shading: self.view.shading.params(self.view.fov.to_radians() as f32),
        })
    }
}

#[derive(Args)]
struct DemoArgs {
    /// Points in the demo scene.
    #[arg(long, default_value_t = 15_000_000)]
    points: u64,
    /// Folder for the scene, the dataset and the fly-through frames.
    #[arg(long, default_value = "demo-out")]
    out: PathBuf,
    /// Frames of the fly-through.
    #[arg(long, default_value_t = 24)]
    frames: usize,
    /// Point budget of the fly-through frames.
    #[arg(long, default_value_t = 1_000_000)]
    point_budget: u64,
    /// Do not open the viewer at the end, even when a display exists.
    #[arg(long)]
    no_window: bool,
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Point budget against accuracy: per budget, the converged frame's time and its error against the full-detail image.
    Lod {
        dataset: PathBuf,
        /// Camera position X,Y,Z (default: a low view from the default fly-through).
        #[arg(long, value_parser = parse_vec3, requires = "target")]
        eye: Option<[f64; 3]>,
        #[arg(long, value_parser = parse_vec3, requires = "eye")]
        target: Option<[f64; 3]>,
        /// Budgets to measure, comma-separated.
        #[arg(long, value_delimiter = ',', default_values_t = [100_000u64, 250_000, 500_000, 1_000_000, 2_000_000, 5_000_000])]
        budgets: Vec<u64>,
        /// Still frames timed per budget (the median is kept).
        #[arg(long, default_value_t = 3)]
        repeats: usize,
        #[command(flatten)]
        view: ViewSettings,
        #[arg(long)]
        json: bool,
    },
    /// Shading cost against accuracy: every PointAO/SSAO/EDL setting of a grid on one converged view, timed, and
    /// compared with a ray-traced ground truth and with a converged PointAO (S_h = 1024).
    Ao {
        dataset: PathBuf,
        /// Camera position X,Y,Z (default: a low view from the default fly-through).
        #[arg(long, value_parser = parse_vec3, requires = "target")]
        eye: Option<[f64; 3]>,
        #[arg(long, value_parser = parse_vec3, requires = "eye")]
        target: Option<[f64; 3]>,
        /// Rays per pixel of the ground truth.
        #[arg(long, default_value_t = 64)]
        rays: u32,
        /// Ground truth: occluders farther than this from the surface (world units, metres) do not count.
        /// Unset: any occluder counts (global AO). A few metres measures local detail only.
        #[arg(long)]
        truth_distance: Option<f64>,
        /// Timed repeats per setting (the median is kept).
        #[arg(long, default_value_t = 3)]
        repeats: u32,
        /// Write the error-against-ms plot here (PNG), beside it NAME_converged.png against the converged PointAO,
        /// and NAME_terms.png: the truth beside the default PointAO, SSAO and EDL terms after their fit.
        #[arg(long)]
        plot: Option<PathBuf>,
        #[command(flatten)]
        view: ViewSettings,
        #[arg(long)]
        json: bool,
    },
    /// Fly a camera path through a dataset from a cold start: per frame ms, points, nodes, bytes uploaded; median and p95 per splat path.
    Render {
        dataset: PathBuf,
        /// Camera path JSON (default: a fly-through across the scan).
        #[arg(long)]
        path: Option<PathBuf>,
        /// Frames along the path.
        #[arg(long, default_value_t = 120)]
        frames: usize,
        /// Splat paths to measure (default: both).
        #[arg(long, value_enum, value_delimiter = ',', default_values_t = [SplatMode::Quad, SplatMode::Compute])]
        splats: Vec<SplatMode>,
        #[command(flatten)]
        view: ViewSettings,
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
        #[arg(long)]
        json: bool,
    },
}

fn parse_vec3(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> =
        s.split(',').map(|t| t.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|e| e.to_string())?;
    match v[..] {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok([x, y, z]),
        _ => Err(format!("expected three finite numbers X,Y,Z, got {s:?}")),
    }
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(|| format!("expected WIDTHxHEIGHT, got {s:?}"))?;
    let (w, h): (u32, u32) = (
        w.trim().parse().map_err(|_| format!("bad width in {s:?}"))?,
        h.trim().parse().map_err(|_| format!("bad height in {s:?}"))?,
    );
    if w == 0 || h == 0 || w > 16384 || h > 16384 {
        return Err(format!("size must be 1..16384 on each side, got {s:?}"));
    }
    Ok((w, h))
}

fn parse_bytes(s: &str) -> Result<u64, String> {
    let t = s.trim().to_ascii_uppercase();
    let t = t.trim_end_matches("IB").trim_end_matches('B');
    let (num, mult) = match t.chars().last() {
        Some('K') => (&t[..t.len() - 1], 1u64 << 10),
        Some('M') => (&t[..t.len() - 1], 1 << 20),
        Some('G') => (&t[..t.len() - 1], 1 << 30),
        Some('T') => (&t[..t.len() - 1], 1 << 40),
        _ => (t, 1),
    };
    let v: f64 = num.trim().parse().map_err(|_| format!("not a size: {s:?} (try 2G or 512M)"))?;
    if !(v.is_finite() && v > 0.0) {
        return Err(format!("size must be positive: {s:?}"));
    }
    Ok((v * mult as f64) as u64)
}

fn main() {
    let cli = Cli::parse();
    if let Err(e) = run(cli) {
        eprintln!("pointao: {e:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Synth(a) => synth(&a),
        Command::Convert(a) => {
            let opts = a.settings.options(!a.quiet && !a.json, a.force)?;
            let report = pointao::convert::convert(&a.inputs, &a.output, &opts)?;
            if a.json {
                let mut v = serde_json::to_value(&report)?;
                v["peak_rss_bytes"] = serde_json::json!(pointao::bench::memory::peak_rss_bytes());
                println!("{}", serde_json::to_string_pretty(&v)?);
            } else {
                for n in &report.notes {
                    eprintln!("note: {n}");
                }
                println!(
                    "converted {} points in {:.2} s ({:.2} M pts/s) into {} nodes, {} levels, {:.1} bytes/point: {}",
                    count(report.points),
                    report.seconds,
                    report.points as f64 / report.seconds.max(1e-9) / 1e6,
                    count(report.nodes),
                    report.levels,
                    report.dataset_bytes as f64 / report.points.max(1) as f64,
                    a.output.display()
                );
            }
            Ok(())
        }
        Command::Info { path, json } => {
            let v = pointao::info::info(&path)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&v)?);
            } else {
                print!("{}", pointao::info::to_text(&v));
            }
            Ok(())
        }
        Command::Export(a) => {
            let ds = Dataset::open(&a.dataset)?;
            let bbox = a.bbox.map(|b| ([b[0], b[1], b[2]], [b[3], b[4], b[5]]));
            if let Some((lo, hi)) = bbox {
                if (0..3).any(|i| lo[i].is_nan() || hi[i].is_nan() || lo[i] > hi[i]) {
                    bail!("--bbox: each minimum must be at most its maximum");
                }
            }
            let filter = ExportFilter { bbox, max_level: a.max_level };
            let s = pointao::dataset::export(&ds, &a.output, &filter, a.force)?;
            if a.json {
                println!("{}", serde_json::to_string_pretty(&s)?);
            } else {
                println!("exported {} points from {} nodes to {}", count(s.points), count(s.nodes), a.output.display());
            }
            Ok(())
        }
        Command::Render(a) => render(&a),
        Command::View(a) => Ok(pointao::view::run_viewer(&a.dataset, a.options()?)?),
        Command::Demo(a) => demo(&a),
        Command::Bench(BenchCommand::Render { dataset, path, frames, splats, view, json }) => {
            let ds = std::sync::Arc::new(Dataset::open(&dataset)?);
            let path = match path {
                Some(p) => CameraPath::load(&p).map_err(anyhow::Error::msg)?,
                None => {
                    let b = ds.metadata.bounds.context("the dataset has no points")?;
                    CameraPath::flythrough(b.min.into(), b.max.into())
                }
            };
            let ctx = RenderContext::headless()?;
            let b = pointao::bench::render::bench_render(
                &ctx,
                ds,
                &path,
                frames,
                view.size,
                &splats,
                view.session(),
                view.point_size,
            )?;
            if json {
                println!("{}", serde_json::to_string_pretty(&b)?);
            } else {
                println!(
                    "adapter: {}\nmachine: {}\n{}x{}, point budget {}",
                    b.adapter,
                    b.machine,
                    b.width,
                    b.height,
                    count(b.point_budget)
                );
                print!("{}", b.table());
            }
            Ok(())
        }
        Command::Bench(BenchCommand::Lod { dataset, eye, target, budgets, repeats, view, json }) => {
            let mut session = Session::open(&dataset, view.session())?;
            let camera = bench_camera(&session, eye.zip(target), view.fov)?;
            let ctx = RenderContext::headless()?;
            let params = view.frame_params(&camera);
            let shade = view.shading.params(params.fov_y);
            let rows = pointao::bench::lod::bench_lod(
                &ctx,
                &mut session,
                &camera,
                &params,
                &shade,
                view.size,
                &budgets,
                repeats,
            )?;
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
        Command::Bench(BenchCommand::Ao { dataset, eye, target, rays, truth_distance, repeats, plot, view, json }) => {
            let truth = pointao::shading::truth::TruthParams {
                rays,
                max_distance: truth_distance.unwrap_or(f64::INFINITY),
                ..Default::default()
            };
            if truth.max_distance.is_nan() || truth.max_distance <= 0.0 {
                anyhow::bail!("--truth-distance must be a positive number of metres");
            }
            bench_ao(&dataset, eye.zip(target), &truth, repeats, plot.as_deref(), &view, json)
        }
        Command::Bench(BenchCommand::Convert { inputs, runs, scratch, settings, json }) => {
            let opts = settings.options(false, true)?;
            let scratch = scratch.unwrap_or_else(std::env::temp_dir);
            let b = pointao::bench::convert::bench_convert(&inputs, &scratch, &opts, runs)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&b)?);
            } else {
                println!("machine: {}", b.machine);
                println!("{}\n{}", b.table_header(), b.table_row());
            }
            Ok(())
        }
    }
}

/// The camera of the shading and LOD benches: as given, or a low view from the default fly-through.
fn bench_camera(session: &Session, eye_target: Option<([f64; 3], [f64; 3])>, fov: f64) -> Result<Camera> {
    Ok(match eye_target {
        Some((e, t)) => Camera::new(e.into(), t.into(), fov),
        None => {
            let b = session.dataset.metadata.bounds.context("the dataset has no points")?;
            let k = CameraPath::flythrough(b.min.into(), b.max.into()).keyframes[2];
            Camera::new(k.eye.into(), k.target.into(), fov)
        }
    })
}

/// `DIR/NAME.png` → `DIR/NAME_SUFFIX.png`.
fn sibling_png(p: &Path, suffix: &str) -> PathBuf {
    let stem = p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    p.with_file_name(format!("{stem}_{suffix}.png"))
}

fn bench_ao(
    dataset: &Path,
    eye_target: Option<([f64; 3], [f64; 3])>,
    truth_params: &pointao::shading::truth::TruthParams,
    repeats: u32,
    plot: Option<&Path>,
    view: &ViewSettings,
    json: bool,
) -> Result<()> {
    use pointao::shading::{bench, truth};
    let mut session = Session::open(dataset, view.session())?;
    let camera = bench_camera(&session, eye_target, view.fov)?;
    let ctx = RenderContext::headless()?;
    let (w, h) = view.size;
    let mut renderer = Renderer::new(&ctx, w, h);
    let params = view.frame_params(&camera);
    session.converge(&ctx, &mut renderer, &camera, &params)?;
    // Each point a sphere of its splat's radius (point size × its adaptive spacing / 2).
    let spheres: Vec<_> = session
        .selected_points(&camera, w, h)
        .into_iter()
        .map(|(p, spacing)| (p, f64::from(view.point_size) * spacing * 0.5))
        .collect();
    let (min_radius, max_radius) =
        spheres.iter().fold((f64::INFINITY, 0.0_f64), |(lo, hi), &(_, r)| (lo.min(r), hi.max(r)));
    let rays = truth_params.rays;
    let progress = Progress::new(!json);
    progress.println(&format!(
        "ground truth: {} points as spheres of {min_radius:.3}–{max_radius:.3} m, {rays} rays a pixel, occluders within {} m, {w}x{h}",
        count(spheres.len() as u64),
        truth_params.max_distance
    ));
    let t = truth::ground_truth_ao_spheres(&spheres, &camera, w, h, truth_params);
    let mut pass = ShadingPass::new(&ctx, w, h);
    let depth = renderer.read_linear_depth(&ctx)?;
    let grid = bench::default_grid(params.fov_y);
    let rows = bench::bench_ao(
        &ctx,
        &mut pass,
        bench::Source::Renderer(&renderer),
        &depth,
        Some((&t.ao, &t.depth)),
        &grid,
        repeats,
        params.fov_y,
    )?;
    progress.finish();
    let baseline = bench::truth_baseline(&t.ao, &t.depth, &depth, rays);
    if let Some(p) = plot {
        let references = [("A CONSTANT (NO AO)", baseline.constant_rmse), ("TRUTH NOISE", baseline.noise_rmse)];
        save_png(bench::plot(&rows, "RMSE against ray-traced AO vs ms per frame", |r| r.rmse_truth, &references), p)?;
        let converged = sibling_png(p, "converged");
        save_png(
            bench::plot(&rows, "RMSE against converged PointAO vs ms per frame", |r| Some(r.rmse_converged), &[]),
            &converged,
        )?;
        // What the numbers mean, to look at: the truth and the fitted terms of the defaults.
        let defaults: Vec<&bench::AoSetting> = grid
            .iter()
            .filter(|s| {
                matches!(
                    (s.method.as_str(), s.settings.as_str()),
                    ("pointao", "S_r=3 S_h=32") | ("ssao", "samples=96") | ("edl", _)
                )
            })
            .collect();
        let terms = sibling_png(p, "terms");
        let sheet = bench::fitted_terms_sheet(
            &ctx,
            &mut pass,
            bench::Source::Renderer(&renderer),
            &depth,
            (&t.ao, &t.depth),
            &defaults,
        )?;
        save_png(sheet, &terms)?;
    }
    if json {
        let v = serde_json::json!({
            "dataset": dataset.display().to_string(),
            "adapter": ctx.describe(),
            "machine": pointao::bench::machine(),
            "size": [w, h],
            "eye": camera.eye.to_array(),
            "target": camera.target.to_array(),
            "truth": {
                "rays": rays,
                "points": spheres.len(),
                "min_radius": min_radius,
                "max_radius": max_radius,
                "max_distance": truth_params.max_distance.is_finite().then_some(truth_params.max_distance),
                "baseline": baseline,
            },
            "rows": rows,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!("machine: {}", pointao::bench::machine());
        println!(
            "truth on {} pixels: a constant scores RMSE {:.4} (no occlusion term at all); its sampling noise is {:.4} (the floor)",
            baseline.pixels, baseline.constant_rmse, baseline.noise_rmse
        );
        print!("{}", bench::markdown_table(&rows, &ctx.describe()));
    }
    Ok(())
}

fn synth(a: &SynthArgs) -> Result<()> {
    let defaults = SynthConfig::default();
    let config =
        SynthConfig { points: a.points, seed: a.seed, offset: a.offset.unwrap_or(defaults.offset), scale: a.scale };
    write_synth(&a.output, &config, !a.quiet && !a.json, a.json)
}

fn write_synth(path: &Path, config: &SynthConfig, show: bool, json: bool) -> Result<()> {
    let progress = Progress::new(show);
    progress.phase("synthesising", config.points);
    let mut last = 0;
    let t = std::time::Instant::now();
    let s = pointao::synth::write_scene(path, config, &mut |n| {
        progress.inc(n - last);
        last = n;
    })?;
    progress.finish();
    if json {
        let v = serde_json::json!({
            "path": path.display().to_string(),
            "points": s.points,
            "seed": config.seed,
            "seconds": t.elapsed().as_secs_f64(),
            "bounds": {"min": s.min, "max": s.max},
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    println!(
        "wrote {} points in {:.2} s to {} (x {:.1}..{:.1}, y {:.1}..{:.1}, z {:.1}..{:.1})",
        count(s.points),
        t.elapsed().as_secs_f64(),
        path.display(),
        s.min[0],
        s.max[0],
        s.min[1],
        s.max[1],
        s.min[2],
        s.max[2]
    );
    Ok(())
}

fn save_png(img: image::RgbaImage, path: &Path) -> Result<()> {
    img.save(path).with_context(|| format!("cannot write {}", path.display()))
}

/// Renders `frames` converged frames along `path` as `DIR/frame_NNNN.png`.
#[allow(clippy::too_many_arguments)]
fn render_path(
    session: &mut Session,
    ctx: &RenderContext,
    renderer: &mut Renderer,
    path: &CameraPath,
    frames: usize,
    dir: &Path,
    aov: Aov,
    view: &ViewSettings,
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
        session.converge(ctx, renderer, &camera, &params)?;
        let image = output_image(ctx, renderer, &mut pass, &view.shading.params(params.fov_y), aov)?;
        save_png(image, &dir.join(format!("frame_{i:04}.png")))?;
        progress.inc(1);
    }
    progress.finish();
    Ok(())
}

fn render(a: &RenderArgs) -> Result<()> {
    let mut session = Session::open(&a.dataset, a.view.session())?;
    let ctx = RenderContext::headless()?;
    let (w, h) = a.view.size;
    let mut renderer = Renderer::new(&ctx, w, h);
    let aspect = f64::from(w) / f64::from(h);
    if let Some(path_file) = &a.path {
        let path = CameraPath::load(path_file).map_err(anyhow::Error::msg)?;
        render_path(&mut session, &ctx, &mut renderer, &path, a.frames, &a.output, a.aov, &a.view)?;
        println!("rendered {} frames into {} on {}", a.frames.max(1), a.output.display(), ctx.describe());
        return Ok(());
    }
    let camera = match (a.eye, a.target) {
        (Some(e), Some(t)) => Camera::new(e.into(), t.into(), a.view.fov),
        _ => session.framing_camera(a.view.fov, aspect),
    };
    let params = a.view.frame_params(&camera);
    let stats = session.converge(&ctx, &mut renderer, &camera, &params)?;
    let image = output_image(&ctx, &renderer, &mut None, &a.view.shading.params(params.fov_y), a.aov)?;
    save_png(image, &a.output)?;
    if a.json {
        let mut v = serde_json::to_value(&stats)?;
        v["adapter"] = serde_json::json!(ctx.describe());
        v["output"] = serde_json::json!(a.output.display().to_string());
        v["eye"] = serde_json::json!(camera.eye.to_array());
        v["target"] = serde_json::json!(camera.target.to_array());
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    println!(
        "rendered {} points in {} nodes to {} ({}x{}, {:?} splats) on {}",
        count(stats.points_drawn),
        stats.nodes_drawn,
        a.output.display(),
        w,
        h,
        a.view.splat,
        ctx.describe()
    );
    Ok(())
}

fn demo(a: &DemoArgs) -> Result<()> {
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    let scene = a.out.join("scene.las");
    let config = SynthConfig { points: a.points, ..SynthConfig::default() };
    let reuse = pointao::las::InputFile::open(&scene).is_ok_and(|f| f.points() == a.points);
    if reuse {
        println!("reusing {} ({} points)", scene.display(), count(a.points));
    } else {
        write_synth(&scene, &config, true, false)?;
    }
    let dataset = a.out.join("scene.octree");
    let opts = ConvertOptions { progress: true, force: true, ..ConvertOptions::default() };
    let report = pointao::convert::convert(&[scene], &dataset, &opts)?;
    println!(
        "converted {} points in {:.2} s ({:.2} M pts/s): {}",
        count(report.points),
        report.seconds,
        report.points as f64 / report.seconds / 1e6,
        dataset.display()
    );
    print!("{}", pointao::info::to_text(&pointao::info::info(&dataset)?));

    // A short fly-through, converged frame by frame.
    let view = ViewSettings {
        size: (960, 540),
        fov: 60.0,
        color: ColorMode::Rgb,
        splat: SplatMode::Quad,
        point_budget: a.point_budget,
        min_node_px: 40.0,
        point_size: 1.5,
        shading: ShadingArgs {
            shading: Shading::PointAo,
            ao_hemispheres: 3,
            ao_samples: 32,
            ao_r0: 1.0,
            ao_strength: 1.0,
            ao_blur: Toggle::Off,
        },
    };
    let mut session = Session::open(&dataset, view.session())?;
    let ctx = RenderContext::headless()?;
    let mut renderer = Renderer::new(&ctx, view.size.0, view.size.1);
    let b = session.dataset.metadata.bounds.context("the scene has no points")?;
    let path = CameraPath::flythrough(b.min.into(), b.max.into());
    let dir = a.out.join("flythrough");
    render_path(&mut session, &ctx, &mut renderer, &path, a.frames, &dir, Aov::Color, &view)?;
    println!("fly-through: {} frames in {} ({})", a.frames, dir.display(), ctx.describe());

    // The same view with every shading, side by side, as the PointAO slides compare them.
    let (w, h) = (640, 360);
    renderer.resize(&ctx, w, h);
    let camera = Camera::new(path.keyframes[2].eye.into(), path.keyframes[2].target.into(), 60.0);
    let params = FrameParams { point_size: view.point_size, ..FrameParams::new(&camera, w, h).with_splat(view.splat) };
    session.converge(&ctx, &mut renderer, &camera, &params)?;
    let mut pass = ShadingPass::new(&ctx, w, h);
    let panels = pointao::shading::bench::shade_all(
        &ctx,
        &mut pass,
        pointao::shading::bench::Source::Renderer(&renderer),
        params.fov_y,
    )?;
    let sheet = a.out.join("contact_sheet.png");
    save_png(pointao::shading::bench::contact_sheet(&panels), &sheet)?;
    println!("shadings side by side: {}", sheet.display());
    drop((session, renderer, pass, ctx));

    if a.no_window || !pointao::view::display_available() {
        println!("no display (or --no-window): skipping the viewer; open it with `pointao view {}`", dataset.display());
        return Ok(());
    }
    let options = pointao::view::ViewerOptions {
        session: SessionOptions { point_budget: 2_000_000, ..SessionOptions::default() },
        point_size: 1.5,
        ..pointao::view::ViewerOptions::default()
    };
    Ok(pointao::view::run_viewer(&dataset, options)?)
}
