//! The fixed sample patterns every pass and its CPU reference share.
//!
//! A table is a list of [`Sample`]s uploaded as a storage buffer
//! (`array<vec4<f32>>`, two vec4 per sample) and indexed in the shaders as
//! `((rotation × rings + ring) × samples + i)`, `rotation` being the pixel's
//! place in its 4×4 block (`(x & 3) + 4 × (y & 3)`).
//!
//! Directions are the spherical Fibonacci set of `samples` points on the unit
//! sphere (z_i = 1 − (2i + 1)/n, azimuth i × golden angle), rotated about the
//! view axis by 2π (bayer(rotation) + 0.5)/16 plus ring × golden angle, so the
//! 16 pixels of a block and the rings of one pixel see different directions.
//! Passes flip a direction into the hemisphere of the pixel's normal by its
//! sign, which negates the integer offset too, so the flip never needs a
//! rounding of its own. Offsets are rounded here, once, on the CPU: GPU and
//! CPU read exactly the same pixels.
//!
//! **Interleaving** (N = 2 or 4, [`super::AoCost::interleave`]): the N×N
//! tile of pixels shares one Fibonacci set of N² × `samples` directions per
//! ring, and the pixel in slot k = (x mod N) + N (y mod N) of its tile takes
//! directions k, k + N², k + 2N², …: `samples` each, the tile all of them,
//! every pixel a subset spread over the whole sphere (the set's z strata and
//! golden-angle azimuths taken with a stride). N divides 4, so the slot is a
//! function of the rotation index and the split is part of the table: the
//! passes read it as at N = 1, each pixel's directions still rotated by its
//! own angle. N = 1 is the table as it was.

/// One sample: the pixel offset for the unflipped direction, its length
/// factor (SSAO's kernel scale; 1 elsewhere) and the unit direction (view space).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Pixel offset (x right, y down), integers stored as f32.
    pub offset: [f32; 2],
    pub length: f32,
    /// View space, +z towards the eye.
    pub dir: [f32; 3],
    /// The reach of this sample's ring at its rotation: the smallest
    /// max(|offset.x|, |offset.y|) of the ring's samples (the same for each),
    /// for [`ring_off_target`].
    pub reach: f32,
    /// The ring's pixel radius (before the length factor): how far the
    /// sample's 3D point lies from the pixel's, for PointAO's solid test.
    pub radius: f32,
}

/// Rotations of the interleaved pattern (a 4×4 block).
pub const ROTATIONS: usize = 16;

const BAYER4: [u32; 16] = [0, 8, 2, 10, 12, 4, 14, 6, 3, 11, 1, 9, 15, 7, 13, 5];
const GOLDEN_ANGLE: f64 = 2.399_963_229_728_653;

/// The rotation index of pixel (x, y).
pub fn rotation_of(x: u32, y: u32) -> usize {
    ((x & 3) + 4 * (y & 3)) as usize
}

/// The i-th of n spherical Fibonacci directions (f64, unrotated).
fn fibonacci(i: usize, n: usize) -> [f64; 3] {
    let z = 1.0 - (2.0 * i as f64 + 1.0) / n as f64;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = i as f64 * GOLDEN_ANGLE;
    [r * phi.cos(), r * phi.sin(), z]
}

/// Keeps a pixel radius finite, at least 1 px and at most 4 × the larger side.
pub fn clamp_radius_px(r: f32, width: u32, height: u32) -> f32 {
    let max = 4.0 * width.max(height) as f32;
    if r.is_finite() {
        r.clamp(1.0, max)
    } else if r > 0.0 {
        max
    } else {
        1.0
    }
}

/// The slot of rotation index `rotation` in its N×N tile (N = 1, 2 or 4).
pub fn interleave_slot(rotation: usize, n: u32) -> usize {
    let n = n.max(1) as usize;
    (rotation % 4) % n + n * ((rotation / 4) % n)
}

/// A table of `rings` rings of `samples` directions a pixel for every
/// rotation, the directions split between the pixels of an `interleave` ×
/// `interleave` tile (1, 2 or 4; see the module's doc); ring `j` has pixel
/// radius `radius_px(j)` and the tile's direction `i` length `length(i)`.
pub fn table(
    rings: usize,
    samples: usize,
    interleave: u32,
    radius_px: impl Fn(usize) -> f32,
    length: impl Fn(usize) -> f32,
) -> Vec<Sample> {
    let stride = (interleave.max(1) * interleave.max(1)) as usize;
    let set = samples * stride;
    let mut out = Vec::with_capacity(ROTATIONS * rings * samples);
    for (rotation, bayer) in BAYER4.into_iter().enumerate() {
        let slot = interleave_slot(rotation, interleave);
        for ring in 0..rings {
            let r = f64::from(radius_px(ring));
            let theta = std::f64::consts::TAU * (f64::from(bayer) + 0.5) / 16.0 + ring as f64 * GOLDEN_ANGLE;
            let (s, c) = theta.sin_cos();
            let start = out.len();
            for m in 0..samples {
                let i = slot + stride * m;
                let [x, y, z] = fibonacci(i, set);
                let (x, y) = (x * c - y * s, x * s + y * c);
                let len = f64::from(length(i));
                out.push(Sample {
                    offset: [(r * len * x).round() as f32, (-r * len * y).round() as f32],
                    length: len as f32,
                    dir: [x as f32, y as f32, z as f32],
                    reach: 0.0,
                    radius: r as f32,
                });
            }
            let ring_samples = &mut out[start..];
            let reach =
                ring_samples.iter().map(|s| s.offset[0].abs().max(s.offset[1].abs())).fold(f32::INFINITY, f32::min);
            for s in ring_samples {
                s.reach = reach;
            }
        }
    }
    out
}

/// Whether no sample of a ring of this `reach` can land on the target from
/// pixel (x, y), whichever way each is flipped: a sample at offset ±o is off
/// in x whenever |o.x| > max(x, width − 1 − x), and every sample has
/// |o.x| or |o.y| ≥ reach. Conservative (it may say no where all fall off),
/// never wrong, so skipping such a ring changes no term. The shaders'
/// `ring_off_target` (shaders/shade_depth.wgsl) is the twin.
pub fn ring_off_target(x: u32, y: u32, width: u32, height: u32, reach: f32) -> bool {
    let ex = x.max(width.saturating_sub(1).saturating_sub(x));
    let ey = y.max(height.saturating_sub(1).saturating_sub(y));
    reach > ex.max(ey) as f32
}

/// SSAO's kernel lengths: 0.1 … 1, denser near the centre, decorrelated from
/// the direction order by the plastic-number sequence.
pub fn ssao_length(i: usize) -> f32 {
    let u = (i as f64 * 0.754_877_666_246_692_8 + 0.5).fract();
    (0.1 + 0.9 * u * u) as f32
}

/// The EDL neighbours: 8 directions at `radius` px, rounded (Potree's 8 neighbours).
pub fn edl_offsets(radius: f32) -> [[f32; 2]; 8] {
    let r = if radius.is_finite() { f64::from(radius.clamp(0.0, 4096.0)) } else { 1.0 };
    std::array::from_fn(|i| {
        let a = std::f64::consts::TAU * i as f64 / 8.0;
        [(r * a.cos()).round() as f32, (-r * a.sin()).round() as f32]
    })
}

/// The table as the shaders read it: two vec4 a sample, (offset, length, reach), (dir, radius).
pub fn to_gpu(table: &[Sample]) -> Vec<[f32; 4]> {
    table
        .iter()
        .flat_map(|s| [[s.offset[0], s.offset[1], s.length, s.reach], [s.dir[0], s.dir[1], s.dir[2], s.radius]])
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_are_unit_directions_with_integer_offsets_and_deterministic() {
        let a = table(3, 17, 1, |j| 2.0 + 5.0 * j as f32, |_| 1.0);
        assert_eq!(a.len(), ROTATIONS * 3 * 17);
        assert_eq!(a, table(3, 17, 1, |j| 2.0 + 5.0 * j as f32, |_| 1.0));
        for s in &a {
            let len = (s.dir[0] * s.dir[0] + s.dir[1] * s.dir[1] + s.dir[2] * s.dir[2]).sqrt();
            assert!((len - 1.0).abs() < 1e-5);
            assert!(s.offset.iter().all(|o| o.fract() == 0.0 && o.abs() <= 12.0));
        }
        assert_eq!(rotation_of(5, 6), 1 + 4 * 2);
        assert_eq!(clamp_radius_px(f32::NAN, 10, 10), 1.0);
        assert_eq!(clamp_radius_px(f32::INFINITY, 10, 10), 40.0);
    }

    #[test]
    fn an_interleaved_tile_takes_the_whole_set_once_and_n1_is_the_plain_table() {
        // The slots of one tile's pixels are all different, and together
        // they take every direction of the tile's set exactly once.
        for n in [1u32, 2, 4] {
            let t = table(2, 3, n, |j| 4.0 + 9.0 * j as f32, |_| 1.0);
            assert_eq!(t.len(), ROTATIONS * 2 * 3);
            let set = 3 * (n * n) as usize;
            let tile: Vec<usize> = (0..n).flat_map(|y| (0..n).map(move |x| rotation_of(x, y))).collect();
            let mut z: Vec<i64> = tile
                .iter()
                .flat_map(|&r| (0..3).map(move |m| (r * 2) * 3 + m))
                .map(|k| (f64::from(t[k].dir[2]) * 1e6).round() as i64)
                .collect();
            z.sort_unstable();
            let mut want: Vec<i64> =
                (0..set).map(|i| ((1.0 - (2.0 * i as f64 + 1.0) / set as f64) * 1e6).round() as i64).collect();
            want.sort_unstable();
            assert_eq!(z, want, "N = {n}: the tile's ring 0 is the Fibonacci set of {set}");
        }
        let reach = table(1, 8, 1, |_| 30.0, |_| 1.0);
        for ring in reach.chunks(8) {
            let min = ring.iter().map(|s| s.offset[0].abs().max(s.offset[1].abs())).fold(f32::INFINITY, f32::min);
            assert!(ring.iter().all(|s| s.reach == min));
        }
        assert!(ring_off_target(5, 5, 10, 10, 6.0) && !ring_off_target(5, 5, 10, 10, 5.0));
    }
}
