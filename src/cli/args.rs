//! Flags shared by several commands, flattened into each once, and the value
//! parsers behind them. Defaults come from the library (`SessionOptions`,
//! `AoParams`, `DEFAULT_POINT_SIZE`, …), so a default lives in one place.

use anyhow::Result;
use clap::Args;
use pointao::camera::Camera;
use pointao::dataset::{ClassSet, ClipBox, PointFilter, ReturnFilter};
use pointao::remote::RemoteOptions;
use pointao::render::{FrameParams, FrameSettings, DEFAULT_BLEND, DEFAULT_FILL, DEFAULT_POINT_SIZE};
use pointao::shading::{AoCost, AoParams, ShadeParams, SsaoParams};
use pointao::stream::SessionOptions;
use std::path::PathBuf;

/// A CLI mirror of a library enum: the library stays free of clap, and the
/// variants' help texts live beside the flag that offers them.
macro_rules! cli_enum {
    ($(#[$meta:meta])* $name:ident => $lib:path { $($(#[$vmeta:meta])* $variant:ident => $lib_variant:ident),+ $(,)? }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
        pub enum $name { $($(#[$vmeta])* $variant),+ }

        impl From<$name> for $lib {
            fn from(v: $name) -> $lib {
                match v { $($name::$variant => <$lib>::$lib_variant),+ }
            }
        }

        impl From<$lib> for $name {
            fn from(v: $lib) -> $name {
                match v { $(<$lib>::$lib_variant => $name::$variant),+ }
            }
        }
    };
}

cli_enum! {
    /// How points are coloured.
    ColorArg => pointao::stream::ColorMode {
        /// The scan's RGB (elevation where the dataset has none).
        Rgb => Rgb,
        /// Return intensity (grey), square-root stretched over 0 to the dataset's 99th percentile.
        Intensity => Intensity,
        /// Height over the dataset's z range.
        Elevation => Elevation,
        /// ASPRS classes in a fixed palette.
        Classification => Classification,
        /// Return number over 1 to the most returns a pulse has in the dataset.
        ReturnNumber => ReturnNumber,
        /// Point source ID (flight line) over the dataset's range of IDs.
        SourceId => SourceId,
        /// GPS time over the dataset's span.
        GpsTime => GpsTime,
        /// Points per m² around each point at full resolution, estimated from the hierarchy's counts.
        Density => Density,
    }
}

cli_enum! {
    /// The colour ramp of a scalar colour mode.
    RampArg => pointao::stream::Ramp {
        /// Blue, green, yellow, red (elevation's default).
        Classic => Classic,
        /// Perceptually uniform (the default of return-number, source-id, gps-time, density).
        Viridis => Viridis,
        /// A smooth rainbow: more hues, less uniform.
        Turbo => Turbo,
        /// Black to white (intensity's default).
        Grey => Grey,
    }
}

/// `LO,HI` → a colour range (finite, LO < HI).
pub fn parse_range(s: &str) -> Result<pointao::stream::ColorRange, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let [lo, hi] = parts[..] else { return Err(format!("expected LO,HI (two numbers), got {s:?}")) };
    let num = |v: &str| v.parse::<f64>().map_err(|_| format!("{v:?} in {s:?} is not a number"));
    pointao::stream::ColorRange::new(num(lo)?, num(hi)?)
}

cli_enum! {
    /// Which splat path draws the frame.
    SplatArg => pointao::render::SplatMode {
        /// Instanced splats through the hardware rasterizer, one triangle a point, the same footprint as compute.
        Quad => Quad,
        /// Compute-shader rasterizer.
        Compute => Compute,
    }
}

cli_enum! {
    /// Which shading the frame gets.
    ShadingArg => pointao::shading::Shading {
        /// The G-buffer colour as it is.
        None => None,
        /// Lambert with a headlight (the light at the eye).
        Phong => Phong,
        /// Eye-Dome Lighting as in Potree (8 neighbours in log2 depth).
        Edl => Edl,
        /// Normal-oriented hemisphere SSAO.
        Ssao => Ssao,
        /// PointAO (Eichelbaum et al. 2013), screen space.
        #[value(name = "pointao")]
        PointAo => PointAo,
    }
}

cli_enum! {
    /// PointAO's weight of an occluding sample by its direction's angle to the normal.
    LightArg => pointao::shading::LightTerm {
        /// The slides' 1 − ⟨ω, n⟩: grazing directions weigh most.
        Slides => Slides,
        /// Every direction the same (the measured best on the analytic scenes).
        Uniform => Uniform,
        /// ⟨ω, n⟩, the rendering equation's cosine.
        Cosine => Cosine,
    }
}

cli_enum! {
    /// The resolution the AO term is computed at.
    AoResolutionArg => pointao::shading::AoResolution {
        /// Every pixel.
        Full => Full,
        /// Half the width and height, upsampled by depth.
        Half => Half,
    }
}

cli_enum! {
    /// Which G-buffer layer an image shows.
    AovArg => pointao::stream::Aov {
        /// The shaded colour.
        Color => Color,
        /// Linear depth, near white to far black over the frame's range; background black.
        Depth => Depth,
        /// View-space normals as RGB = (n + 1) / 2; background black.
        Normal => Normal,
        /// The occlusion term alone, as grey (white = open).
        Ao => Ao,
    }
}

cli_enum! {
    /// How inner nodes pick their points.
    SamplingArg => pointao::convert::Sampling {
        /// Minimum-distance (poisson-disk) sampling: the quality default.
        Poisson => Poisson,
        /// One random point per spacing-sized cell: faster, less even.
        Random => Random,
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Toggle {
    Off,
    On,
}

impl Toggle {
    pub fn on(self) -> bool {
        self == Toggle::On
    }
}

/// Shading settings shared by `render`, `view`, `demo` and the benches.
#[derive(Args, Clone)]
pub struct ShadingArgs {
    /// Shading of the G-buffer: PointAO (local detail and global relations at once), SSAO, Eye-Dome Lighting, Phong with a headlight, or none.
    #[arg(long, value_enum, default_value_t = ShadingArg::PointAo)]
    pub shading: ShadingArg,
    /// PointAO: hemispheres S_r (radii growing as j² + j·r0).
    #[arg(long, default_value_t = AoParams::default().hemispheres)]
    pub ao_hemispheres: u32,
    /// PointAO: samples per hemisphere S_h.
    #[arg(long, default_value_t = AoParams::default().samples)]
    pub ao_samples: u32,
    /// PointAO: r0 of the radius factor j² + j·r0.
    #[arg(long, default_value_t = AoParams::default().r0)]
    pub ao_r0: f32,
    /// PointAO: radius unit, fraction of the image height (hemisphere j reaches radius × height × (j² + j·r0) pixels, j from 1).
    #[arg(long, default_value_t = AoParams::default().radius)]
    pub ao_radius: f32,
    /// PointAO: δ0, the relative depth difference up to which an occluder weighs fully.
    #[arg(long, default_value_t = AoParams::default().delta0)]
    pub ao_delta0: f32,
    /// PointAO: measure a sample by its height above the pixel's tangent plane (on: slopes do not occlude themselves) or by how much nearer it is than the pixel (off: the slides' form).
    #[arg(long, value_enum, default_value_t = if AoParams::default().plane_reference { Toggle::On } else { Toggle::Off })]
    pub ao_plane_reference: Toggle,
    /// PointAO: weight of a sample by its direction's angle to the normal.
    #[arg(long, value_enum, default_value_t = AoParams::default().light.into())]
    pub ao_light: LightArg,
    /// PointAO with the plane reference: degrees an occluder must rise above the tangent plane before it counts.
    #[arg(long, default_value_t = AoParams::default().angle_bias)]
    pub ao_angle_bias: f32,
    /// PointAO: treat seen surfaces as the fronts of solids, so that a sample
    /// whose point lies behind the surface seen at its pixel (near the pixel)
    /// occludes too: the near wall of a trench, hidden from the camera behind
    /// its rim, darkens the far wall. Off: only what the G-buffer shows occludes.
    #[arg(long, value_enum, default_value_t = if AoParams::default().solid { Toggle::On } else { Toggle::Off })]
    pub ao_solid: Toggle,
    /// PointAO: darkening, colour × (1 − strength × AO).
    #[arg(long, default_value_t = AoParams::default().strength)]
    pub ao_strength: f32,
    /// PointAO: edge-aware blur of the AO term.
    #[arg(long, value_enum, default_value_t = if AoParams::default().blur { Toggle::On } else { Toggle::Off })]
    pub ao_blur: Toggle,
    /// SSAO: samples in the hemisphere.
    #[arg(long, default_value_t = SsaoParams::default().samples)]
    pub ssao_samples: u32,
    /// SSAO: hemisphere radius, fraction of the image height.
    #[arg(long, default_value_t = SsaoParams::default().radius)]
    pub ssao_radius: f32,
    /// SSAO: depth bias, relative to the view distance.
    #[arg(long, default_value_t = SsaoParams::default().bias)]
    pub ssao_bias: f32,
    /// SSAO: darkening, colour × (1 − strength × AO).
    #[arg(long, default_value_t = SsaoParams::default().strength)]
    pub ssao_strength: f32,
    /// AO (PointAO and SSAO): resolution of the term. `half` computes it on a
    /// G-buffer of half the width and height, each 2×2 block represented by
    /// its nearest surface, and brings it back with a depth-aware upsample
    /// that never blends across a depth edge: about a quarter of the cost.
    #[arg(long, value_enum, default_value_t = AoCost::default().resolution.into())]
    pub ao_resolution: AoResolutionArg,
    /// AO (PointAO and SSAO): interleaved sampling, N = 1, 2 or 4. Each pixel
    /// of an N×N tile takes 1/N² of the sample directions (the tile all of
    /// them) and the edge-aware blur, on whenever N > 1, gathers them: the
    /// sampling costs about 1/N² at the price of a softer term.
    #[arg(long, default_value_t = AoCost::default().interleave, value_parser = parse_interleave)]
    pub ao_interleave: u32,
    /// AO (PointAO and SSAO): skip hemispheres whose radius is under one
    /// pixel (they add no occlusion instead of sampling at the 1 px minimum)
    /// and hemispheres none of whose samples can land on the image. Where no
    /// hemisphere is under a pixel the image is the same as with `off`.
    #[arg(long, value_enum, default_value_t = if AoCost::default().skip { Toggle::On } else { Toggle::Off })]
    pub ao_skip: Toggle,
}

impl ShadingArgs {
    pub fn params(&self, fov_y: f32) -> ShadeParams {
        let mut p = ShadeParams::new(self.shading.into(), fov_y);
        p.ao = AoParams {
            hemispheres: self.ao_hemispheres,
            samples: self.ao_samples,
            r0: self.ao_r0,
            strength: self.ao_strength,
            blur: self.ao_blur.on(),
            radius: self.ao_radius,
            delta0: self.ao_delta0,
            plane_reference: self.ao_plane_reference.on(),
            light: self.ao_light.into(),
            angle_bias: self.ao_angle_bias,
            solid: self.ao_solid.on(),
        };
        p.ssao = SsaoParams {
            samples: self.ssao_samples,
            radius: self.ssao_radius,
            bias: self.ssao_bias,
            strength: self.ssao_strength,
            ..p.ssao
        };
        p.cost =
            AoCost { resolution: self.ao_resolution.into(), interleave: self.ao_interleave, skip: self.ao_skip.on() };
        p
    }
}

/// `--ao-interleave`: 1, 2 or 4 (the tile must divide the 4×4 block of rotations).
pub fn parse_interleave(s: &str) -> Result<u32, String> {
    match s.trim().parse::<u32>() {
        Ok(n @ (1 | 2 | 4)) => Ok(n),
        _ => Err(format!("interleave must be 1, 2 or 4 (an N×N tile shares the directions), got {s:?}")),
    }
}

/// Where the camera stands, for the commands that take one view.
#[derive(Args, Clone, Copy)]
pub struct CameraArgs {
    /// Camera position X,Y,Z in the dataset's world coordinates (negatives allowed: --eye -10,5,2).
    /// Default: `render` frames the whole scan, the benches take a low view from the default fly-through.
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true, requires = "target")]
    pub eye: Option<[f64; 3]>,
    /// Point the camera looks at, X,Y,Z.
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true, requires = "eye")]
    pub target: Option<[f64; 3]>,
}

impl CameraArgs {
    pub fn eye_target(&self) -> Option<([f64; 3], [f64; 3])> {
        self.eye.zip(self.target)
    }
}

/// View settings shared by `render`, `view` and the benches.
#[derive(Args, Clone)]
pub struct ViewArgs {
    /// Image size, WIDTHxHEIGHT.
    #[arg(long, default_value = "1280x720", value_parser = parse_size)]
    pub size: (u32, u32),
    /// Vertical field of view, degrees (0 < fov < 180).
    #[arg(long, default_value_t = pointao::camera::DEFAULT_FOV_DEGREES)]
    pub fov: f64,
    /// How points are coloured (a mode whose attribute the scan does not store falls back to elevation).
    #[arg(long, value_enum, default_value_t = ColorArg::Rgb)]
    pub color: ColorArg,
    /// Colour ramp of a scalar --color (default: classic for elevation, grey for intensity, else viridis).
    #[arg(long, value_enum)]
    pub ramp: Option<RampArg>,
    /// Values at the ramp's ends, LO,HI in the mode's unit (m, s, pts/m², ...); values outside
    /// take the end colours. Default: the dataset's range for the mode.
    #[arg(long, value_parser = parse_range, allow_hyphen_values = true)]
    pub range: Option<pointao::stream::ColorRange>,
    /// Splat path: the compute rasterizer (default: faster), or instanced splats through the hardware rasterizer.
    #[arg(long, value_enum, default_value_t = pointao::render::SplatMode::default().into())]
    pub splat: SplatArg,
    /// Most points drawn per frame (at least 1; 5000000 or 5e6).
    #[arg(long, default_value_t = SessionOptions::default().point_budget, value_parser = parse_count)]
    pub point_budget: u64,
    /// Nodes projecting smaller than this many pixels are skipped.
    #[arg(long, default_value_t = SessionOptions::default().min_node_px)]
    pub min_node_px: f64,
    #[command(flatten)]
    pub shading: ShadingArgs,
    /// Splat diameter as a multiple of the node spacing; poisson neighbours
    /// sit 1–1.5 spacings apart, so the default 1.5 closes most gaps.
    #[arg(long, default_value_t = DEFAULT_POINT_SIZE)]
    pub point_size: f32,
    /// Compute splats: average the colours of every point within 1% of each
    /// pixel's nearest depth (off: the nearest point's colour).
    #[arg(long, value_enum, default_value_t = if DEFAULT_BLEND { Toggle::On } else { Toggle::Off })]
    pub blend: Toggle,
    /// Fill the background pixels that surface encloses (gaps between
    /// splats), from the farthest surface around them; real gaps wider than
    /// 9 px and the sky above a horizon stay open. Both splat paths.
    #[arg(long, value_enum, default_value_t = if DEFAULT_FILL { Toggle::On } else { Toggle::Off })]
    pub fill: Toggle,
    #[command(flatten)]
    pub filter: FilterArgs,
}

impl ViewArgs {
    /// The view flags at their defaults, as a user who passes none gets them
    /// (for commands such as `demo` that render without offering every flag).
    pub fn defaults() -> ViewArgs {
        #[derive(clap::Parser)]
        struct Only {
            #[command(flatten)]
            view: ViewArgs,
        }
        <Only as clap::Parser>::parse_from(["pointao"]).view
    }

    pub fn session(&self) -> SessionOptions {
        SessionOptions {
            point_budget: self.point_budget,
            min_node_px: self.min_node_px,
            color: pointao::stream::ColorSpec {
                mode: self.color.into(),
                ramp: self.ramp.map(Into::into),
                range: self.range,
            },
            filter: self.filter.filter(),
            ..SessionOptions::default()
        }
    }

    /// The one check of a view's settings, the same as the viewer's.
    pub fn validate(&self) -> Result<()> {
        pointao::stream::check_view(self.size, self.fov, self.point_size, &self.session()).map_err(anyhow::Error::msg)
    }

    /// Whether the chosen shading reads normals (the frame skips their fit otherwise).
    pub fn needs_normals(&self) -> bool {
        pointao::shading::Shading::from(self.shading.shading).needs_normals()
    }

    /// The frame settings these options choose (the benches keep them along their paths).
    pub fn frame_settings(&self) -> FrameSettings {
        FrameSettings {
            point_size: self.point_size,
            blend: self.blend.on(),
            fill: self.fill.on(),
            normals: self.needs_normals(),
        }
    }

    /// The frame for `camera`: these settings, and the filter made relative to its eye.
    pub fn frame_params(&self, camera: &Camera) -> FrameParams {
        self.frame_settings()
            .params(camera, self.size, self.splat.into())
            .with_filter(&self.filter.filter(), camera.eye)
    }
}

/// `X,Y,Z`, three finite numbers.
pub fn parse_vec3(s: &str) -> Result<[f64; 3], String> {
    match parse_numbers(s, 3)?[..] {
        [x, y, z] => Ok([x, y, z]),
        _ => unreachable!("parse_numbers checks the count"),
    }
}

/// `MINX,MINY,MINZ,MAXX,MAXY,MAXZ`, each minimum at most its maximum.
pub fn parse_bbox(s: &str) -> Result<([f64; 3], [f64; 3]), String> {
    let v = parse_numbers(s, 6)?;
    let (lo, hi) = ([v[0], v[1], v[2]], [v[3], v[4], v[5]]);
    if let Some(a) = (0..3).find(|&a| lo[a] > hi[a]) {
        let axis = ['X', 'Y', 'Z'][a];
        return Err(format!("MIN{axis} {} is larger than MAX{axis} {}", lo[a], hi[a]));
    }
    Ok((lo, hi))
}

/// `n` comma-separated finite numbers.
pub fn parse_numbers(s: &str, n: usize) -> Result<Vec<f64>, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>().map_err(|_| format!("{:?} is not a number", t.trim())))
        .collect::<Result<_, _>>()?;
    if v.len() != n || !v.iter().all(|c| c.is_finite()) {
        return Err(format!("expected {n} finite comma-separated numbers, got {s:?}"));
    }
    Ok(v)
}

/// `WIDTHxHEIGHT`, 1..=16384 on each side.
pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(|| format!("expected WIDTHxHEIGHT, got {s:?}"))?;
    let (w, h): (u32, u32) = (
        w.trim().parse().map_err(|_| format!("bad width in {s:?}"))?,
        h.trim().parse().map_err(|_| format!("bad height in {s:?}"))?,
    );
    if w == 0 || h == 0 || w > 16384 || h > 16384 {
        return Err(format!("size must be 1..16384 on each side, got {s:?}"));
    }
    Ok((w, h))
}

/// A count of at least 1, as an integer or in scientific notation (`5000000`, `5e6`, `1e12`).
pub fn parse_count(s: &str) -> Result<u64, String> {
    let t = s.trim().replace('_', "");
    if let Ok(n) = t.parse::<u64>() {
        return if n >= 1 { Ok(n) } else { Err("must be at least 1".into()) };
    }
    let v: f64 = t.parse().map_err(|_| format!("{s:?} is not a count (try 5000000 or 5e6)"))?;
    if !(v.is_finite() && v >= 1.0 && v.fract() == 0.0 && v <= u64::MAX as f64) {
        return Err(format!("{s:?} must be a whole number of at least 1"));
    }
    Ok(v as u64)
}

/// An age: `90s`, `30m`, `12h`, `2d` (a bare number is seconds).
pub fn parse_age(s: &str) -> Result<std::time::Duration, String> {
    let t = s.trim().to_ascii_lowercase();
    let (num, unit) = match t.char_indices().find(|(_, c)| c.is_ascii_alphabetic()) {
        Some((i, _)) => t.split_at(i),
        None => (t.as_str(), "s"),
    };
    let mult = match unit {
        "s" => 1.0,
        "m" | "min" => 60.0,
        "h" => 3600.0,
        "d" => 86400.0,
        _ => return Err(format!("not an age: {s:?} (try 30m, 12h or 2d)")),
    };
    let v: f64 = num.trim().parse().map_err(|_| format!("not an age: {s:?} (try 30m, 12h or 2d)"))?;
    if !(v.is_finite() && v > 0.0) {
        return Err(format!("age must be positive: {s:?}"));
    }
    Ok(std::time::Duration::from_secs_f64(v * mult))
}

/// A byte size: `2G`, `512M`, `1500000000` (K, M, G, T are powers of 1024).
pub fn parse_bytes(s: &str) -> Result<u64, String> {
    let t = s.trim().to_ascii_uppercase();
    let t = t.trim_end_matches("IB").trim_end_matches('B');
    let (num, mult) = match t.chars().last() {
        Some('K') => (&t[..t.len() - 1], 1u64 << 10),
        Some('M') => (&t[..t.len() - 1], 1 << 20),
        Some('G') => (&t[..t.len() - 1], 1 << 30),
        Some('T') => (&t[..t.len() - 1], 1 << 40),
        _ => (t, 1),
    };
    let v: f64 = num.trim().parse().map_err(|_| format!("not a size: {s:?} (try 2G or 512M)"))?;
    if !(v.is_finite() && v > 0.0) {
        return Err(format!("size must be positive: {s:?}"));
    }
    Ok((v * mult as f64) as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_take_scientific_notation() {
        assert_eq!(parse_count("1e12"), Ok(1_000_000_000_000));
        assert_eq!(parse_count("5_000_000"), Ok(5_000_000));
        assert!(parse_count("0").is_err());
        assert!(parse_count("1.5").is_err());
        assert!(parse_count("nan").is_err());
    }

    #[test]
    fn bbox_takes_negatives_and_checks_order() {
        assert_eq!(parse_bbox("-1,-2,-3,4,5,6"), Ok(([-1.0, -2.0, -3.0], [4.0, 5.0, 6.0])));
        assert!(parse_bbox("1,2,3,0,5,6").unwrap_err().contains("MINX"));
        assert!(parse_bbox("1,2,3").is_err());
    }
}

/// How a `DATASET` given as a URL (`http(s)://`, `s3://`, `gs://`, `az://`) is read; local paths ignore these.
#[derive(Args, Clone)]
pub struct RemoteArgs {
    /// Folder of the on-disk cache of byte ranges fetched from URLs, or `off`
    /// (default: $XDG_CACHE_HOME/pointao, else ~/.cache/pointao).
    #[arg(long, value_name = "DIR|off")]
    pub cache_dir: Option<PathBuf>,
    /// Most bytes the range cache keeps (least recently used ranges go first).
    #[arg(long, default_value = "1G", value_parser = parse_bytes)]
    pub cache_size: u64,
    /// Retries of a failed HTTP request (5xx, dropped connection) before it is an error.
    #[arg(long, default_value_t = RemoteOptions::default().max_retries)]
    pub retries: usize,
}

impl RemoteArgs {
    pub fn options(&self) -> RemoteOptions {
        let cache_dir = match &self.cache_dir {
            Some(d) if d.as_os_str() == "off" => None,
            Some(d) => Some(d.clone()),
            None => RemoteOptions::default_cache_dir(),
        };
        RemoteOptions { cache_dir, cache_bytes: self.cache_size, max_retries: self.retries, ..RemoteOptions::default() }
    }
}

/// Which points a command keeps (the same flags on `export`, `render`, `view`, `pick` and `profile`).
#[derive(Args, Clone, Debug, Default)]
pub struct FilterArgs {
    /// Keep points inside MINX,MINY,MINZ,MAXX,MAXY,MAXZ (world coordinates, inclusive; negatives allowed).
    #[arg(long, alias = "bbox", value_name = "MINX,MINY,MINZ,MAXX,MAXY,MAXZ", value_parser = parse_bbox, allow_hyphen_values = true)]
    pub clip_box: Option<([f64; 3], [f64; 3])>,
    /// Keep the points outside the clip box instead of those inside.
    #[arg(long, requires = "clip_box")]
    pub clip_outside: bool,
    /// Keep only these ASPRS classes: numbers and ranges, e.g. `2,6` or `1-5,9` (2 ground, 3–5 vegetation, 6 building, 9 water).
    #[arg(long, value_name = "LIST", value_parser = parse_classes)]
    pub classes: Option<ClassSet>,
    /// Keep only `first`, `last` or `only` (single) returns, or return number N.
    #[arg(long, value_name = "first|last|only|N", value_parser = ReturnFilter::parse)]
    pub returns: Option<ReturnFilter>,
}

/// Whether a command writing one file may replace an existing one, and other hosts' leftovers beside it.
#[derive(Args, Clone)]
pub struct ReplaceArgs {
    /// Replace an existing file.
    #[arg(long)]
    pub force: bool,
    /// Also remove staging files that runs on other hosts left beside the
    /// output (a shared file system) once they are older than AGE (30m, 12h, 2d).
    #[arg(long, value_name = "AGE", value_parser = parse_age)]
    pub clean_stale: Option<std::time::Duration>,
}

impl ReplaceArgs {
    pub fn replace(&self) -> pointao::staging::Replace {
        pointao::staging::Replace { force: self.force, clean_stale: self.clean_stale }
    }
}

impl FilterArgs {
    pub fn filter(&self) -> PointFilter {
        PointFilter {
            clip: self.clip_box.map(|(min, max)| ClipBox { min, max, outside: self.clip_outside }),
            classes: self.classes,
            returns: self.returns,
        }
    }
}

/// `2,6`, `1-5,9`: ASPRS class numbers 0–255 and inclusive ranges.
pub fn parse_classes(s: &str) -> Result<ClassSet, String> {
    let class = |t: &str| t.trim().parse::<u8>().map_err(|_| format!("{:?} is not a class number 0–255", t.trim()));
    let mut set = ClassSet::NONE;
    for part in s.split(',').filter(|t| !t.trim().is_empty()) {
        let (lo, hi) = match part.split_once('-') {
            Some((a, b)) => (class(a)?, class(b)?),
            None => (class(part)?, class(part)?),
        };
        if lo > hi {
            return Err(format!("range {lo}-{hi} runs backwards"));
        }
        (lo..=hi).for_each(|c| set.insert(c));
    }
    if set == ClassSet::NONE {
        return Err(format!("no class in {s:?}"));
    }
    Ok(set)
}

#[cfg(test)]
mod filter_tests {
    use super::*;

    #[test]
    fn classes_take_lists_and_ranges() {
        assert_eq!(parse_classes("2,6"), Ok(ClassSet::of([2, 6])));
        assert_eq!(parse_classes("1-3, 9"), Ok(ClassSet::of([1, 2, 3, 9])));
        assert!(parse_classes("5-1").is_err());
        assert!(parse_classes("256").is_err());
        assert!(parse_classes("").is_err());
    }
}
