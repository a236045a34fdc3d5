//! `pointao profile`: a cross-section of a dataset along a line, every
//! full-resolution point of the strip, as a side-view PNG, a CSV or LAS/LAZ.

use super::args::{parse_numbers, parse_size, FilterArgs, RemoteArgs, ReplaceArgs};
use anyhow::Result;
use clap::Args;
use pointao::dataset::Dataset;
use pointao::progress::{count, number, Progress};
use pointao::survey::{profile, PlotOptions, Strip};
use std::path::PathBuf;

#[derive(Args)]
pub struct ProfileArgs {
    /// Dataset folder (written by `pointao convert`), a COPC file, or either at a URL.
    dataset: PathBuf,
    /// The profile's line X0,Y0,X1,Y1 in world coordinates (the dataset's CRS); distance runs from X0,Y0.
    #[arg(long, value_name = "X0,Y0,X1,Y1", value_parser = parse_line, allow_hyphen_values = true)]
    line: [f64; 4],
    /// Width of the strip across the line, in the CRS's unit: points at most W/2 from it in xy are kept.
    #[arg(long, value_name = "W", value_parser = parse_positive, allow_hyphen_values = true)]
    width: f64,
    /// Output file by its suffix: `.png` a side view (distance against z, coloured by class), `.csv` one row a point
    /// sorted by distance, `.las`/`.laz` the points losslessly.
    #[arg(short, long)]
    output: PathBuf,
    #[command(flatten)]
    filter: FilterArgs,
    /// Size of the PNG, pixels.
    #[arg(long, value_name = "WxH", default_value = "1600x600", value_parser = parse_size)]
    size: (u32, u32),
    /// Vertical exaggeration of the PNG: a unit of z is this many times the pixels of a unit along (1: true shapes).
    #[arg(long, value_name = "E", default_value_t = 1.0, value_parser = parse_positive)]
    exaggeration: f64,
    #[command(flatten)]
    replace: ReplaceArgs,
    /// Print the summary as one JSON object (and no progress bar).
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    remote: RemoteArgs,
}

/// `X0,Y0,X1,Y1`: four finite numbers, the two ends apart.
fn parse_line(s: &str) -> Result<[f64; 4], String> {
    let v = parse_numbers(s, 4)?;
    let line = [v[0], v[1], v[2], v[3]];
    Strip::new(line, 1.0).map_err(|e| e.to_string())?;
    Ok(line)
}

/// A positive finite number (a width, an exaggeration).
fn parse_positive(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("{s:?} is not a positive number")),
    }
}

pub fn run(a: &ProfileArgs) -> Result<()> {
    let strip = Strip::new(a.line, a.width)?;
    let ds = Dataset::open_with(&a.dataset, &a.remote.options())?;
    let plot = PlotOptions { size: a.size, exaggeration: a.exaggeration };
    let progress = Progress::new(!a.json);
    let s = profile(&ds, &a.output, &strip, &a.filter.filter(), &plot, a.replace.replace(), &progress)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&s)?);
    } else {
        let z = match (s.z_min, s.z_max) {
            (Some(lo), Some(hi)) => format!(", z {}..{}", number(lo), number(hi)),
            _ => String::new(),
        };
        println!(
            "wrote {} points of a {:.3} long, {} wide strip to {}{z}",
            count(s.points),
            s.length,
            number(s.width),
            s.output.display()
        );
    }
    Ok(())
}
