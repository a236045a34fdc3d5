//! `pointao export`: a dataset's points back out to LAS/LAZ, or to COPC,
//! all of them or those a clip box, classes or returns keep (like PDAL's crop and range filters).

use super::args::{FilterArgs, RemoteArgs, ReplaceArgs};
use anyhow::Result;
use clap::Args;
use pointao::dataset::{Dataset, ExportFilter};
use pointao::progress::count;
use std::path::PathBuf;

#[derive(Args)]
pub struct ExportArgs {
    /// Dataset folder (written by `pointao convert`), a COPC file, or either at a URL.
    dataset: PathBuf,
    /// Output file; `.laz` compresses; `.copc.laz` writes COPC 1.0 (one LAZ chunk per octree node).
    #[arg(short, long)]
    output: PathBuf,
    #[command(flatten)]
    filter: FilterArgs,
    /// Keep only levels 0..=L (a coarser cloud).
    #[arg(long)]
    max_level: Option<u8>,
    #[command(flatten)]
    replace: ReplaceArgs,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    remote: RemoteArgs,
}

pub fn run(a: &ExportArgs) -> Result<()> {
    let ds = Dataset::open_with(&a.dataset, &a.remote.options())?;
    let filter = ExportFilter { points: a.filter.filter(), max_level: a.max_level, region: None };
    let s = pointao::dataset::export(&ds, &a.output, &filter, a.replace.replace())?;
    for w in &s.warnings {
        eprintln!("warning: {w}");
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&s)?);
    } else {
        println!("exported {} points from {} nodes to {}", count(s.points), count(s.nodes), a.output.display());
    }
    Ok(())
}
