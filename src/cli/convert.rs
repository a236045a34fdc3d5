//! `pointao convert`, and the conversion settings `bench convert` shares.

use super::args::{parse_bytes, SamplingArg, Toggle};
use anyhow::{bail, Context, Result};
use clap::Args;
use pointao::convert::ConvertOptions;
use pointao::dataset::AttributeKind;
use pointao::progress::count;
use std::path::PathBuf;

/// How to convert; shared by `convert` and `bench convert`.
#[derive(Args, Clone)]
pub struct ConvertSettings {
    /// Attributes to store besides positions, comma-separated (intensity, returns, classification,
    /// scan_angle, user_data, point_source_id, gps_time, rgb, nir, waveform, extra_bytes).
    /// Default: all the input has. Leave out extra_bytes to drop extra bytes.
    #[arg(long, value_delimiter = ',')]
    attributes: Option<Vec<String>>,
    /// How inner nodes pick their points: poisson (minimum distance, best quality) or random (faster).
    #[arg(long, value_enum, default_value_t = SamplingArg::Poisson)]
    sampling: SamplingArg,
    /// Peak memory to plan for, e.g. 2G, 512M, 1500000000.
    #[arg(long, default_value = "2G", value_parser = parse_bytes)]
    memory_limit: u64,
    /// Worker threads, at least 1 (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Split nodes holding more points than this.
    #[arg(long, default_value_t = ConvertOptions::default().max_leaf_points)]
    max_leaf_points: usize,
    /// Largest chunk indexed in memory (default: derived from --memory-limit). For tuning.
    #[arg(long, hide = true)]
    max_chunk_points: Option<u64>,
    /// Store points on scale S (or SX,SY,SZ), moving those not on it to the nearest
    /// step; needed to merge tiles whose lattices share no common step. Reports how far points moved.
    #[arg(long, value_delimiter = ',', value_name = "S")]
    rescale: Option<Vec<f64>>,
    /// What to do with tiles in different coordinate systems.
    #[arg(long, value_enum, default_value_t = CrsMismatch::Refuse)]
    crs_mismatch: CrsMismatch,
    /// Compress node blocks (format version 3 or 4, about 15 bytes a point with every attribute);
    /// off writes uncompressed blocks (format version 2, the LAS record size a point).
    #[arg(long, value_enum, default_value_t = Toggle::On)]
    compression: Toggle,
    /// Store the hierarchy in pages of 4 levels that a viewer reads as it needs them
    /// (format version 4); off writes one flat hierarchy read whole (version 3).
    #[arg(long, value_enum, default_value_t = Toggle::On)]
    paging: Toggle,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CrsMismatch {
    /// Stop, naming each file's coordinate system.
    Refuse,
    /// Merge anyway, with a warning; the dataset keeps the first tile's CRS.
    Ignore,
}

impl ConvertSettings {
    /// Refuses every setting but --threads: with `what`, the plan fixes them.
    pub fn only_threads(&self, what: &str) -> Result<()> {
        let d = ConvertOptions::default();
        let given = [
            ("--attributes", self.attributes.is_some()),
            ("--sampling", !matches!(self.sampling, SamplingArg::Poisson)),
            ("--memory-limit", self.memory_limit != d.memory_limit),
            ("--max-leaf-points", self.max_leaf_points != d.max_leaf_points),
            ("--max-chunk-points", self.max_chunk_points.is_some()),
            ("--rescale", self.rescale.is_some()),
            ("--crs-mismatch", self.crs_mismatch != CrsMismatch::Refuse),
            ("--compression", !self.compression.on()),
            ("--paging", !self.paging.on()),
        ];
        match given.iter().find(|g| g.1) {
            Some((flag, _)) => bail!("{flag} with {what}: the plan fixes it (give it to `pointao plan`)"),
            None => Ok(()),
        }
    }

    pub fn options(&self, progress: bool, force: bool) -> Result<ConvertOptions> {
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
        let rescale = match self.rescale.as_deref() {
            None => None,
            Some(&[s]) => Some([s; 3]),
            Some(&[x, y, z]) => Some([x, y, z]),
            Some(_) => bail!("--rescale takes one scale or three (SX,SY,SZ)"),
        };
        let defaults = ConvertOptions::default();
        Ok(ConvertOptions {
            attributes,
            sampling: self.sampling.into(),
            memory_limit: self.memory_limit,
            threads: self.threads.unwrap_or(defaults.threads),
            force,
            clean_stale: None,
            progress,
            max_leaf_points: self.max_leaf_points,
            max_chunk_points: self.max_chunk_points,
            rescale,
            ignore_crs_mismatch: self.crs_mismatch == CrsMismatch::Ignore,
            compression: self.compression.on(),
            paging: self.paging.on(),
            phase_memory: defaults.phase_memory,
        })
    }
}

#[derive(Args)]
pub struct ConvertArgs {
    /// LAS/LAZ files, or folders of them (none with --plan: the plan names them).
    #[arg(required_unless_present = "plan", conflicts_with = "plan")]
    inputs: Vec<PathBuf>,
    /// Output dataset folder; with --plan, the part folder of the subset: a path, or a URL of
    /// object storage (s3://bucket/work/part-3) for a cluster that shares no file system.
    #[arg(short, long)]
    output: PathBuf,
    /// Build one subset of the plan PLAN.json (written by `pointao plan`) into a part for `pointao merge`,
    /// instead of a dataset. The plan fixes every conversion setting but --threads. A part already complete
    /// for this plan and subset at the output is kept (a retried task costs nothing).
    #[arg(long, value_name = "PLAN.json", requires = "subset")]
    plan: Option<PathBuf>,
    /// With --plan: which subset, 0 to N-1 (as SLURM_ARRAY_TASK_ID and JOB_COMPLETION_INDEX count).
    #[arg(long, value_name = "I", requires = "plan")]
    subset: Option<u32>,
    /// Replace an existing dataset (kept until the new one is complete).
    #[arg(long)]
    force: bool,
    /// Also remove staging folders that runs on other hosts left beside the
    /// output (a shared file system), and a part's unfinished attempts in
    /// object storage, once they are older than AGE (30m, 12h, 2d). Without it
    /// they are left alone, since their run may be alive.
    #[arg(long, value_name = "AGE", value_parser = super::args::parse_age)]
    clean_stale: Option<std::time::Duration>,
    #[command(flatten)]
    settings: ConvertSettings,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(a: &ConvertArgs) -> Result<()> {
    let opts = ConvertOptions { clean_stale: a.clean_stale, ..a.settings.options(!a.quiet && !a.json, a.force)? };
    if let (Some(plan), Some(subset)) = (&a.plan, a.subset) {
        a.settings.only_threads("--plan")?;
        return super::distributed::run_subset(plan, subset, &a.output, &opts, a.json);
    }
    let report = pointao::convert::convert(&a.inputs, &a.output, &opts)?;
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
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
    Ok(())
}
