//! `pointao pick`: the dataset point a view draws at a pixel, with all its
//! attributes, headless (what a click in the viewer picks).

use super::args::{CameraArgs, RemoteArgs, ViewArgs};
use anyhow::{bail, Result};
use clap::Args;
use pointao::camera::Camera;
use pointao::render::{RenderContext, Renderer};
use pointao::stream::Session;
use std::path::PathBuf;

#[derive(Args)]
pub struct PickArgs {
    /// Dataset folder (written by `pointao convert`), a COPC file, or either at a URL.
    dataset: PathBuf,
    #[command(flatten)]
    camera: CameraArgs,
    /// The pixel, PX,PY: x from the left, y from the top, in the `--size` frame (as `render` writes it).
    #[arg(long, value_name = "PX,PY", value_parser = parse_pixel)]
    pixel: (u32, u32),
    /// Also search this many pixels around the pixel, nearest first, even where
    /// the frame drew nothing there (0: only a drawn pixel picks; one the hole
    /// fill drew finds the points it was filled from, 4 px around it).
    #[arg(long, default_value_t = 0)]
    window: u32,
    #[command(flatten)]
    view: ViewArgs,
    #[command(flatten)]
    remote: RemoteArgs,
    /// Print `{"point": {...}}` (or `{"point": null}`) as JSON.
    #[arg(long)]
    json: bool,
}

/// `PX,PY`, two pixel indices.
pub fn parse_pixel(s: &str) -> Result<(u32, u32), String> {
    let (x, y) = s.split_once(',').ok_or_else(|| format!("expected PX,PY, got {s:?}"))?;
    let n = |t: &str| t.trim().parse::<u32>().map_err(|_| format!("{:?} is not a pixel index", t.trim()));
    Ok((n(x)?, n(y)?))
}

pub fn run(a: &PickArgs) -> Result<()> {
    a.view.validate()?;
    let (w, h) = a.view.size;
    if a.pixel.0 >= w || a.pixel.1 >= h {
        bail!("--pixel {},{} is outside the {w}x{h} frame", a.pixel.0, a.pixel.1);
    }
    let mut session = Session::open_with(&a.dataset, a.view.session(), &a.remote.options())?;
    let camera = match a.camera.eye_target() {
        Some((e, t)) => Camera::new(e.into(), t.into(), a.view.fov),
        None => session.framing_camera(a.view.fov, f64::from(w) / f64::from(h)),
    };
    let params = a.view.frame_params(&camera);
    // Whether the frame draws anything at the pixel is the frame's to say.
    let ctx = RenderContext::headless()?;
    let mut renderer = Renderer::new(&ctx, w, h);
    if let Some(e) = session.converge(&ctx, &mut renderer, &camera, &params)?.load_error() {
        bail!("{e}");
    }
    let picked: Option<_> = pointao::stream::pick::pick_in_frame::<anyhow::Error>(
        &session, &ctx, &renderer, &camera, &params, a.pixel, a.window,
    )?;
    if a.json {
        let v = match &picked {
            Some(p) => serde_json::json!({ "point": p.point, "distance": p.distance, "pixel_offset": p.pixel_offset }),
            None => serde_json::json!({ "point": null }),
        };
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    match picked {
        None => println!("nothing drawn at pixel {},{}", a.pixel.0, a.pixel.1),
        Some(p) => {
            let v = serde_json::to_value(&p.point)?;
            println!("point {} at {:.3} m from the eye:", p.point.id, p.distance);
            for (k, value) in v.as_object().into_iter().flatten().filter(|(k, _)| *k != "id") {
                println!("  {k:18} {value}");
            }
        }
    }
    Ok(())
}
