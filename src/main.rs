//! The `pointao` command line: one subcommand per job, each a thin layer over the library.

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use pointao::convert::{ConvertOptions, Sampling};
use pointao::dataset::{AttributeKind, Dataset, ExportFilter};
use pointao::progress::{count, Progress};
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

#[derive(Args)]
struct DemoArgs {
    /// Points in the demo scene.
    #[arg(long, default_value_t = 15_000_000)]
    points: u64,
    /// Folder for the scene and dataset.
    #[arg(long, default_value = "demo-out")]
    out: PathBuf,
}

#[derive(Subcommand)]
enum BenchCommand {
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
        Command::Demo(a) => demo(&a),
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

fn synth(a: &SynthArgs) -> Result<()> {
    let defaults = SynthConfig::default();
    let config =
        SynthConfig { points: a.points, seed: a.seed, offset: a.offset.unwrap_or(defaults.offset), scale: a.scale };
    write_synth(&a.output, &config, !a.quiet)
}

fn write_synth(path: &Path, config: &SynthConfig, show: bool) -> Result<()> {
    let progress = Progress::new(show);
    progress.phase("synthesising", config.points);
    let mut last = 0;
    let t = std::time::Instant::now();
    let s = pointao::synth::write_scene(path, config, &mut |n| {
        progress.inc(n - last);
        last = n;
    })?;
    progress.finish();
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

fn demo(a: &DemoArgs) -> Result<()> {
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    let scene = a.out.join("scene.las");
    let config = SynthConfig { points: a.points, ..SynthConfig::default() };
    let reuse = pointao::las::InputFile::open(&scene).is_ok_and(|f| f.points() == a.points);
    if reuse {
        println!("reusing {} ({} points)", scene.display(), count(a.points));
    } else {
        write_synth(&scene, &config, true)?;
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
    Ok(())
}
