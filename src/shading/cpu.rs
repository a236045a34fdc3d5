//! CPU references of every pass, in f32, with the GPU's sample tables: the
//! tests compare each GPU pass against these per pixel, and tools use them
//! without a GPU. Inputs are row-major, top row first, as
//! `Renderer::read_linear_depth` / `read_normals` / `read_color` return them.

use super::pattern::{self, Sample};
use super::pointao::{self, depth_at};
use super::{AoParams, EdlParams, FrameConsts, PhongParams, ShadeParams, Shading, SsaoParams};

/// Hemispheres and samples as the passes use them (clamped).
pub fn ao_counts(ao: &AoParams) -> (u32, u32) {
    (ao.hemispheres.clamp(1, 16), ao.samples.clamp(1, 4096))
}

/// The pixel radius of PointAO hemisphere `j` (see [`super::pointao`]).
pub fn pointao_radius_px(ao: &AoParams, j: usize, frame: &FrameConsts) -> f32 {
    let jj = (j + 1) as f32;
    let r0 = if ao.r0.is_finite() { ao.r0 } else { 0.0 };
    let radius = if ao.radius.is_finite() { ao.radius.max(0.0) } else { 0.0 };
    pattern::clamp_radius_px(radius * frame.height as f32 * (jj * jj + jj * r0), frame.width, frame.height)
}

pub fn pointao_table(ao: &AoParams, frame: &FrameConsts) -> Vec<Sample> {
    let (s_r, s_h) = ao_counts(ao);
    pattern::table(s_r as usize, s_h as usize, |j| pointao_radius_px(ao, j, frame), |_| 1.0)
}

pub fn ssao_samples(ssao: &SsaoParams) -> u32 {
    ssao.samples.clamp(1, 4096)
}

/// SSAO's radius in pixels.
pub fn ssao_radius_px(ssao: &SsaoParams, frame: &FrameConsts) -> f32 {
    let r = if ssao.radius.is_finite() { ssao.radius.max(0.0) } else { 0.0 };
    pattern::clamp_radius_px(r * frame.height as f32, frame.width, frame.height)
}

/// SSAO's world radius per metre of view distance: pixels × 2 tan(fov/2) / height.
pub fn ssao_k(ssao: &SsaoParams, frame: &FrameConsts) -> f32 {
    ssao_radius_px(ssao, frame) * 2.0 * frame.tan_half_fov() / frame.height as f32
}

pub fn ssao_table(ssao: &SsaoParams, frame: &FrameConsts) -> Vec<Sample> {
    let r = ssao_radius_px(ssao, frame);
    pattern::table(1, ssao_samples(ssao) as usize, |_| r, pattern::ssao_length)
}

/// EDL's table: one ring of the 8 rounded neighbours (direction unused).
pub fn edl_table(edl: &EdlParams) -> Vec<Sample> {
    pattern::edl_offsets(edl.radius).iter().map(|&offset| Sample { offset, length: 1.0, dir: [0.0; 3] }).collect()
}

fn per_pixel(frame: &FrameConsts, f: impl Fn(u32, u32) -> f32 + Sync) -> Vec<f32> {
    use rayon::prelude::*;
    (0..frame.width * frame.height).into_par_iter().map(|i| f(i % frame.width, i / frame.width)).collect()
}

/// PointAO term per pixel (0 … 1), the twin of `shaders/shade_pointao.wgsl`.
pub fn pointao(depth: &[f32], normals: &[[f32; 3]], frame: &FrameConsts, ao: &AoParams) -> Vec<f32> {
    let (s_r, s_h) = ao_counts(ao);
    let table = pointao_table(ao, frame);
    let consts = pointao::Consts {
        width: frame.width,
        height: frame.height,
        s_r,
        s_h,
        delta0: pointao::clamp_delta0(ao.delta0),
        plane: ao.plane_reference,
        light: ao.light,
        slope_bias: pointao::slope_bias(ao.angle_bias),
        tan_half_fov: frame.tan_half_fov(),
        aspect: frame.aspect(),
    };
    per_pixel(frame, |x, y| pointao::occlusion_at(depth, normals, x, y, &consts, &table))
}

/// SSAO's soft depth comparison width (relative depth).
pub const SSAO_SOFTNESS: f32 = 0.01;

/// SSAO term per pixel (0 … 1), the twin of `shaders/shade_ssao.wgsl`.
///
/// Normal-oriented hemisphere: sample point S = P + k·z(P)·len_i·ω_i (ω flipped
/// into n's hemisphere), read at the pixel offset the table gives (constant in
/// pixels, since the world radius is proportional to z); occluded when the
/// scene there is nearer than S by more than `bias` (a soft step of width
/// [`SSAO_SOFTNESS`]), weighted by the range check smoothstep(0, 1, k / |Δz/z|).
pub fn ssao(depth: &[f32], normals: &[[f32; 3]], frame: &FrameConsts, ssao: &SsaoParams) -> Vec<f32> {
    let (w, h) = (frame.width, frame.height);
    let samples = ssao_samples(ssao);
    let table = ssao_table(ssao, frame);
    let k = ssao_k(ssao, frame);
    let bias = if ssao.bias.is_finite() { ssao.bias } else { 0.0 };
    per_pixel(frame, |x, y| {
        let zp = depth_at(depth, w, h, i64::from(x), i64::from(y)).unwrap_or(0.0);
        if zp <= 0.0 {
            return 0.0;
        }
        let n = normals[(y * w + x) as usize];
        let rotation = pattern::rotation_of(x, y);
        let (mut sum, mut count) = (0.0f32, 0u32);
        for i in 0..samples as usize {
            let s = table[rotation * samples as usize + i];
            let dotn = s.dir[0] * n[0] + s.dir[1] * n[1] + s.dir[2] * n[2];
            let sign = if dotn < 0.0 { -1.0 } else { 1.0 };
            let qx = i64::from(x) + (sign * s.offset[0]) as i64;
            let qy = i64::from(y) + (sign * s.offset[1]) as i64;
            let Some(zq) = depth_at(depth, w, h, qx, qy) else { continue };
            count += 1;
            if zq <= 0.0 {
                continue;
            }
            let zs = 1.0 - k * s.length * sign * s.dir[2];
            let occ = ((zs - zq / zp - bias) / SSAO_SOFTNESS).clamp(0.0, 1.0);
            let rel = ((zp - zq) / zp).abs().max(1e-6);
            let range = pointao::smooth((k / rel).clamp(0.0, 1.0));
            sum += occ * range;
        }
        sum / count.max(1) as f32
    })
}

/// Potree's EDL term (1 − shade) per pixel, the twin of `shaders/shade_edl.wgsl`:
/// response = mean over 8 neighbours of max(0, log2 z(P) − log2 z(q)), a
/// neighbour seen from a background pixel adds 100 (the silhouette), off-screen
/// and background neighbours add nothing; shade = exp(−300 × strength × response).
pub fn edl(depth: &[f32], frame: &FrameConsts, edl: &EdlParams) -> Vec<f32> {
    let (w, h) = (frame.width, frame.height);
    let table = edl_table(edl);
    let strength = if edl.strength.is_finite() { edl.strength.max(0.0) } else { 0.0 };
    per_pixel(frame, |x, y| {
        let zp = depth_at(depth, w, h, i64::from(x), i64::from(y)).unwrap_or(0.0);
        let lp = if zp > 0.0 { zp.log2() } else { 0.0 };
        let mut sum = 0.0f32;
        for s in &table {
            let Some(zq) = depth_at(depth, w, h, i64::from(x) + s.offset[0] as i64, i64::from(y) + s.offset[1] as i64)
            else {
                continue;
            };
            if zq > 0.0 {
                sum += if zp > 0.0 { (lp - zq.log2()).max(0.0) } else { 100.0 };
            }
        }
        let response = sum / 8.0;
        1.0 - (-response * 300.0 * strength).exp()
    })
}

/// The unit vector from the point seen at pixel (x, y) towards the eye (view space).
pub fn to_eye(x: u32, y: u32, frame: &FrameConsts) -> [f32; 3] {
    let t = frame.tan_half_fov();
    let ndc_x = (x as f32 + 0.5) * 2.0 / frame.width as f32 - 1.0;
    let ndc_y = 1.0 - (y as f32 + 0.5) * 2.0 / frame.height as f32;
    let v = [-ndc_x * t * frame.aspect(), -ndc_y * t, 1.0];
    let len = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    [v[0] / len, v[1] / len, v[2] / len]
}

/// Headlight term 1 − (ambient + diffuse × max(⟨n, L⟩, 0)), clamped to [0, 1];
/// 0 where there is no point or no normal. Twin of `shaders/shade_phong.wgsl`.
pub fn phong(depth: &[f32], normals: &[[f32; 3]], frame: &FrameConsts, phong: &PhongParams) -> Vec<f32> {
    let (w, h) = (frame.width, frame.height);
    per_pixel(frame, |x, y| {
        let zp = depth_at(depth, w, h, i64::from(x), i64::from(y)).unwrap_or(0.0);
        let n = normals[(y * w + x) as usize];
        if zp <= 0.0 || n[0] * n[0] + n[1] * n[1] + n[2] * n[2] <= 0.0 {
            return 0.0;
        }
        let l = to_eye(x, y, frame);
        let lambert = (n[0] * l[0] + n[1] * l[1] + n[2] * l[2]).max(0.0);
        (1.0 - (phong.ambient + phong.diffuse * lambert)).clamp(0.0, 1.0)
    })
}

/// Relative depth difference at which the blur's weight reaches 0.
pub const BLUR_EDGE: f32 = 0.05;
const BINOMIAL: [f32; 5] = [1.0, 4.0, 6.0, 4.0, 1.0];

/// Edge-aware 5×5 blur of a term, the twin of `shaders/ao_blur.wgsl`: binomial
/// weights × max(0, 1 − |z(q) − z(p)| / (BLUR_EDGE z(p))); background and
/// off-screen neighbours are left out, background pixels keep their term.
pub fn blur(term: &[f32], depth: &[f32], frame: &FrameConsts) -> Vec<f32> {
    let (w, h) = (frame.width, frame.height);
    per_pixel(frame, |x, y| {
        let centre = term[(y * w + x) as usize];
        let zp = depth_at(depth, w, h, i64::from(x), i64::from(y)).unwrap_or(0.0);
        if zp <= 0.0 {
            return centre;
        }
        let (mut sum, mut weight) = (0.0f32, 0.0f32);
        for dy in -2i64..=2 {
            for dx in -2i64..=2 {
                let (qx, qy) = (i64::from(x) + dx, i64::from(y) + dy);
                let Some(zq) = depth_at(depth, w, h, qx, qy) else { continue };
                if zq <= 0.0 {
                    continue;
                }
                let edge = (1.0 - (zq - zp).abs() / (BLUR_EDGE * zp)).max(0.0);
                let wgt = BINOMIAL[(dx + 2) as usize] * BINOMIAL[(dy + 2) as usize] * edge;
                sum += wgt * term[qy as usize * w as usize + qx as usize];
                weight += wgt;
            }
        }
        sum / weight.max(1e-6)
    })
}

/// colour × clamp(1 − gain × term, 0, 1), alpha kept: the twin of `shaders/shade_compose.wgsl`.
pub fn compose(color: &image::RgbaImage, term: &[f32], gain: f32) -> image::RgbaImage {
    let mut out = color.clone();
    for (p, &t) in out.pixels_mut().zip(term) {
        let f = (1.0 - gain * t).clamp(0.0, 1.0);
        for c in &mut p.0[..3] {
            *c = ((f32::from(*c) / 255.0 * f) * 255.0).round().clamp(0.0, 255.0) as u8;
        }
    }
    out
}

/// The whole stage on the CPU: the term (after the blur, when on) and the shaded image.
pub fn shade(
    color: &image::RgbaImage,
    depth: &[f32],
    normals: &[[f32; 3]],
    params: &ShadeParams,
) -> (Vec<f32>, image::RgbaImage) {
    let frame = FrameConsts::new(color.width(), color.height(), params.fov_y);
    let mut term = term(depth, normals, &frame, params);
    if params.blur() {
        term = blur(&term, depth, &frame);
    }
    let image = compose(color, &term, params.gain());
    (term, image)
}

/// The method's term, before the blur.
pub fn term(depth: &[f32], normals: &[[f32; 3]], frame: &FrameConsts, params: &ShadeParams) -> Vec<f32> {
    match params.shading {
        Shading::None => vec![0.0; (frame.width * frame.height) as usize],
        Shading::Phong => phong(depth, normals, frame, &params.phong),
        Shading::Edl => edl(depth, frame, &params.edl),
        Shading::Ssao => ssao(depth, normals, frame, &params.ssao),
        Shading::PointAo => pointao(depth, normals, frame, &params.ao),
    }
}
