//! `pointao synth`: a deterministic synthetic airborne scan, streamed to LAS/LAZ.

use super::args::parse_vec3;
use anyhow::Result;
use clap::Args;
use pointao::progress::{count, Progress};
use pointao::synth::SynthConfig;
use std::path::{Path, PathBuf};

#[derive(Args)]
pub struct SynthArgs {
    /// Output file; `.laz` compresses.
    #[arg(short, long)]
    output: PathBuf,
    /// Exact number of points.
    #[arg(long, default_value_t = SynthConfig::default().points)]
    points: u64,
    /// Scene seed; 1 is the headline scan (a Golden Gate-like bridge over a river).
    #[arg(long, default_value_t = SynthConfig::default().seed)]
    seed: u64,
    /// LAS offset X,Y,Z (default UTM-sized: 550000,4180000,0).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    offset: Option<[f64; 3]>,
    /// LAS scale for all axes, metres per integer step.
    #[arg(long, default_value_t = SynthConfig::default().scale)]
    scale: f64,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(a: &SynthArgs) -> Result<()> {
    let defaults = SynthConfig::default();
    let config =
        SynthConfig { points: a.points, seed: a.seed, offset: a.offset.unwrap_or(defaults.offset), scale: a.scale };
    write(&a.output, &config, !a.quiet && !a.json, a.json)
}

/// Writes the scene with a progress bar, then a summary line (or JSON).
pub fn write(path: &Path, config: &SynthConfig, show: bool, json: bool) -> Result<()> {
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
