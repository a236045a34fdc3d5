//! Ground-truth ambient occlusion of a point list, ray traced on the CPU
//! (`pointao::shading::truth`): every point a sphere of the splat radius,
//! cosine-weighted f64 rays, the renderer's camera model.
//!
//! ```text
//! ground_truth_ao --points cloud.xyz --eye 0,-9,3 --target 0,2,0.5 --fov 50 \
//!     --size 320x240 --radius 0.1 --rays 512 --seed 1 --out ao.png [--raw ao.f32]
//! ```
//! `cloud.xyz`: one point a line, `x y z` (more columns are ignored; `#` starts
//! a comment). The PNG is visibility (white = unoccluded, background white);
//! `--raw` writes the occlusion as little-endian f32, row-major, top row first.

use clap::Parser;
use glam::DVec3;
use pointao::camera::Camera;
use pointao::shading::truth::{ground_truth_ao, TruthParams};
use std::path::PathBuf;

#[derive(Parser)]
#[command(about = "Ray-traced ground-truth AO of a point cloud (spheres of the splat radius)")]
struct Args {
    /// Text file of points, `x y z` a line.
    #[arg(long)]
    points: PathBuf,
    /// Eye, `x,y,z`.
    #[arg(long, value_parser = parse_vec)]
    eye: DVec3,
    /// Look-at target, `x,y,z`.
    #[arg(long, value_parser = parse_vec)]
    target: DVec3,
    /// Vertical field of view, degrees.
    #[arg(long, default_value_t = 60.0)]
    fov: f64,
    /// Target size, `WxH`.
    #[arg(long, default_value = "320x240")]
    size: String,
    /// Sphere (splat) radius, world units.
    #[arg(long, default_value_t = 0.05)]
    radius: f64,
    /// Rays per pixel.
    #[arg(long, default_value_t = 256)]
    rays: u32,
    /// Occluders beyond this distance do not count (default: all count).
    #[arg(long)]
    max_distance: Option<f64>,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output PNG (grey visibility).
    #[arg(long)]
    out: PathBuf,
    /// Also write the occlusion as raw little-endian f32.
    #[arg(long)]
    raw: Option<PathBuf>,
}

fn parse_vec(s: &str) -> Result<DVec3, String> {
    let v: Vec<f64> =
        s.split(',').map(|c| c.trim().parse::<f64>().map_err(|e| format!("{s:?}: {e}"))).collect::<Result<_, _>>()?;
    match v.as_slice() {
        [x, y, z] => Ok(DVec3::new(*x, *y, *z)),
        _ => Err(format!("{s:?}: expected x,y,z")),
    }
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let (w, h) = args
        .size
        .split_once('x')
        .and_then(|(w, h)| Some((w.parse::<u32>().ok()?, h.parse::<u32>().ok()?)))
        .ok_or_else(|| anyhow::anyhow!("--size {:?}: expected WxH", args.size))?;
    let text =
        std::fs::read_to_string(&args.points).map_err(|e| anyhow::anyhow!("reading {}: {e}", args.points.display()))?;
    let mut points = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let v: Vec<f64> = line.split_whitespace().take(3).filter_map(|c| c.parse().ok()).collect();
        anyhow::ensure!(v.len() == 3, "{}:{}: expected `x y z`, got {line:?}", args.points.display(), n + 1);
        points.push(DVec3::new(v[0], v[1], v[2]));
    }
    let camera = Camera::new(args.eye, args.target, args.fov);
    let params = TruthParams {
        splat_radius: args.radius,
        rays: args.rays,
        max_distance: args.max_distance.unwrap_or(f64::INFINITY),
        seed: args.seed,
    };
    let start = std::time::Instant::now();
    let image = ground_truth_ao(&points, &camera, w, h, &params);
    eprintln!("{} points, {w}×{h}, {} rays a pixel: {:.2} s", points.len(), args.rays, start.elapsed().as_secs_f64());
    pointao::shading::term_to_grey(&image.ao, w, h, 1.0).save(&args.out)?;
    if let Some(raw) = &args.raw {
        std::fs::write(raw, bytemuck::cast_slice::<f32, u8>(&image.ao))?;
    }
    Ok(())
}
