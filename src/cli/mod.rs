//! The commands, one file each, every one a thin layer over the library:
//! parse flags into library options, call the library, print the report
//! (text, or one JSON object with `--json`).

mod args;
mod bench;
mod convert;
mod demo;
mod distributed;
mod export;
mod measure;
mod pick;
mod profile;
mod render;
mod synth;
mod view;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};

#[derive(Parser)]
#[command(name = "pointao", version, about = "Out-of-core LiDAR point cloud streaming renderer with PointAO")]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Write a deterministic synthetic airborne LiDAR scene (terrain, river, buildings, trees, a suspension bridge),
    /// or with --scene an analytic scene of boxes whose AO is known exactly.
    Synth(synth::SynthArgs),
    /// Convert LAS/LAZ tiles (files or folders) into an octree dataset.
    Convert(convert::ConvertArgs),
    /// Plan a distributed conversion: count the inputs and split the chunks into N subsets (docs/distributed.md).
    Plan(distributed::PlanArgs),
    /// Merge the parts of a distributed conversion (`convert --plan --subset`) into one dataset.
    Merge(distributed::MergeArgs),
    /// Describe a LAS/LAZ file, a dataset folder or a COPC file.
    Info {
        /// A LAS/LAZ file, a dataset folder, a COPC file, or a dataset or COPC file at a URL.
        path: PathBuf,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        remote: args::RemoteArgs,
    },
    /// Write a dataset's points back to LAS/LAZ, optionally only a box or the top levels.
    Export(export::ExportArgs),
    /// The dataset point a view draws at a pixel, with all its attributes (what a click in the viewer picks).
    Pick(pick::PickArgs),
    /// Cut a cross-section along a line: every full-resolution point of a strip, as a side-view PNG, CSV or LAS/LAZ.
    Profile(profile::ProfileArgs),
    /// Recompute the measurements of a GeoJSON file (as the viewer saves them) against a dataset, headless.
    Measure(measure::MeasureArgs),
    /// Render a view (or a camera path) of a dataset to PNG, headless, after every node it needs is loaded.
    Render(render::RenderArgs),
    /// Fly through a dataset in a window: WASD/QE move, mouse drag looks, wheel sets speed; a panel and HUD.
    View(view::ViewCmdArgs),
    /// Synthesise the default scene, convert it, render a fly-through and a contact sheet, open the viewer.
    Demo(demo::DemoArgs),
    /// Benchmarks.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
    /// Serve a folder over HTTP with byte ranges (what opening a dataset or a COPC file by URL needs), until killed.
    Serve {
        /// The folder to serve: `http://ADDR/NAME` is `DIR/NAME`.
        dir: PathBuf,
        /// Address and port to listen on. The default answers this machine only: an address others reach lets anyone
        /// who reaches the port read every file under DIR (no authentication, no TLS).
        #[arg(long, default_value = "127.0.0.1:8000")]
        bind: String,
        /// Connections served at once, one thread each; more wait their turn.
        #[arg(long, default_value_t = 16, value_parser = clap::value_parser!(u16).range(1..=1024))]
        workers: u16,
        /// Seconds a client may take to send a request, or stay idle between requests.
        #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..=3600))]
        timeout: u64,
    },
}

pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Synth(a) => synth::run(&a),
        Command::Convert(a) => convert::run(&a),
        Command::Pick(a) => pick::run(&a),
        Command::Plan(a) => distributed::run_plan(&a),
        Command::Merge(a) => distributed::run_merge(&a),
        Command::Info { path, json, remote } => {
            let v = pointao::info::info_with(&path, &remote.options())?;
            if json {
                println!("{}", serde_json::to_string_pretty(&v)?);
            } else {
                print!("{}", pointao::info::to_text(&v));
            }
            Ok(())
        }
        Command::Export(a) => export::run(&a),
        Command::Profile(a) => profile::run(&a),
        Command::Measure(a) => measure::run(&a),
        Command::Render(a) => render::run(&a),
        Command::View(a) => view::run(&a),
        Command::Demo(a) => demo::run(&a),
        Command::Bench(b) => bench::run(b),
        Command::Serve { dir, bind, workers, timeout } => {
            if !dir.is_dir() {
                anyhow::bail!("{}: not a folder", dir.display());
            }
            let limits =
                pointao::serve::Limits { workers: workers.into(), timeout: std::time::Duration::from_secs(timeout) };
            let server = pointao::serve::Server::start_with(&dir, &bind, pointao::serve::Fault::None, limits)
                .with_context(|| format!("cannot listen on {bind}"))?;
            println!("serving {} at {}/ (Ctrl-C stops)", dir.display(), server.url());
            server.wait();
            Ok(())
        }
    }
}

/// An error and its causes on one line, each said once: a cause whose text
/// its parent already quotes (`cannot write X: disk full` caused by `disk
/// full`) is not repeated.
pub fn one_line(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if line.contains(&text) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    line.replace('\n', " ")
}

/// A clap error's first paragraph on one line, without the `error:` prefix
/// (the usage and the hint that follow it are what `--help` is for).
pub fn clap_one_line(e: &clap::Error) -> String {
    let text = e.render().to_string();
    let para: Vec<&str> = text.lines().take_while(|l| !l.trim().is_empty()).map(str::trim).collect();
    para.join(" ").trim_start_matches("error:").trim().to_string()
}

pub fn save_png(img: image::RgbaImage, path: &Path) -> Result<()> {
    img.save(path).with_context(|| format!("cannot write {}", path.display()))
}

/// `DIR/NAME.png` → `DIR/NAME_SUFFIX.png`.
#[cfg(feature = "figures")]
pub fn sibling_png(p: &Path, suffix: &str) -> PathBuf {
    let stem = p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    p.with_file_name(format!("{stem}_{suffix}.png"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, thiserror::Error)]
    #[error("cannot write out.las: {source}")]
    struct Outer {
        source: std::io::Error,
    }

    #[test]
    fn a_cause_already_quoted_is_not_repeated() {
        let io = std::io::Error::other("failed to fill whole buffer");
        let e = anyhow::Error::new(Outer { source: io });
        assert_eq!(one_line(&e), "cannot write out.las: failed to fill whole buffer");
        let e = anyhow::anyhow!("disk full").context("cannot write x");
        assert_eq!(one_line(&e), "cannot write x: disk full");
    }
}
