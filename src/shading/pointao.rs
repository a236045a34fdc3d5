//! PointAO (Eichelbaum, Hlawitschka, Scheuermann, EuroVis 2013) in screen
//! space, and what this crate does about each trap of the slides' formulas.
//!
//! ```text
//! PointAO(P) = Σ_{j=0}^{S_r−1} AO_{S_h,j}(P, r_j)
//! AO_{S,l}(P, r) = (1/S) Σ_i (1 − V(rω_i, P)) · g_l(rω_i, P)
//! V = 1 if d(P) − d(P+ω) < 0;  g_l = g_depth · g_light;  g_light = 1 − ⟨ω, n(P)⟩
//! g_depth = 0 if Δd > δ(l); 1 if Δd < δ0; else 1 − h((Δd − δ0)/(δ(l) − δ0))
//! δ(l) = (1 − l/S_r)²,  h(x) = 3x² − 2x³
//! ```
//!
//! How it runs (`shaders/shade_pointao.wgsl`, CPU reference
//! [`occlusion_at`]): for each hemisphere j and each of the S_h fixed
//! directions ω_i (see [`super::pattern`]), ω_i is flipped into the
//! hemisphere of the pixel's normal (by the sign of ⟨ω, n⟩), the pixel at the
//! screen offset r_j·ω_i.xy is read, and its depth decides V and g_depth.
//!
//! Decisions, trap by trap:
//! - **d is linear depth.** Under reverse-Z with an infinite far plane the
//!   depth buffer holds near/z: neither linear nor bounded away from 0 at the
//!   far end, and 1/(1 − d) is z/(z − near) there (or z/near read as a
//!   conventional buffer), a number that depends on the near plane. The
//!   passes use the G-buffer's linear depth z (view distance) and define
//!   Δd = clamp((z(P) − z(P+ω)) / z(P), −1, 1), the *relative* depth
//!   difference: scale free (the same at 5 cm and at 10,000 km) and in
//!   [−1, 1] as the slides require; positive when the sample is nearer.
//! - **Radius.** r_j = 1/(1−d)·z(P)·(j² + j·r0): the z(P) factor makes the
//!   world radius grow with distance (near pixels small radii for detail, far
//!   pixels large radii for smooth shadows); projected with the focal length
//!   (height / (2 tan(fov/2)) / z) the z cancels, so in pixels
//!   r_j = radius × height × (j'² + j'·r0), j' = j + 1, clamped to
//!   [1, 4 × max(w, h)] px. 1/(1−d) is dropped (it is ≈ 1 for z ≫ near in the
//!   only reading that stays bounded). `radius` is a fraction of the target
//!   height so a setting looks the same at any resolution.
//! - **j = 0** gives radius 0 for any r0 (j² + j·r0 = 0): the first hemisphere
//!   would read the pixel itself. The radius factor counts j from 1 (j' above);
//!   δ(l) keeps l = j. The 1 px minimum also covers r0 < 0 or radius 0.
//! - **δ(l) < δ0**: the last hemisphere has δ = 1/S_r², which a large δ0 passes,
//!   and δ(l) = δ0 divides by zero. δ(l) is clamped to ≥ δ0 + 1e-4 and δ0 to [0, 0.9].
//! - **The ramp.** The slides print h((δ(l) − δ0)/(δ(l) − δ0)), a constant;
//!   the ramp in Δd above is used: full weight up to δ0, smoothly to 0 at δ(l),
//!   so occluders far in front (relative to the pixel's depth) are ignored.
//! - **V at Δd = 0.** Read literally, V = 0 (occluded) when the sample has
//!   exactly the pixel's depth, so a flat wall facing the camera would be fully
//!   occluded. A sample occludes only when it is strictly nearer (Δd > 0).
//! - **S_r = 1** works (δ(0) = 1; OpenWalnut's δ over S_r − 1 would divide by 0).
//! - **Samples off screen** are not counted: AO_j divides by the number of
//!   samples that landed on the target; **zero valid samples** gives AO_j = 0.
//! - **Background** samples (depth 0) count as visible (never occlude);
//!   a background pixel gets AO 0 (unoccluded).
//! - **Normalisation.** The slides sum the hemispheres (0 … S_r); the term this
//!   crate stores is the mean over hemispheres (0 … 1), so one strength means
//!   the same darkening for every S_r. The shaded colour is
//!   colour × clamp(1 − strength × AO, 0, 1).
//! - **Slopes occlude themselves.** Read literally (Δd against the pixel's own
//!   depth, full weight below δ0), every surface that is not perpendicular to
//!   the view axis sees the nearer half of itself as occluders: an open
//!   tilted wall is grey. With `AoParams::plane_reference` (the default) Δd is
//!   the sample's height above the pixel's tangent plane (from its normal),
//!   relative to the pixel's depth: Δd = ⟨n, Q − P⟩ / z(P), with P and Q the
//!   view-space points of the pixel and the sample (the pixel's own depth
//!   without a normal), and the weight rises smoothly from 0 at Δd = 0 to 1
//!   at δ0, so planes get no occlusion at any angle.
//! - **Height, not depth along the ray.** An earlier form measured Δd as the
//!   depth the tangent plane has on the sample's ray minus the sample's depth.
//!   That is the height divided by |⟨n, ray⟩|: on a wall seen at a grazing
//!   angle it grows without bound, so the real occluders of the wall (the rim
//!   of the trench's near side, standing in for the near wall the camera
//!   cannot see) came out "far in front" and the δ(l) ramp dropped them. The
//!   trench's walls were then lighter than its floor, the reverse of the
//!   truth (crease r −0.67 on the exact G-buffer; with the height, +0.57).
//! - **Angle bias** (plane reference only): Δd is reduced by
//!   tan(`angle_bias`) × the sample's distance along the tangent plane, so
//!   a sample counts only when it rises above the plane at more than that
//!   elevation, as horizon-based AO does. Normals fitted to splatted depth
//!   still wobble by a few degrees; without the bias a gently curved or noisy
//!   floor occludes itself in stripes. The default is the measurement's.
//! - **Occluders the G-buffer cannot hold** (`AoParams::solid`). A G-buffer
//!   keeps the nearest surface of each pixel only, so an occluder hidden
//!   from the camera never occludes: the far wall of a trench is lit by
//!   its near wall, which stands behind the rim the camera sees. With the
//!   solid test each sample also stands for its 3D point S = P + r_j ω (ω
//!   flipped into the normal's hemisphere, r_j the ring's world radius,
//!   z(S) = z(P)(1 − k_j ω_z) with k_j = r_j / z(P)); S lying behind the
//!   surface Q seen at its pixel by more than [`SOLID_BIAS`] occludes, as in
//!   SSAO, weighted by h([`SOLID_REACH`] k_j z(P) / |Q − P|) so that an
//!   object far in front, which hides S without occluding P, casts no halo.
//!   A sample occludes by the larger of its two weights. It assumes that
//!   what the camera sees are the fronts of solids: right for ground and
//!   buildings, wrong for a thin sheet or a canopy. On the trench's exact
//!   G-buffer it cuts the error after the fit by a third (RMSE 0.061 → 0.042
//!   at S_r 3, S_h 32); on the box, the stairs and the tower, which hide
//!   nothing that occludes, it adds 7–21 % at that setting (`pointao bench
//!   analytic`), so it stays off by default.
//! - **g_light** = 1 − ⟨ω, n⟩ (`LightTerm::Slides`) with ω flipped into the
//!   normal's hemisphere, so it lies in [0, 1] (clamped for the slightly
//!   non-unit half-float normals); a pixel without a normal (0) gets
//!   g_light = 1. `LightTerm::Uniform` (the default) weighs every direction
//!   alike and `LightTerm::Cosine` by ⟨ω, n⟩, the rendering equation's weight.
//! - **No NaN/Inf:** every division has a positive denominator (z(P) > 0,
//!   δ(l) − δ0 ≥ 1e-4, max(count, 1)); depths that are not positive finite
//!   floats are treated as background before any arithmetic.
//!
//! **Defaults, by measurement, not the slides'.** `pointao bench tune`
//! ([`crate::bench::tune`]) scores every setting of a grid against the exact
//! AO of the analytic scenes (stairs, trench and tower from five views each;
//! the box held out), on the G-buffer the renderer splats and on the exact
//! one, and ranks by the mean of the two. Two of the slides' choices lose
//! there and are not the default: measuring Δd from the pixel's own depth
//! (slopes occlude themselves: mean r 0.45 on the tuning views with the
//! exact G-buffer, against 0.80 with the tangent plane) and the light term
//! 1 − ⟨ω, n⟩ (it weighs grazing directions most, which the truth's cosine
//! weighs least; uniform ranks above it). The defaults are the plane
//! reference, the uniform light term, radius 0.045, r0 = 1, δ0 = 0.001, a
//! 30° angle bias and strength 1.7 (the splatted fit's mean slope, so
//! 1 − strength × AO reads as the truth's visibility); on the splatted box
//! they reach r 0.91. The slides' form is one set of flags away:
//! `--ao-plane-reference off --ao-light slides`.
//!
//! Where this differs from OpenWalnut's public implementation (which also
//! differs from the slides): it uses j·r0 + j(j−1)/2 with r0 = 1.5, δ(l) over
//! S_r − 1 and a light term 1.5 − …; here the radius is the slides'
//! (j² + j·r0 with j counted from 1, δ over S_r) because it is what the paper
//! publishes and it has no division by S_r − 1.

use super::pattern::Sample;

/// The plane reference's cap on z(sample) / z(P): far enough behind that the
/// sample's side of the tangent plane is that of the uncapped ratio, near
/// enough that (Q − P) / z(P) and its square stay finite in f32 at any
/// depth and field of view (`shaders/shade_pointao.wgsl` has the same).
pub const MAX_DEPTH_RATIO: f32 = 1.0e6;

/// h(x) = 3x² − 2x³.
pub fn smooth(x: f32) -> f32 {
    x * x * (3.0 - 2.0 * x)
}

/// δ(l) for hemisphere l of s_r, clamped to ≥ δ0 + 1e-4.
pub fn delta(l: u32, s_r: u32, delta0: f32) -> f32 {
    let t = 1.0 - l as f32 / s_r as f32;
    (t * t).max(delta0 + 1e-4)
}

/// δ0, clamped to [0, 0.9].
pub fn clamp_delta0(delta0: f32) -> f32 {
    if delta0.is_finite() {
        delta0.clamp(0.0, 0.9)
    } else {
        0.0
    }
}

/// g_depth of a relative depth difference `dd` ∈ (0, 1]; `plane`: the
/// weight rises from 0 at dd = 0 to 1 at δ0 instead of being 1 below δ0.
pub fn depth_weight(dd: f32, delta0: f32, delta_l: f32, plane: bool) -> f32 {
    if dd > delta_l {
        0.0
    } else if dd < delta0 {
        if plane {
            smooth(dd / delta0)
        } else {
            1.0
        }
    } else {
        1.0 - smooth((dd - delta0) / (delta_l - delta0))
    }
}

/// The solid test's depth bias (relative depth): a sample counts as hidden
/// only this far behind the seen surface, as SSAO's default bias, so that
/// the rounding of its pixel does not hide samples above a grazing floor.
pub const SOLID_BIAS: f32 = 0.03;

/// A hidden sample counts fully while the surface hiding it lies within this
/// fraction of the ring's radius of the pixel, fading (h) to 0 far beyond:
/// a nearer object far in front hides samples but does not occlude.
pub const SOLID_REACH: f32 = 0.5;

/// The solid test's weight of a sample: `hidden` = (z(S) − z(Q)) / z(P),
/// how far the sample's 3D point S lies behind the surface Q seen at its
/// pixel; `radius` the ring's world radius and `dist` = |Q − P|, both over
/// z(P). A soft step of SSAO's width past [`SOLID_BIAS`], times h of
/// [`SOLID_REACH`] × radius / dist (1 up to it).
pub fn solid_weight(hidden: f32, radius: f32, dist: f32) -> f32 {
    if hidden.is_nan() || hidden <= SOLID_BIAS {
        return 0.0;
    }
    let step = ((hidden - SOLID_BIAS) / super::cpu::SSAO_SOFTNESS).min(1.0);
    step * smooth((SOLID_REACH * radius / dist.max(1e-6)).min(1.0))
}

/// tan of an angle bias in degrees, kept finite in [0, tan 80°].
pub fn slope_bias(degrees: f32) -> f32 {
    if degrees.is_finite() {
        degrees.clamp(0.0, 80.0).to_radians().tan()
    } else {
        0.0
    }
}

/// The linear depth at (x, y), 0 for background and for anything not a
/// positive finite float; `None` off the target.
pub fn depth_at(depth: &[f32], width: u32, height: u32, x: i64, y: i64) -> Option<f32> {
    if x < 0 || y < 0 || x >= i64::from(width) || y >= i64::from(height) {
        return None;
    }
    let d = depth[y as usize * width as usize + x as usize];
    Some(if d > 0.0 && d <= 3.0e38 { d } else { 0.0 })
}

/// The PointAO term (mean over hemispheres, 0 … 1) of pixel (x, y): the CPU
/// twin of `shaders/shade_pointao.wgsl`. `table` is [`super::cpu::pointao_table`]'s.
/// The constants of [`occlusion_at`] (as the shader's uniform holds them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Consts {
    pub width: u32,
    pub height: u32,
    pub s_r: u32,
    pub s_h: u32,
    pub delta0: f32,
    pub plane: bool,
    pub light: super::LightTerm,
    /// tan of [`super::AoParams::angle_bias`] (plane reference only).
    pub slope_bias: f32,
    pub tan_half_fov: f32,
    pub aspect: f32,
    /// Hemispheres left out (bit j for j; `cpu::pointao_skipped_rings`).
    pub skip_rings: u32,
    /// Leave out hemispheres no sample of which can land on the target.
    pub skip_far: bool,
    /// [`super::AoParams::solid`]: samples hidden behind the seen surface occlude too.
    pub solid: bool,
}

/// The view-space ray through the centre of pixel (x, y), at view distance 1.
pub fn ray(x: i64, y: i64, c: &Consts) -> [f32; 3] {
    let t = c.tan_half_fov;
    let ndc_x = (x as f32 + 0.5) * 2.0 / c.width as f32 - 1.0;
    let ndc_y = 1.0 - (y as f32 + 0.5) * 2.0 / c.height as f32;
    [ndc_x * t * c.aspect, ndc_y * t, -1.0]
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub fn occlusion_at(depth: &[f32], normals: &[[f32; 3]], x: u32, y: u32, c: &Consts, table: &[Sample]) -> f32 {
    let Consts { width, height, s_r, s_h, delta0, plane, light, slope_bias, .. } = *c;
    // Relative lateral distance (world distance / z) of one pixel on screen.
    let pixel = 2.0 * c.tan_half_fov / height as f32;
    let Some(zp) = depth_at(depth, width, height, i64::from(x), i64::from(y)) else { return 0.0 };
    if zp <= 0.0 {
        return 0.0;
    }
    let n = normals[(y * width + x) as usize];
    let has_normal = dot(n, n) > 0.0;
    let rp = ray(i64::from(x), i64::from(y), c);
    let rotation = super::pattern::rotation_of(x, y);
    let mut total = 0.0f32;
    for j in 0..s_r {
        let ring = (rotation * s_r as usize + j as usize) * s_h as usize;
        if c.skip_rings & (1 << j) != 0
            || (c.skip_far && super::pattern::ring_off_target(x, y, width, height, table[ring].reach))
        {
            continue;
        }
        let delta_l = delta(j, s_r, delta0);
        let mut sum = 0.0f32;
        let mut count = 0u32;
        for i in 0..s_h {
            let s = table[(rotation * s_r as usize + j as usize) * s_h as usize + i as usize];
            let dotn = s.dir[0] * n[0] + s.dir[1] * n[1] + s.dir[2] * n[2];
            let sign = if dotn < 0.0 { -1.0 } else { 1.0 };
            let qx = i64::from(x) + (sign * s.offset[0]) as i64;
            let qy = i64::from(y) + (sign * s.offset[1]) as i64;
            let Some(zq) = depth_at(depth, width, height, qx, qy) else { continue };
            count += 1;
            if zq <= 0.0 {
                continue;
            }
            // (Q − P) / z(P), the ratio capped so that no depth overflows.
            let rq = ray(qx, qy, c);
            let t = (zq / zp).min(MAX_DEPTH_RATIO);
            let d = [t * rq[0] - rp[0], t * rq[1] - rp[1], t * rq[2] - rp[2]];
            let mut dd = (zp - zq) / zp;
            if plane {
                if has_normal {
                    let height = dot(n, d);
                    let along = [d[0] - height * n[0], d[1] - height * n[1], d[2] - height * n[2]];
                    dd = height - slope_bias * dot(along, along).sqrt();
                } else {
                    dd -= slope_bias * pixel * (s.offset[0] * s.offset[0] + s.offset[1] * s.offset[1]).sqrt();
                }
            }
            let dd = dd.clamp(-1.0, 1.0);
            let mut weight = if dd > 0.0 { depth_weight(dd, delta0, delta_l, plane) } else { 0.0 };
            if c.solid && has_normal {
                // S = P + r ω at the ring's world radius r = k z(P): z(S) / z(P) = 1 − k ω.z (ω flipped).
                let k = s.radius * pixel;
                let hidden = 1.0 - k * sign * s.dir[2] - zq / zp;
                weight = weight.max(solid_weight(hidden, k, dot(d, d).sqrt()));
            }
            if weight <= 0.0 {
                continue;
            }
            let g_light = if has_normal { light.weight(dotn.abs()) } else { 1.0 };
            sum += weight * g_light;
        }
        total += sum / count.max(1) as f32;
    }
    total / s_r as f32
}
