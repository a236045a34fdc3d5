//! Benchmarks: each runs a stage for real, several times, and reports medians.
//!
//! Figures are wall-clock on a shared machine, so every report names the
//! machine's core count and quotes the median of its runs.

#[cfg(feature = "figures")]
pub mod analytic;
pub mod ao;
#[cfg(feature = "figures")]
mod ao_plot;
#[cfg(feature = "figures")]
pub mod ao_scan;
pub mod convert;
pub mod lod;
#[cfg(feature = "figures")]
pub mod plot;
pub mod render;
#[cfg(feature = "figures")]
pub mod scale;
#[cfg(feature = "figures")]
pub mod sheet;
pub mod tune;

/// The cost rows of `bench ao` (resolution, interleaving, skipping).
pub mod ao_cost;

pub use crate::stats::median;

/// A one-line description of the machine, for every report.
/// CPU time this process has used so far (all threads, user and system), s.
/// On a CPU adapter the frame's work is the rasterizer's threads' CPU time,
/// which other jobs on a shared machine do not inflate as they do wall time.
pub fn process_cpu_seconds() -> f64 {
    // SAFETY: getrusage only writes the struct it is given.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) } != 0 {
        return 0.0;
    }
    let seconds = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    seconds(usage.ru_utime) + seconds(usage.ru_stime)
}

pub fn machine() -> String {
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0);
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let mem = crate::memory::total_memory_bytes()
        .map(|b| format!(", {:.0} GiB", b as f64 / f64::from(1u32 << 30)))
        .unwrap_or_default();
    format!("{cores} cores, {cpu}{mem}")
}
