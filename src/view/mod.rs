//! The interactive viewer: a winit window streaming a dataset through a
//! [`Session`], with fly controls and an egui HUD.
//!
//! How it works. [`run_viewer`] opens the dataset first (so a bad path fails
//! before any window appears), then the winit event loop; the window, its
//! wgpu surface and the device are made in `resumed`, as winit 0.30 asks. Each
//! `RedrawRequested` is one frame, in this order:
//!
//! 1. **move**: the fly controls (or, in scripted mode, the camera path)
//!    advance the f64 camera by the time since the last frame;
//! 2. **stream and draw**: [`Session::frame`] with `wait = false`, so a frame
//!    never blocks on disk: it draws what is resident, requests what is
//!    missing and uploads at most a per-frame budget. The scene stays
//!    interactive while nodes stream in, and redraws continue until the
//!    stream is complete;
//! 3. **compose**: the colour G-buffer is blitted to the surface texture
//!    ([`Renderer::blit_to`]), egui (HUD and settings panel) is drawn on top
//!    with `LoadOp::Load`, and the texture is presented.
//!
//! The window redraws only while something changes (keys held, nodes still
//! loading, egui animating, input): an idle viewer uses no CPU, which matters
//! on a CPU adapter such as lavapipe.
//!
//! Scripted mode ([`ViewerOptions::frames`]) replaces the user with a camera
//! path: N frames along it, then [`Session::converge`] on the last camera so
//! the screenshot shows everything that view selects, then exit. It goes
//! through the same window, surface and egui code as the interactive viewer,
//! which is what the Xvfb test exercises.
//!
//! Files: `app` (the winit application: window, surface, frame loop),
//! `controls` (fly camera), `settings` (what the panel and keys change),
//! `hud` (egui HUD and panel), `fonts` (system font lookup: the egui build
//! here has no bundled fonts).
//!
//! Display: winit picks Wayland when `WAYLAND_DISPLAY` is set and X11 when
//! only `DISPLAY` is; on machines without a display run under `xvfb-run`.
//! The wgpu instance gets the event loop's display handle, which the GL
//! backend needs for window surfaces.

mod app;
mod controls;
mod fonts;
mod hud;
mod settings;
pub mod tools;

pub use controls::FlyControls;
pub use settings::Settings;

use crate::camera::CameraPath;
use crate::dataset::DatasetError;
use crate::render::{RenderError, SplatMode};
use crate::stream::{Session, SessionOptions};
use std::path::{Path, PathBuf};

#[cfg(doc)]
use crate::render::Renderer;

/// What the viewer shows and how it starts.
#[derive(Debug, Clone)]
pub struct ViewerOptions {
    pub session: SessionOptions,
    pub splat: SplatMode,
    /// Splat size as a multiple of the node spacing (both paths).
    pub point_size: f32,
    /// Compute path: blend the colours of the nearest surface ([`crate::render::FrameParams::blend`]).
    pub blend: bool,
    /// Fill the holes that surface encloses ([`crate::render::FrameParams::fill`]).
    pub fill: bool,
    /// Vertical field of view of the first camera and of the default fly-through, degrees.
    pub fov_y_degrees: f64,
    /// Initial window size in physical pixels; in scripted mode also the
    /// size of the rendered image (and so of the screenshot), whatever size
    /// the window manager gives the window.
    pub size: (u32, u32),
    /// Scripted run for tests: render this many frames moving along `path`
    /// (or the default fly-through), save the last frame's colour image to
    /// `screenshot`, exit.
    ///
    /// The last frame is converged ([`Session::converge`]) before it is
    /// saved, so the screenshot shows the scan fully loaded for that view.
    /// The screenshot is the scene only (the renderer's colour target), not
    /// the egui overlay.
    pub frames: Option<usize>,
    /// Camera path of the scripted run; its own `fov` applies. `None`: the
    /// dataset's default fly-through ([`CameraPath::flythrough`]).
    pub path: Option<CameraPath>,
    /// PNG written at the end of a scripted run.
    pub screenshot: Option<PathBuf>,
    /// Shading at start (switchable live in the panel).
    pub shading: crate::shading::ShadeParams,
    /// How a dataset at a URL is read.
    pub remote: crate::remote::RemoteOptions,
    /// Scripted run: clicks (frame pixels) replayed on the last, converged
    /// frame with `tool`, as a user's clicks would be (tests).
    pub clicks: Vec<(u32, u32)>,
    pub tool: tools::ToolMode,
    /// Measurements and bookmarks (GeoJSON): loaded at start if the file
    /// exists, written by the panel's Save and at the end of a scripted run.
    pub measurements: Option<PathBuf>,
}

impl Default for ViewerOptions {
    fn default() -> Self {
        ViewerOptions {
            session: SessionOptions::default(),
            splat: SplatMode::default(),
            point_size: crate::render::DEFAULT_POINT_SIZE,
            blend: crate::render::DEFAULT_BLEND,
            fill: crate::render::DEFAULT_FILL,
            fov_y_degrees: crate::camera::DEFAULT_FOV_DEGREES,
            size: (1280, 800),
            frames: None,
            path: None,
            screenshot: None,
            shading: crate::shading::ShadeParams::new(crate::shading::Shading::PointAo, 1.0),
            remote: crate::remote::RemoteOptions::default(),
            clicks: Vec::new(),
            tool: tools::ToolMode::Pick,
            measurements: None,
        }
    }
}

/// Why the viewer could not run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ViewError {
    #[error("cannot open a window: no display (set DISPLAY, or run under xvfb-run)")]
    NoDisplay,
    #[error("dataset {} does not exist", path.display())]
    NoSuchDataset { path: PathBuf },
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error("invalid viewer option: {0}")]
    InvalidOption(String),
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error(
        "cannot connect to display {display:?}: {reason} (is its server running? without one, run under xvfb-run)"
    )]
    DisplayUnreachable { display: String, reason: String },
    #[error("window system: {0}")]
    EventLoop(String),
    #[error("cannot create a window: {0}")]
    Window(String),
    #[error("cannot create a wgpu surface for the window: {0}")]
    Surface(#[from] wgpu::CreateSurfaceError),
    #[error("adapter {adapter:?} cannot present to this window")]
    SurfaceUnsupported { adapter: String },
    /// The device was lost (a driver reset, a removed GPU) or wgpu reported
    /// an error outside the renderer's own checks: the viewer cannot go on.
    #[error("the GPU failed on adapter {adapter:?}: {detail}")]
    GpuFailed { adapter: String, detail: String },
    #[error("cannot present to the window on adapter {adapter:?}: {detail}")]
    PresentFailed { adapter: String, detail: String },
    #[error(transparent)]
    Measurements(#[from] crate::survey::geojson::GeoJsonError),
    #[error("cannot write screenshot {}: {source}", path.display())]
    Screenshot {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
}

/// Whether a display is available (`DISPLAY` or `WAYLAND_DISPLAY` set and
/// not empty) — `demo` uses it to decide whether to open the viewer.
pub fn display_available() -> bool {
    ["DISPLAY", "WAYLAND_DISPLAY"].iter().any(|v| std::env::var_os(v).is_some_and(|s| !s.is_empty()))
}

/// Opens `dataset` in a window and runs until the window is closed (or, with
/// [`ViewerOptions::frames`], until the scripted run has saved its screenshot).
///
/// Controls: WASD move, Q/E down/up, a mouse button held looks around, the
/// wheel changes speed, Shift is faster; the keys of [`Settings::apply_key`]
/// change the view settings; Escape closes.
///
/// Errors come back as [`ViewError`]; nothing panics on bad input.
pub fn run_viewer(dataset: &Path, options: ViewerOptions) -> Result<(), ViewError> {
    validate(&options)?;
    if !dataset.exists() && !crate::remote::is_url(dataset) {
        return Err(ViewError::NoSuchDataset { path: dataset.to_path_buf() });
    }
    // Each point's class loads with it, so the class toggles filter on the GPU without loading again.
    let session = Session::open_with(dataset, SessionOptions { tags: true, ..options.session }, &options.remote)?;
    // A file that exists must load (one line naming it if not); one that does not is written by Save.
    let survey =
        options.measurements.as_deref().filter(|p| p.exists()).map(crate::survey::geojson::load).transpose()?;
    if !display_available() {
        return Err(ViewError::NoDisplay);
    }
    app::run(session, options, survey)
}

/// winit's message without its "os error at FILE:LINE: " prefix.
fn os_reason(error: &impl std::fmt::Display) -> String {
    let s = error.to_string();
    match s.strip_prefix("os error at ").and_then(|r| r.splitn(3, ':').nth(2)) {
        Some(reason) => reason.trim().to_string(),
        None => s,
    }
}

impl From<winit::error::EventLoopError> for ViewError {
    fn from(e: winit::error::EventLoopError) -> Self {
        ViewError::EventLoop(os_reason(&e))
    }
}

impl From<winit::error::OsError> for ViewError {
    fn from(e: winit::error::OsError) -> Self {
        ViewError::Window(os_reason(&e))
    }
}

fn validate(o: &ViewerOptions) -> Result<(), ViewError> {
    let bad = |m: &str| Err(ViewError::InvalidOption(m.to_string()));
    crate::stream::check_view(o.size, o.fov_y_degrees, o.point_size, &o.session).map_err(ViewError::InvalidOption)?;
    if o.frames == Some(0) {
        return bad("frames must be at least 1");
    }
    if o.screenshot.is_some() && o.frames.is_none() {
        return bad("a screenshot needs a scripted run (frames)");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_dataset_is_an_error_naming_it() {
        let e = run_viewer(Path::new("/nonexistent/pointao-dataset"), ViewerOptions::default()).unwrap_err();
        assert!(matches!(e, ViewError::NoSuchDataset { .. }), "{e}");
        assert!(e.to_string().contains("/nonexistent/pointao-dataset"), "{e}");
    }

    #[test]
    fn os_errors_lose_their_source_location() {
        assert_eq!(os_reason(&"os error at /a/b.rs:788: Failed to open"), "Failed to open");
        assert_eq!(os_reason(&"plain"), "plain");
    }

    #[test]
    fn bad_options_are_errors() {
        let dir = std::env::temp_dir();
        for o in [
            ViewerOptions { size: (0, 10), ..Default::default() },
            ViewerOptions { frames: Some(0), ..Default::default() },
            ViewerOptions { fov_y_degrees: 180.0, ..Default::default() },
            ViewerOptions { point_size: f32::NAN, ..Default::default() },
            ViewerOptions { screenshot: Some("x.png".into()), ..Default::default() },
        ] {
            assert!(matches!(run_viewer(&dir, o), Err(ViewError::InvalidOption(_))));
        }
    }
}
