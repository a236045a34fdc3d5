//! How well a method's AO term follows a truth, on the pixels both cover.
//!
//! No screen-space term is calibrated to physical AO (its strength, radius
//! and ramps scale and shift it), so both numbers ignore scale and offset:
//! Pearson's r, and the RMSE left after the least-squares fit a·term + b to
//! the truth. A constant term has no correlation: r is `None` (undefined),
//! and its fitted RMSE is the truth's standard deviation, what "no AO at all"
//! scores. Everything is computed in f64 with centred two-pass sums.

use super::analytic_truth::{AnalyticTruth, Region};
use super::{FrameConsts, ShadeParams};

/// A variance at or below this share of the mean square is a constant image.
const CONSTANT: f64 = 1e-12;

/// Means and centred second moments of (x, y) over the masked pixels.
struct Moments {
    n: usize,
    mean_x: f64,
    mean_y: f64,
    var_x: f64,
    var_y: f64,
    cov: f64,
}

fn moments(x: &[f32], y: &[f32], mask: &[bool]) -> Moments {
    let pairs = || x.iter().zip(y).zip(mask).filter(|(_, &m)| m).map(|((&a, &b), _)| (f64::from(a), f64::from(b)));
    let (n, sx, sy) = pairs().fold((0usize, 0.0, 0.0), |(n, sx, sy), (a, b)| (n + 1, sx + a, sy + b));
    let count = n.max(1) as f64;
    let (mean_x, mean_y) = (sx / count, sy / count);
    let (vx, vy, c) = pairs().fold((0.0, 0.0, 0.0), |(vx, vy, c), (a, b)| {
        let (da, db) = (a - mean_x, b - mean_y);
        (vx + da * da, vy + db * db, c + da * db)
    });
    Moments { n, mean_x, mean_y, var_x: vx / count, var_y: vy / count, cov: c / count }
}

fn is_constant(var: f64, mean: f64) -> bool {
    var <= CONSTANT * (mean * mean).max(f64::MIN_POSITIVE)
}

/// Pearson's r of `x` and `y` over the masked pixels; `None` with fewer than
/// two pixels or when either image is constant there (r is undefined).
pub fn pearson(x: &[f32], y: &[f32], mask: &[bool]) -> Option<f64> {
    let m = moments(x, y, mask);
    if m.n < 2 || is_constant(m.var_x, m.mean_x) || is_constant(m.var_y, m.mean_y) {
        return None;
    }
    Some((m.cov / (m.var_x * m.var_y).sqrt()).clamp(-1.0, 1.0))
}

/// The least-squares (a, b) with a·x + b ≈ y over the masked pixels (a = 0,
/// b = the mean of y when x is constant there); `None` with no pixels.
pub fn fit(x: &[f32], y: &[f32], mask: &[bool]) -> Option<(f64, f64)> {
    let m = moments(x, y, mask);
    if m.n == 0 {
        return None;
    }
    let a = if is_constant(m.var_x, m.mean_x) { 0.0 } else { m.cov / m.var_x };
    Some((a, m.mean_y - a * m.mean_x))
}

/// The RMSE of a·x + b against y after [`fit`]; `None` with no pixels.
pub fn fitted_rmse(x: &[f32], y: &[f32], mask: &[bool]) -> Option<f64> {
    let (a, b) = fit(x, y, mask)?;
    let (sum, n) = x.iter().zip(y).zip(mask).filter(|(_, &m)| m).fold((0.0, 0usize), |(s, n), ((&u, &v), _)| {
        let e = a * f64::from(u) + b - f64::from(v);
        (s + e * e, n + 1)
    });
    Some((sum / n as f64).sqrt())
}

/// A method's score on one region.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RegionScore {
    pub region: Region,
    /// Pearson's r with the truth within the region; `None` where either is constant there.
    pub r: Option<f64>,
    /// RMSE within the region of the scene-wide fit a·term + b against the
    /// truth; `None` with no pixels.
    pub rmse_fit: Option<f64>,
    /// Pixels compared: in the region, covered by the truth and by the method.
    pub pixels: usize,
    /// The truth's noise floor on those pixels (see [`super::analytic_truth::noise_floor`]).
    pub noise_floor: f64,
}

/// A method's term against the analytic truth.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TruthComparison {
    /// The least-squares (a, b) of a·term + b ≈ truth over every pixel both
    /// cover; `None` when they share none.
    pub fit: Option<(f64, f64)>,
    pub regions: Vec<RegionScore>,
}

/// Scores a method's AO term (`term`, one f32 a pixel, with its view depth
/// `term_depth`, 0 where it has no surface) against the analytic truth, on
/// the pixels both images cover, per region (`regions`, from
/// [`super::analytic_truth::regions`]).
///
/// The fit a·term + b is made once over all those pixels, the term's one
/// calibration for the scene, and each region's RMSE is that fitted term's
/// error there: a fit per region would make any term exact where the truth
/// is constant (open ground), hiding a term that greys it.
pub fn compare_with_truth(
    term: &[f32],
    term_depth: &[f32],
    truth: &AnalyticTruth,
    regions: &[(Region, Vec<bool>)],
) -> TruthComparison {
    let t = &truth.image;
    let covered: Vec<bool> = (0..t.ao.len())
        .map(|i| {
            t.depth[i] > 0.0
                && term_depth.get(i).is_some_and(|&d| d > 0.0)
                && term.get(i).is_some_and(|v| v.is_finite())
        })
        .collect();
    let fit = fit(term, &t.ao, &covered);
    let regions = regions
        .iter()
        .map(|(region, mask)| {
            let both: Vec<bool> =
                covered.iter().enumerate().map(|(i, &c)| c && mask.get(i).copied().unwrap_or(false)).collect();
            let (sum, n) = fit.map_or((0.0, 0usize), |(a, b)| {
                term.iter().zip(&t.ao).zip(&both).filter(|(_, &m)| m).fold((0.0, 0), |(s, n), ((&u, &v), _)| {
                    let e = a * f64::from(u) + b - f64::from(v);
                    (s + e * e, n + 1)
                })
            });
            RegionScore {
                region: *region,
                r: pearson(term, &t.ao, &both),
                rmse_fit: (n > 0).then(|| (sum / n as f64).sqrt()),
                pixels: n,
                noise_floor: super::analytic_truth::noise_floor(&t.ao, &both, truth.rays),
            }
        })
        .collect();
    TruthComparison { fit, regions }
}

/// Each setting's CPU reference ([`super::cpu::term`]) on the truth's exact
/// G-buffer (its depth and exact normals, derived once for all settings),
/// scored against it: the methods' own error, without the splatting's. Each
/// setting's field of view is replaced by the camera's. One comparison per
/// setting, in order.
pub fn score_on_exact_gbuffer(
    truth: &AnalyticTruth,
    camera: &crate::camera::Camera,
    regions: &[(Region, Vec<bool>)],
    settings: &[ShadeParams],
) -> Vec<TruthComparison> {
    let t = &truth.image;
    let normals = truth.view_normals(camera);
    let frame = FrameConsts::new(t.width, t.height, camera.fov_y as f32);
    settings
        .iter()
        .map(|params| {
            let term = super::cpu::term(&t.depth, &normals, &frame, &ShadeParams { fov_y: frame.fov_y, ..*params });
            compare_with_truth(&term, &t.depth, truth, regions)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn r_is_one_for_an_affine_copy_and_undefined_for_a_constant() {
        let y: Vec<f32> = (0..100).map(|i| (i as f32 * 0.3).sin()).collect();
        let x: Vec<f32> = y.iter().map(|v| 0.5 - 2.0 * v).collect();
        let mask = vec![true; 100];
        assert!((pearson(&y, &y, &mask).unwrap() - 1.0).abs() < 1e-12);
        assert!((pearson(&x, &y, &mask).unwrap() + 1.0).abs() < 1e-9);
        assert!(fitted_rmse(&x, &y, &mask).unwrap() < 1e-6);
        assert_eq!(pearson(&[0.3; 100], &y, &mask), None);
        assert_eq!(pearson(&y, &[0.0; 100], &mask), None);
        assert_eq!(fitted_rmse(&x, &y, &[false; 100]), None);
    }
}
