//! `pointao bench scale`: one scene at growing sizes, each converted and
//! flown through, so that what grows with the input shows.
//!
//! Every size is the default synthetic scene (`pointao synth --points N`, the
//! same seed, so the same valley sampled more densely), written to the
//! scratch folder as LAS. For each: [`bench_convert`] (time, peak RSS per
//! phase, bytes a point) keeping the dataset, then [`bench_render`] along the
//! same fly-through at a fixed point budget from a cold, paged open (frame
//! time, hierarchy read). A converter whose memory is flat in N and a
//! renderer whose frame holds at any scale give flat curves; conversion time
//! should grow in proportion to N, the dashed line of the plot.

use super::convert::{bench_convert, ConvertBench};
use super::plot::{
    draw_axes, draw_text, linear_ticks, log_ticks, x_label_area, y_label_area, Area, Axes, Canvas, PlotError, INK,
};
use super::render::{bench_render, RenderBench};
use crate::camera::CameraPath;
use crate::convert::{ConvertError, ConvertOptions};
use crate::dataset::{Dataset, DatasetError};
use crate::render::{FrameSettings, RenderContext, RenderError, SplatMode};
use crate::shading::ShadeParams;
use crate::stream::SessionOptions;
use crate::synth::{write_scene, SynthConfig, SynthError};
use plotters::element::DashedPathElement;
use plotters::prelude::{ChartBuilder, Circle, Color, IntoLogRange, PathElement, RGBColor};
use plotters::style::text_anchor::HPos;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// Why a scale run stopped.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ScaleError {
    #[error(transparent)]
    Synth(#[from] SynthError),
    #[error(transparent)]
    Convert(#[from] ConvertError),
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error("{}: {source}", path.display())]
    Scratch { path: PathBuf, source: std::io::Error },
    #[error("--points: give at least one size, each at least 1000 points")]
    Sizes,
    #[error("{}: the converted dataset has no points", path.display())]
    Empty { path: PathBuf },
}

/// How to run the scale benchmark.
#[derive(Debug, Clone)]
pub struct ScaleOptions {
    /// Input sizes, points; run in increasing order.
    pub sizes: Vec<u64>,
    /// Where the LAS inputs and the datasets go (tens of GB at 500M points).
    pub scratch: PathBuf,
    /// Conversion settings (the defaults: what a user gets).
    pub convert: ConvertOptions,
    /// Conversions per size; the report keeps the median.
    pub runs: usize,
    /// Frames along the fly-through.
    pub frames: usize,
    pub image: (u32, u32),
    pub splat: SplatMode,
    pub session: SessionOptions,
    pub frame: FrameSettings,
    /// The frames' shading (each frame's field of view replaces `fov_y`).
    pub shade: ShadeParams,
    /// Remove each size's dataset once measured (the LAS input is kept for the next run).
    pub remove_datasets: bool,
    pub progress: bool,
}

/// One input size.
#[derive(Debug, Clone, Serialize)]
pub struct ScaleRow {
    pub points: u64,
    pub input: String,
    /// Seconds to write the LAS input; `None` where an earlier run's file was reused.
    pub synth_seconds: Option<f64>,
    pub convert: ConvertBench,
    pub render: RenderBench,
}

#[derive(Debug, Clone, Serialize)]
pub struct ScaleBench {
    pub machine: String,
    pub rows: Vec<ScaleRow>,
}

/// The LAS of the default scene at `points` under `scratch`, written unless
/// a file there already is one: written by `pointao synth` with exactly that
/// many points (the scene is deterministic, so it is the same file). Returns
/// the path and the seconds spent writing.
fn scene_input(scratch: &Path, points: u64, progress: bool) -> Result<(PathBuf, Option<f64>), ScaleError> {
    let path = scratch.join(format!("synth-{points}.las"));
    let reusable = las::Reader::from_path(&path).ok().is_some_and(|r| {
        let h = r.header();
        h.generating_software() == "pointao synth" && h.number_of_points() == points
    });
    if reusable {
        return Ok((path, None));
    }
    let bar = crate::progress::Progress::new(progress);
    bar.phase(&format!("synthesising {}", crate::progress::count(points)), points);
    let started = Instant::now();
    write_scene(&path, &SynthConfig { points, ..Default::default() }, &mut |n| bar.set(n))?;
    bar.finish();
    Ok((path, Some(started.elapsed().as_secs_f64())))
}

/// Runs every size: inputs and conversions first, then the fly-throughs on
/// the context `make_ctx` returns. In that order the converter's peak RSS is
/// its own: a renderer made earlier would stay resident under the later
/// conversions (lavapipe's heaps, the node cache) and count in their peaks.
pub fn bench_scale(
    make_ctx: impl FnOnce() -> Result<RenderContext, RenderError>,
    opts: &ScaleOptions,
) -> Result<ScaleBench, ScaleError> {
    let mut sizes = opts.sizes.clone();
    sizes.sort_unstable();
    sizes.dedup();
    if sizes.is_empty() || sizes[0] < 1000 {
        return Err(ScaleError::Sizes);
    }
    let scratch_error = |source| ScaleError::Scratch { path: opts.scratch.clone(), source };
    std::fs::create_dir_all(&opts.scratch).map_err(scratch_error)?;
    let mut converted = Vec::new();
    for &points in &sizes {
        let (input, synth_seconds) = scene_input(&opts.scratch, points, opts.progress)?;
        let dataset = opts.scratch.join(format!("synth-{points}.pointao"));
        let convert = ConvertOptions { progress: opts.progress, ..opts.convert.clone() };
        let bench = bench_convert(std::slice::from_ref(&input), &dataset, &convert, opts.runs, true)?;
        converted.push((points, input, synth_seconds, dataset, bench));
    }
    let ctx = make_ctx()?;
    let mut rows = Vec::new();
    for (points, input, synth_seconds, dataset, convert) in converted {
        let open = || -> Result<_, ScaleError> { Ok(Arc::new(Dataset::open_paged(&dataset)?)) };
        let bounds = open()?.metadata.bounds.ok_or_else(|| ScaleError::Empty { path: dataset.clone() })?;
        let path = CameraPath::flythrough(bounds.min.into(), bounds.max.into());
        let render = bench_render(
            &ctx,
            open,
            &path,
            opts.frames,
            opts.image,
            &[opts.splat],
            opts.session,
            opts.frame,
            &opts.shade,
        )?;
        if opts.remove_datasets {
            std::fs::remove_dir_all(&dataset)
                .map_err(|source| ScaleError::Scratch { path: dataset.clone(), source })?;
        }
        rows.push(ScaleRow { points, input: input.display().to_string(), synth_seconds, convert, render });
    }
    Ok(ScaleBench { machine: super::machine(), rows })
}

impl ScaleBench {
    /// A Markdown table, a row per size.
    pub fn table(&self) -> String {
        let mut out = String::from(
            "| points | convert s | M pts/s | time / N vs smallest | peak RSS above start MiB (held at start) | RSS vs smallest | bytes/pt | nodes | levels | median frame ms | p95 frame ms | points drawn | hierarchy read |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
        );
        let first = self.rows.first();
        for r in &self.rows {
            let c = &r.convert;
            let p = r.render.paths.first();
            let per_point = |b: &ConvertBench| b.median_seconds / b.points.max(1) as f64;
            let rss = |b: &ConvertBench| b.max_rss_growth_bytes.map(|v| v as f64).unwrap_or(f64::NAN);
            let start = c.runs.iter().filter_map(|r| r.start_rss_bytes).max().unwrap_or(0) as f64 / 1048576.0;
            out += &format!(
                "| {} | {:.1} | {:.2} | {:.2}× | {:.0} ({:.0}) | {:.2}× | {:.1} | {} | {} | {} | {} | {} | {} |\n",
                crate::progress::count(r.points),
                c.median_seconds,
                c.median_points_per_second / 1e6,
                first.map_or(f64::NAN, |f| per_point(c) / per_point(&f.convert)),
                rss(c) / 1048576.0,
                start,
                first.map_or(f64::NAN, |f| rss(c) / rss(&f.convert)),
                c.bytes_per_point,
                crate::progress::count(c.nodes),
                c.levels,
                p.map_or("-".into(), |p| format!("{:.1}", p.median_frame_ms)),
                p.map_or("-".into(), |p| format!("{:.1}", p.p95_frame_ms)),
                p.map_or("-".into(), |p| format!("{:.0}", p.median_points_drawn)),
                p.map_or("-".into(), |p| {
                    let h = p.hierarchy;
                    let share = 100.0 * h.hierarchy_bytes_loaded as f64 / h.hierarchy_bytes.max(1) as f64;
                    format!(
                        "{:.0} of {:.0} KB ({share:.0} %)",
                        h.hierarchy_bytes_loaded as f64 / 1e3,
                        h.hierarchy_bytes as f64 / 1e3
                    )
                }),
            );
        }
        out
    }
}

/// The smallest plot that keeps four panels legible.
pub const MIN_PLOT_SIZE: (u32, u32) = (640, 420);

/// One panel: a measured curve against the input size, and a dashed reference.
struct Panel<'a> {
    title: &'a str,
    y_title: &'a str,
    measured: Vec<(f64, f64)>,
    /// What the curve should follow (proportional time, flat memory), dashed; may be empty.
    reference: Vec<(f64, f64)>,
    reference_label: &'a str,
    log_y: bool,
}

/// Four panels against the input size (log scale): conversion time with the
/// line of time proportional to N through the smallest size, peak RSS (above
/// what the process held before the conversion: the sizes run in one
/// process) with the 1.25× line of "flat", bytes a point, and the median
/// frame time at the fixed budget.
pub fn plot(bench: &ScaleBench, size: (u32, u32)) -> Result<image::RgbaImage, PlotError> {
    Canvas::check_size(size, MIN_PLOT_SIZE)?;
    let rows = &bench.rows;
    // Millions of points, so the log axis reads 10, 100, 500 rather than 100000000.
    let n = |r: &ScaleRow| r.points as f64 / 1e6;
    let series = |f: &dyn Fn(&ScaleRow) -> Option<f64>| -> Vec<(f64, f64)> {
        rows.iter().filter_map(|r| f(r).filter(|v| v.is_finite()).map(|v| (n(r), v))).collect()
    };
    let first = rows.first();
    let rss = |r: &ScaleRow| r.convert.max_rss_growth_bytes.map(|b| b as f64 / 1048576.0);
    let frame = |r: &ScaleRow| r.render.paths.first().map(|p| p.median_frame_ms);
    let linear = first.map_or(Vec::new(), |f| {
        let rate = f.convert.median_seconds / n(f);
        rows.iter().map(|r| (n(r), rate * n(r))).collect()
    });
    let flat = first.and_then(rss).map_or(Vec::new(), |m| rows.iter().map(|r| (n(r), 1.25 * m)).collect());
    let panels = [
        Panel {
            title: "conversion time",
            y_title: "seconds (log)",
            measured: series(&|r| Some(r.convert.median_seconds)),
            reference: linear,
            reference_label: "∝ N from the smallest",
            log_y: true,
        },
        Panel {
            title: "converter peak RSS above its start",
            y_title: "MiB",
            measured: series(&rss),
            reference: flat,
            reference_label: "1.25 × the smallest's",
            log_y: false,
        },
        Panel {
            title: "dataset size",
            y_title: "bytes a point",
            measured: series(&|r| Some(r.convert.bytes_per_point)),
            reference: Vec::new(),
            reference_label: "",
            log_y: false,
        },
        Panel {
            title: "frame time at a fixed budget",
            y_title: "median ms",
            measured: series(&frame),
            reference: Vec::new(),
            reference_label: "",
            log_y: false,
        },
    ];
    let (w, h) = size;
    let k = (f64::from(w) / 1000.0).min(f64::from(h) / 700.0).clamp(0.6, 3.0);
    let title = format!("pointao bench scale: the default synthetic scene at {} sizes", rows.len());
    let mut canvas = Canvas::new(w, h, RGBColor(255, 255, 255))?;
    canvas.draw("the scale plot", |root| {
        let pad = (10.0 * k) as i32;
        let title_size = 19.0 * k;
        draw_text(root, &title, ((w / 2) as i32, pad), title_size, &INK, HPos::Center)?;
        let head = (pad * 2 + title_size as i32) as u32;
        let body = root.split_vertically(head).1;
        for (panel, area) in panels.iter().zip(body.split_evenly((2, 2))) {
            draw_panel(root, &area, panel, k)?;
        }
        Ok(())
    })?;
    canvas.into_image()
}

/// Draws `p` in `area`, a part of `root` (axes and labels are placed in `root`'s pixels).
fn draw_panel(root: &Area<'_>, area: &Area<'_>, p: &Panel<'_>, k: f64) -> Result<(), PlotError> {
    let blue = RGBColor(31, 119, 180);
    let grey = RGBColor(110, 110, 110);
    let xs: Vec<f64> = p.measured.iter().chain(&p.reference).map(|q| q.0).collect();
    let ys: Vec<f64> = p.measured.iter().chain(&p.reference).map(|q| q.1).collect();
    let (x_lo, x_hi) = xs.iter().fold((f64::INFINITY, 0.0_f64), |(a, b), &x| (a.min(x), b.max(x)));
    let (x_lo, x_hi) = if x_lo.is_finite() { (x_lo / 1.6, x_hi * 1.6) } else { (1e6, 1e9) };
    let y_hi = ys.iter().copied().fold(0.0_f64, f64::max);
    let y_lo = ys.iter().copied().fold(f64::INFINITY, f64::min);
    let (y_lo, y_hi) = match (p.log_y, y_hi > 0.0) {
        (true, true) => (y_lo.max(1e-3) / 1.6, y_hi * 1.6),
        (false, true) => (0.0, y_hi * 1.15),
        _ => (0.0, 1.0),
    };
    let x_ticks = log_ticks(x_lo, x_hi);
    let y_ticks = if p.log_y { log_ticks(y_lo, y_hi) } else { linear_ticks(y_lo, y_hi, 5) };
    let axes = Axes {
        x: (x_lo, x_hi),
        y: (y_lo, y_hi),
        x_ticks: &x_ticks,
        y_ticks: &y_ticks,
        x_title: "input points, millions (log)",
        y_title: p.y_title,
        label_size: 12.0 * k,
        title_size: 13.0 * k,
    };
    let pad = (10.0 * k) as i32;
    let head = (16.0 * k) as u32 + pad as u32;
    draw_text(area, p.title, ((area.dim_in_pixel().0 / 2) as i32, pad / 2), 15.0 * k, &INK, HPos::Center)?;
    let body = area.split_vertically(head).1;
    let fail = PlotError::of(p.title);
    let mut builder = ChartBuilder::on(&body);
    builder
        .margin_left(pad)
        .margin_right(pad * 2)
        .margin_bottom(pad / 2)
        .x_label_area_size(x_label_area(&axes))
        .y_label_area_size(y_label_area(&axes)?);
    // One drawing closure for both y scales: plotters' log and linear charts are different types.
    macro_rules! curves {
        ($chart:expr) => {{
            let mut chart = $chart;
            let label_at = {
                let at = |x: f64, y: f64| chart.backend_coord(&(x, y));
                draw_axes(root, &axes, &at)?;
                p.reference.last().map(|&(x, y)| at(x, y))
            };
            if !p.reference.is_empty() {
                chart
                    .draw_series(std::iter::once(DashedPathElement::new(
                        p.reference.clone(),
                        (6.0 * k) as u32,
                        (4.0 * k) as u32,
                        grey.stroke_width((1.5 * k).max(1.0) as u32),
                    )))
                    .map_err(&fail)?;
            }
            chart
                .draw_series(std::iter::once(PathElement::new(p.measured.clone(), blue.stroke_width((2.0 * k) as u32))))
                .map_err(&fail)?;
            chart
                .draw_series(p.measured.iter().map(|&q| Circle::new(q, (4.0 * k) as i32, blue.filled())))
                .map_err(&fail)?;
            if let Some((px, py)) = label_at {
                let size = 11.0 * k;
                draw_text(root, p.reference_label, (px, py + (size * 0.4) as i32), size, &grey, HPos::Right)?;
            }
        }};
    }
    if p.log_y {
        curves!(builder.build_cartesian_2d((x_lo..x_hi).log_scale(), (y_lo..y_hi).log_scale()).map_err(&fail)?);
    } else {
        curves!(builder.build_cartesian_2d((x_lo..x_hi).log_scale(), y_lo..y_hi).map_err(&fail)?);
    }
    Ok(())
}
