//! `pointao view`: the interactive viewer, or a scripted flight that saves its last frame.

use super::args::{RemoteArgs, ViewArgs};
use anyhow::Result;
use clap::Args;
#[cfg(feature = "viewer")]
use pointao::camera::CameraPath;
use std::path::PathBuf;

#[derive(Args)]
pub struct ViewCmdArgs {
    /// Dataset folder (written by `pointao convert`), a COPC file (`.copc.laz`), or either at a URL.
    dataset: PathBuf,
    /// Scripted run (tests): render N frames along `--path` (default: a fly-through), save the last, exit.
    #[arg(long)]
    frames: Option<usize>,
    /// Where the scripted run saves its last frame (PNG).
    #[arg(long, requires = "frames")]
    screenshot: Option<PathBuf>,
    /// Camera path JSON for the scripted run.
    #[arg(long)]
    path: Option<PathBuf>,
    /// Scripted run: a click at frame pixel PX,PY on the last frame, with `--tool` (repeat for more clicks).
    #[arg(long = "click", value_name = "PX,PY", requires = "frames", value_parser = super::pick::parse_pixel)]
    clicks: Vec<(u32, u32)>,
    /// What a click does at start: show the point (pick), or add it to a measurement of that kind
    /// (a point, a distance polyline, a height difference, an area polygon, an angle, a box volume), or set a profile's line.
    #[arg(long, value_enum, default_value_t = ToolArg::Pick)]
    tool: ToolArg,
    /// Measurements and bookmarks as GeoJSON (QGIS opens it): loaded at start if the file exists, written by
    /// the panel's Save (and at the end of a scripted run).
    #[arg(long, value_name = "FILE.geojson")]
    measurements: Option<PathBuf>,
    #[command(flatten)]
    view: ViewArgs,
    #[command(flatten)]
    remote: RemoteArgs,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ToolArg {
    Pick,
    Point,
    Distance,
    Height,
    Area,
    Angle,
    Volume,
    Profile,
}

/// Built without the `viewer` feature: one line saying how to get it.
#[cfg(not(feature = "viewer"))]
pub fn run(_: &ViewCmdArgs) -> Result<()> {
    anyhow::bail!(
        "this pointao was built without the `viewer` feature, which opens the window (cargo build --features viewer)"
    )
}

#[cfg(feature = "viewer")]
pub fn run(a: &ViewCmdArgs) -> Result<()> {
    let path = a.path.as_deref().map(CameraPath::load).transpose()?;
    let options = pointao::view::ViewerOptions {
        session: a.view.session(),
        splat: a.view.splat.into(),
        point_size: a.view.point_size,
        blend: a.view.blend.on(),
        fill: a.view.fill.on(),
        fov_y_degrees: a.view.fov,
        size: a.view.size,
        frames: a.frames,
        path,
        screenshot: a.screenshot.clone(),
        shading: a.view.shading.params(a.view.fov.to_radians() as f32),
        remote: a.remote.options(),
        clicks: a.clicks.clone(),
        tool: {
            use pointao::survey::measure::Kind;
            use pointao::view::tools::ToolMode;
            match a.tool {
                ToolArg::Pick => ToolMode::Pick,
                ToolArg::Point => ToolMode::Measure(Kind::Point),
                ToolArg::Distance => ToolMode::Measure(Kind::Distance),
                ToolArg::Height => ToolMode::Measure(Kind::Height),
                ToolArg::Area => ToolMode::Measure(Kind::Area),
                ToolArg::Angle => ToolMode::Measure(Kind::Angle),
                ToolArg::Volume => ToolMode::Measure(Kind::Volume),
                ToolArg::Profile => ToolMode::Profile,
            }
        },
        measurements: a.measurements.clone(),
    };
    Ok(pointao::view::run_viewer(&a.dataset, options)?)
}
