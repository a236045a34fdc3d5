//! `pointao bench convert`: throughput, phase times, peak memory and size on disk.

use super::{median, memory};
use crate::convert::{convert, ConvertError, ConvertOptions};
use serde::Serialize;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Serialize)]
pub struct ConvertRun {
    pub seconds: f64,
    pub points_per_second: f64,
    pub phases: Vec<(String, f64)>,
    pub peak_rss_bytes: Option<u64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct ConvertBench {
    pub input: String,
    pub input_bytes: u64,
    pub machine: String,
    pub points: u64,
    pub sampling: String,
    pub threads: usize,
    pub memory_limit: u64,
    pub runs: Vec<ConvertRun>,
    pub median_seconds: f64,
    pub median_points_per_second: f64,
    /// Median wall seconds per phase, in pipeline order.
    pub median_phases: Vec<(String, f64)>,
    pub max_peak_rss_bytes: Option<u64>,
    pub dataset_bytes: u64,
    pub bytes_per_point: f64,
    pub nodes: u64,
    pub levels: u32,
}

/// Converts `inputs` `runs` times into a scratch folder under `scratch`.
pub fn bench_convert(
    inputs: &[PathBuf],
    scratch: &Path,
    opts: &ConvertOptions,
    runs: usize,
) -> Result<ConvertBench, ConvertError> {
    let out = scratch.join(format!("pointao-bench-{}", std::process::id()));
    let mut results = Vec::new();
    let mut last = None;
    for _ in 0..runs.max(1) {
        memory::reset_peak();
        let opts = ConvertOptions { force: true, ..opts.clone() };
        let report = convert(inputs, &out, &opts)?;
        results.push(ConvertRun {
            seconds: report.seconds,
            points_per_second: report.points as f64 / report.seconds.max(1e-9),
            phases: report.phases.clone(),
            peak_rss_bytes: memory::peak_rss_bytes(),
        });
        last = Some(report);
    }
    let _ = std::fs::remove_dir_all(&out);
    let report = last.expect("at least one run");
    let secs: Vec<f64> = results.iter().map(|r| r.seconds).collect();
    // At least one run, so the medians exist.
    let median_seconds = median(&secs).unwrap_or_default();
    let median_phases = report
        .phases
        .iter()
        .enumerate()
        .map(|(i, (name, _))| {
            let seconds: Vec<f64> = results.iter().map(|r| r.phases[i].1).collect();
            (name.clone(), median(&seconds).unwrap_or_default())
        })
        .collect();
    let input_bytes = crate::las::expand_inputs(inputs)
        .unwrap_or_default()
        .iter()
        .filter_map(|p| std::fs::metadata(p).ok())
        .map(|m| m.len())
        .sum();
    Ok(ConvertBench {
        input: inputs.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(" "),
        input_bytes,
        machine: super::machine(),
        points: report.points,
        sampling: opts.sampling.name().into(),
        threads: opts.threads,
        memory_limit: opts.memory_limit,
        median_seconds,
        median_points_per_second: report.points as f64 / median_seconds.max(1e-9),
        median_phases,
        max_peak_rss_bytes: results.iter().filter_map(|r| r.peak_rss_bytes).max(),
        dataset_bytes: report.dataset_bytes,
        bytes_per_point: report.dataset_bytes as f64 / report.points.max(1) as f64,
        nodes: report.nodes,
        levels: report.levels,
        runs: results,
    })
}

impl ConvertBench {
    /// A Markdown table row (see [`ConvertBench::table_header`]).
    pub fn table_row(&self) -> String {
        let phases: Vec<String> = self.median_phases.iter().map(|(_, s)| format!("{s:.2}")).collect();
        format!(
            "| {} | {} | {} | {:.2} | {:.2} | {} | {:.0} | {:.1} |",
            self.input,
            crate::progress::count(self.points),
            self.sampling,
            self.median_seconds,
            self.median_points_per_second / 1e6,
            phases.join(" / "),
            self.max_peak_rss_bytes.map(|b| b as f64 / 1048576.0).unwrap_or(f64::NAN),
            self.bytes_per_point,
        )
    }

    pub fn table_header(&self) -> String {
        let names: Vec<&str> = self.median_phases.iter().map(|(n, _)| n.as_str()).collect();
        format!(
            "| input | points | sampling | wall s | M pts/s | {} s | peak RSS MiB | bytes/pt |\n|---|---|---|---|---|---|---|---|",
            names.join(" / ")
        )
    }
}
