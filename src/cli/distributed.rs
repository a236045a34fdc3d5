//! `pointao plan` and `pointao merge`, the ends of a distributed conversion
//! (its middle is `pointao convert --plan --subset`): see docs/distributed.md.

use super::convert::ConvertSettings;
use anyhow::Result;
use clap::Args;
use pointao::convert::ConvertOptions;
use pointao::progress::count;
use std::path::{Path, PathBuf};

#[derive(Args)]
pub struct PlanArgs {
    /// LAS/LAZ files, or folders of them, on storage every machine reads at the same path; or URLs
    /// (s3://bucket/tiles/a.laz, s3://bucket/tiles/ for every LAS/LAZ there, https://host/a.las).
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// The plan file to write (JSON), read by every subset and the merge: a path, or a URL of object
    /// storage (s3://bucket/work/plan.json; credentials from AWS_*, GOOGLE_*, AZURE_* variables).
    #[arg(short, long, value_name = "PLAN.json")]
    output: PathBuf,
    /// Subsets to split the conversion into: one a task of the cluster's engine.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=1_000_000),
          required_unless_present = "count_share")]
    subsets: Option<u32>,
    /// Count only share K of M of the inputs (whole inputs, about 1/M of the points, K from 0) and
    /// write the counts to -o instead of a plan: the count pass split by input file, one task a
    /// share. Then `pointao plan ... --counts FILE...` makes the plan from them.
    #[arg(long, value_name = "K/M", value_parser = parse_share, conflicts_with_all = ["subsets", "counts"])]
    count_share: Option<(u32, u32)>,
    /// Make the plan from the counts files of every share (written by --count-share) instead of
    /// reading the points here: the same plan, byte for byte.
    #[arg(long, value_name = "FILE", num_args = 1..)]
    counts: Vec<PathBuf>,
    /// Replace an existing plan file.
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
pub struct MergeArgs {
    /// The plan the parts were built from (a path or a URL).
    #[arg(long, value_name = "PLAN.json")]
    plan: PathBuf,
    /// The part folders, one a subset of the plan, in any order: paths, or URLs of object storage.
    #[arg(required = true)]
    parts: Vec<PathBuf>,
    /// Output dataset folder, or a URL of object storage (s3://bucket/datasets/city), which
    /// `pointao view` and `render` then open by that URL.
    #[arg(short, long)]
    output: PathBuf,
    /// Replace an existing dataset (kept until the new one is complete; in object storage it is gone
    /// from the moment the new one's upload ends, there being no rename there).
    #[arg(long)]
    force: bool,
    /// Remove each part once the dataset is complete (only a part's own files: a folder holding
    /// anything else is kept, with a warning).
    #[arg(long)]
    remove_parts: bool,
    /// Worker threads, at least 1 (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

/// `K/M` of `--count-share`.
fn parse_share(s: &str) -> Result<(u32, u32), String> {
    let parsed = s.split_once('/').and_then(|(k, m)| Some((k.trim().parse().ok()?, m.trim().parse().ok()?)));
    match parsed {
        Some((k, m)) if k < m => Ok((k, m)),
        _ => Err(format!("{s:?}: give K/M with 0 <= K < M, e.g. 0/4")),
    }
}

pub fn run_plan(a: &PlanArgs) -> Result<()> {
    let opts = a.settings.options(!a.quiet && !a.json, a.force)?;
    let Some(subsets) = a.subsets else {
        let share = a.count_share.expect("clap asks for --subsets or --count-share");
        let r = pointao::convert::count_share(&a.inputs, &a.output, share, &opts)?;
        if a.json {
            println!("{}", serde_json::to_string_pretty(&r)?);
        } else {
            println!(
                "counted share {} of {}: {} points of {} inputs in {:.2} s: {}",
                share.0,
                share.1,
                count(r.points),
                r.inputs,
                r.seconds,
                a.output.display()
            );
        }
        return Ok(());
    };
    let r = pointao::convert::plan(&a.inputs, &a.output, subsets, &opts, &a.counts)?;
    for w in &r.warnings {
        eprintln!("warning: {w}");
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
        return Ok(());
    }
    let (lo, hi) = (r.subset_points.iter().min().unwrap_or(&0), r.subset_points.iter().max().unwrap_or(&0));
    println!(
        "planned {} points of {} inputs in {} chunks, {} page groups, {} subsets of {} to {} points in {:.2} s: {} (hash {})",
        count(r.points),
        r.inputs,
        r.chunks,
        r.page_groups,
        r.subsets,
        count(*lo),
        count(*hi),
        r.seconds,
        a.output.display(),
        r.plan_hash
    );
    Ok(())
}

pub fn run_subset(plan: &Path, subset: u32, out: &Path, opts: &ConvertOptions, json: bool) -> Result<()> {
    let r = pointao::convert::convert_subset(plan, subset, out, opts)?;
    for w in &r.warnings {
        eprintln!("warning: {w}");
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&r)?);
    } else if r.kept {
        println!(
            "subset {} of {}: part already complete for this plan, kept: {}",
            subset,
            r.subset.count,
            out.display()
        );
    } else {
        println!(
            "subset {} of {}: {} points ({} read of {} inputs) in {:.2} s into {} nodes and {} page groups: {}",
            subset,
            r.subset.count,
            count(r.points),
            r.inputs_read,
            r.inputs,
            r.seconds,
            count(r.nodes),
            r.page_groups,
            out.display()
        );
    }
    Ok(())
}

pub fn run_merge(a: &MergeArgs) -> Result<()> {
    let defaults = ConvertOptions::default();
    let opts = ConvertOptions {
        threads: a.threads.unwrap_or(defaults.threads),
        force: a.force,
        progress: !a.quiet && !a.json,
        ..defaults
    };
    let r = pointao::convert::merge(&a.plan, &a.parts, &a.output, &opts, a.remove_parts)?;
    for w in &r.warnings {
        eprintln!("warning: {w}");
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
        return Ok(());
    }
    let streamed = match r.bytes_streamed {
        0 => String::new(),
        n => format!(", {} bytes of blocks passed through", count(n)),
    };
    println!(
        "merged {} parts, {} points, in {:.2} s into {} nodes ({} sampled here), {} levels; read {} bytes of the parts{streamed}: {}",
        r.parts,
        count(r.points),
        r.seconds,
        count(r.nodes),
        count(r.merged_nodes),
        r.levels,
        count(r.bytes_read),
        a.output.display()
    );
    Ok(())
}
