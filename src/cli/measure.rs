//! `pointao measure`: the measurements of a GeoJSON file (what the viewer
//! saves) recomputed against a dataset, so scripts get the same numbers
//! the viewer shows; a volume's point count is read from the dataset.

use super::args::{FilterArgs, RemoteArgs};
use anyhow::Result;
use clap::Args;
use pointao::dataset::Dataset;
use pointao::survey::geojson::{crs_name, load};
use pointao::survey::LinearUnit;
use std::path::PathBuf;

#[derive(Args)]
pub struct MeasureArgs {
    /// Dataset folder (written by `pointao convert`), a COPC file, or either at a URL.
    dataset: PathBuf,
    /// GeoJSON FeatureCollection of measurements (kinds point, distance, height, area, angle, volume; bookmarks are
    /// skipped), as the viewer saves them.
    #[arg(long, value_name = "FILE.geojson")]
    measurements: PathBuf,
    /// Which points a volume counts (the box is the volume's own).
    #[command(flatten)]
    filter: FilterArgs,
    /// Print one JSON object: the CRS, the unit and each measurement's values and label.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    remote: RemoteArgs,
}

pub fn run(a: &MeasureArgs) -> Result<()> {
    let file = load(&a.measurements)?;
    let ds = Dataset::open_with(&a.dataset, &a.remote.options())?;
    let crs = ds.metadata.crs.as_ref();
    let dataset_crs = crs_name(crs);
    if let (Some(f), Some(d)) = (&file.crs, &dataset_crs) {
        if f != d {
            eprintln!("warning: {} is in {f}, the dataset in {d}", a.measurements.display());
        }
    }
    let unit = LinearUnit::of(crs);
    let filter = a.filter.filter();
    let mut rows = Vec::new();
    for m in &file.measurements {
        let values = m.values_in(&ds, &filter)?;
        let label = m.label(&values, &unit);
        rows.push((m, values, label));
    }
    if a.json {
        let measurements: Vec<serde_json::Value> = rows
            .iter()
            .map(|(m, values, label)| {
                serde_json::json!({"kind": m.kind.name(), "name": m.name, "values": values, "label": label})
            })
            .collect();
        let v = serde_json::json!({"crs": dataset_crs, "unit": unit.symbol, "measurements": measurements});
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        for (m, _, label) in &rows {
            println!("{:<8} {label}", m.kind.name());
        }
    }
    Ok(())
}
