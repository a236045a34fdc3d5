//! `pointao bench convert`: throughput, phase times, peak memory, size on
//! disk, and how fast the dataset decodes.
//!
//! Decoding is timed on one thread over every node of the converted dataset,
//! in thread CPU time (the blocks were just written, so they are in the page
//! cache, and other processes on a shared machine do not count): once the
//! position and colour blocks as a loader reads them (positioned read, CRC,
//! decompression), and once as the view's decode, which also turns them into
//! f32 offsets and RGBA8.

use super::median;
use crate::convert::{convert, ConvertError, ConvertOptions, Phase};
use crate::dataset::{AttributeKind, Dataset, DatasetError};
use crate::stream::{decode, ColorMode, ColorScale};
use serde::Serialize;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Serialize)]
pub struct ConvertRun {
    pub seconds: f64,
    pub points_per_second: f64,
    pub phases: Vec<Phase>,
    pub peak_rss_bytes: Option<u64>,
    /// What the process held when the run began (earlier work in the same process).
    pub start_rss_bytes: Option<u64>,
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
    /// Per phase, in pipeline order: the median wall seconds and the largest peak RSS of the runs.
    pub median_phases: Vec<Phase>,
    pub max_peak_rss_bytes: Option<u64>,
    /// The largest over the runs of peak RSS less the RSS at the run's start:
    /// the conversion's own memory where the process did other work first.
    pub max_rss_growth_bytes: Option<u64>,
    pub dataset_bytes: u64,
    pub bytes_per_point: f64,
    /// Format version written (3: compressed blocks, 2: uncompressed).
    pub format_version: u32,
    pub nodes: u64,
    pub levels: u32,
    pub decode: DecodeRate,
}

/// Decode throughput of the converted dataset, points a second of one core.
#[derive(Debug, Clone, Serialize)]
pub struct DecodeRate {
    /// The colour attribute timed with positions (`rgb`, else `intensity`, else none).
    pub colour: Option<&'static str>,
    /// Position and colour blocks read, checked and decompressed.
    pub blocks_points_per_second: f64,
    /// Every stored attribute read, checked and decompressed.
    pub all_attributes_points_per_second: f64,
    /// The view's decode of positions and colour (also f32 offsets and RGBA8).
    pub view_points_per_second: f64,
}

/// CPU seconds this thread has run.
fn thread_cpu_seconds() -> f64 {
    let mut t = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `t` is a valid timespec for clock_gettime to fill.
    let r = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    if r != 0 {
        return f64::NAN;
    }
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}

/// Times decoding every node of the dataset at `path` on this thread.
pub fn decode_rate(path: &Path) -> Result<DecodeRate, DatasetError> {
    let ds = Dataset::open(path)?;
    let points = ds.metadata.points.max(1) as f64;
    let colour = [AttributeKind::Rgb, AttributeKind::Intensity]
        .into_iter()
        .find_map(|k| ds.metadata.attribute_index(k).map(|i| (k, i)));
    let mut buf = Vec::new();
    let time = |attributes: &[usize], buf: &mut Vec<u8>| -> Result<f64, DatasetError> {
        let t = thread_cpu_seconds();
        for n in &ds.nodes {
            for &a in attributes {
                ds.read_block_into(n, a, buf)?;
            }
        }
        Ok(points / (thread_cpu_seconds() - t))
    };
    let mut drawn = vec![0];
    drawn.extend(colour.map(|c| c.1));
    let blocks = time(&drawn, &mut buf)?;
    let all: Vec<usize> = (0..ds.metadata.attributes.len()).collect();
    let all = time(&all, &mut buf)?;
    let mode = match colour.map(|c| c.0) {
        Some(AttributeKind::Rgb) => ColorMode::Rgb,
        Some(_) => ColorMode::Intensity,
        None => ColorMode::Elevation,
    };
    let scale = ColorScale::for_dataset(&ds);
    let t = thread_cpu_seconds();
    for n in &ds.nodes {
        decode::decode(&ds, n.key, mode, &scale, false)?;
    }
    let view = points / (thread_cpu_seconds() - t);
    Ok(DecodeRate {
        colour: colour.map(|c| c.0.name()),
        blocks_points_per_second: blocks,
        all_attributes_points_per_second: all,
        view_points_per_second: view,
    })
}

/// Converts `inputs` `runs` times into the dataset `out` (replaced each run);
/// `keep`: leave the last run's dataset there, else remove it.
pub fn bench_convert(
    inputs: &[PathBuf],
    out: &Path,
    opts: &ConvertOptions,
    runs: usize,
    keep: bool,
) -> Result<ConvertBench, ConvertError> {
    let mut results = Vec::new();
    let mut last = None;
    for _ in 0..runs.max(1) {
        let opts = ConvertOptions { force: true, phase_memory: true, ..opts.clone() };
        let report = convert(inputs, out, &opts)?;
        results.push(ConvertRun {
            seconds: report.seconds,
            points_per_second: report.points as f64 / report.seconds.max(1e-9),
            phases: report.phases.clone(),
            peak_rss_bytes: report.peak_rss_bytes,
            start_rss_bytes: report.start_rss_bytes,
        });
        last = Some(report);
    }
    let decode = decode_rate(out);
    let format_version = Dataset::open(out).map(|d| d.metadata.version).unwrap_or_default();
    if !keep {
        let _ = std::fs::remove_dir_all(out);
    }
    let decode = decode.map_err(|e| ConvertError::ReadBack(Box::new(e)))?;
    let report = last.expect("at least one run");
    let secs: Vec<f64> = results.iter().map(|r| r.seconds).collect();
    // At least one run, so the medians exist.
    let median_seconds = median(&secs).unwrap_or_default();
    let median_phases = report
        .phases
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let seconds: Vec<f64> = results.iter().map(|r| r.phases[i].seconds).collect();
            Phase {
                name: p.name.clone(),
                seconds: median(&seconds).unwrap_or_default(),
                peak_rss_bytes: results.iter().filter_map(|r| r.phases[i].peak_rss_bytes).max(),
            }
        })
        .collect();
    let input_bytes = crate::input::expand_inputs(inputs)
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
        max_rss_growth_bytes: results
            .iter()
            .filter_map(|r| Some(r.peak_rss_bytes?.saturating_sub(r.start_rss_bytes?)))
            .max(),
        dataset_bytes: report.dataset_bytes,
        bytes_per_point: report.dataset_bytes as f64 / report.points.max(1) as f64,
        format_version,
        nodes: report.nodes,
        levels: report.levels,
        decode,
        runs: results,
    })
}

impl ConvertBench {
    /// A Markdown table row (see [`ConvertBench::table_header`]).
    pub fn table_row(&self) -> String {
        let phases: Vec<String> = self.median_phases.iter().map(|p| format!("{:.2}", p.seconds)).collect();
        let rss: Vec<String> = self.median_phases.iter().map(|p| format!("{:.0}", mib(p.peak_rss_bytes))).collect();
        format!(
            "| {} | {} | {} | {:.2} | {:.2} | {} | {:.0} | {} | {:.1} | {:.0} | {:.0} |",
            self.input,
            crate::progress::count(self.points),
            self.sampling,
            self.median_seconds,
            self.median_points_per_second / 1e6,
            phases.join(" / "),
            mib(self.max_peak_rss_bytes),
            rss.join(" / "),
            self.bytes_per_point,
            self.decode.blocks_points_per_second / 1e6,
            self.decode.view_points_per_second / 1e6,
        )
    }

    pub fn table_header(&self) -> String {
        let names: Vec<&str> = self.median_phases.iter().map(|p| p.name.as_str()).collect();
        format!(
            "| input | points | sampling | wall s | M pts/s | {names} s | peak RSS MiB | {names} peak RSS MiB | bytes/pt | decode M pts/s (xyz+colour) | view decode M pts/s |\n|---|---|---|---|---|---|---|---|---|---|---|",
            names = names.join(" / ")
        )
    }
}

/// Bytes in MiB for a table (NaN where the platform does not report memory).
fn mib(bytes: Option<u64>) -> f64 {
    bytes.map(|b| b as f64 / 1048576.0).unwrap_or(f64::NAN)
}
