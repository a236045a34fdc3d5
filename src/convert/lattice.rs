//! The dataset's lattice: per axis, one scale and offset that holds every tile's points exactly.
//!
//! A tile's points lie on `raw × sᵢ + oᵢ`. A common lattice `(s, o)` holds
//! them all exactly when, for every tile, `sᵢ / s` and `(oᵢ − o) / s` are whole
//! numbers: a point's lattice coordinate is then `raw × kᵢ + dᵢ`, integer
//! arithmetic, and no point moves. The coarsest such step is the "greatest
//! common divisor" of the scales and offset differences (0.01 and 0.003 give
//! 0.001; offsets half a step apart give half the step). Every common step
//! divides the finest scale, so it is searched as `s_min / k` for k = 1, 2, …,
//! down to the finest step the extent and f64 allow. Axes are independent
//! (`ripple.las` has 1e-8, 1e-8 and 1.77e-9).
//!
//! Where no common lattice exists, `--rescale S` puts every point on the
//! nearest point of scale S instead ([`AxisMap::Rescale`]), and the converter
//! reports how far points moved.

use std::path::PathBuf;

/// Relative tolerance for "a scale is a whole multiple of the step": decimal
/// scales such as 0.003 and 3 × 0.001 differ by ~1e-16 in f64, and the error
/// is multiplied by the raw coordinate (up to 2^31), so it must be tight.
const SCALE_TOLERANCE: f64 = 1e-12;
/// Relative tolerance (to the step) for "an offset difference is a whole number of steps".
const OFFSET_TOLERANCE: f64 = 1e-9;
/// Largest divisor of the finest scale tried.
const MAX_DIVISOR: u64 = 100_000;
/// A step must be this many times the f64 rounding at the tiles' offsets to be resolvable.
const RESOLVABLE: f64 = 1000.0;

/// One tile's transform on one axis.
#[derive(Debug, Clone, PartialEq)]
pub struct AxisTile {
    pub path: PathBuf,
    pub scale: f64,
    pub offset: f64,
}

/// How one tile's raw coordinates map onto the dataset's lattice on one axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AxisMap {
    /// `units = raw × factor + shift`: exact.
    Exact { factor: i64, shift: i64 },
    /// `units = round((raw × scale + delta) / step)`: moves points by up to step / 2.
    Rescale { scale: f64, delta: f64, step: f64 },
}

impl AxisMap {
    /// The map of a tile `(scale, offset)` onto the lattice `(step, origin)`.
    pub fn new(scale: f64, offset: f64, step: f64, origin: f64) -> AxisMap {
        match (whole_steps(scale, step, scale * SCALE_TOLERANCE), offset_steps(offset, origin, step)) {
            (Some(factor), Some(shift)) => AxisMap::Exact { factor, shift },
            _ => AxisMap::Rescale { scale, delta: offset - origin, step },
        }
    }

    #[inline]
    pub fn units(self, raw: i32) -> i64 {
        match self {
            AxisMap::Exact { factor, shift } => i64::from(raw) * factor + shift,
            AxisMap::Rescale { scale, delta, step } => ((f64::from(raw) * scale + delta) / step).round() as i64,
        }
    }

    /// How far (world units) a point at `raw` moves when stored at `units`.
    #[inline]
    pub fn moved(self, raw: i32, units: i64) -> f64 {
        match self {
            AxisMap::Exact { .. } => 0.0,
            AxisMap::Rescale { scale, delta, step } => (f64::from(raw) * scale + delta - units as f64 * step).abs(),
        }
    }
}

/// `x / step` when it is a whole number within `tol` (world units).
fn whole_steps(x: f64, step: f64, tol: f64) -> Option<i64> {
    let q = (x / step).round();
    ((x - q * step).abs() <= tol && q.abs() < 9e15).then_some(q as i64)
}

/// `(offset − origin) / step` when it is a whole number, up to the f64 rounding of both offsets.
fn offset_steps(offset: f64, origin: f64, step: f64) -> Option<i64> {
    if offset == origin {
        return Some(0);
    }
    let tol = step * OFFSET_TOLERANCE + 8.0 * f64::EPSILON * (offset.abs() + origin.abs());
    whole_steps(offset - origin, step, tol)
}

/// The coarsest lattice `(step, origin)` holding every tile exactly; a step
/// finer than every tile's is no finer than `min_step` (the extent must fit
/// the dataset's u32 span) nor than f64 resolves at the tiles' offsets.
/// `None` when there is none.
pub fn common(tiles: &[AxisTile], min_step: f64) -> Option<(f64, f64)> {
    let first = tiles.first()?;
    let origin = first.offset;
    let finest = tiles.iter().map(|t| t.scale).fold(f64::INFINITY, f64::min);
    let mut distinct: Vec<(f64, f64)> = Vec::new();
    for t in tiles {
        if !distinct.contains(&(t.scale, t.offset)) {
            distinct.push((t.scale, t.offset));
        }
    }
    let magnitude = distinct.iter().map(|&(_, o)| o.abs()).fold(origin.abs(), f64::max);
    let floor = min_step.max(RESOLVABLE * 8.0 * f64::EPSILON * magnitude);
    let holds =
        |step: f64| distinct.iter().all(|&(s, o)| matches!(AxisMap::new(s, o, step, origin), AxisMap::Exact { .. }));
    for k in 1..=MAX_DIVISOR {
        let exact = finest / k as f64;
        // The finest tile's own step is always tried: if the extent does not
        // fit it, that is an extent error, not a lattice one.
        if k > 1 && exact < floor {
            return None;
        }
        // A decimal step (0.001, not 0.0009999999999999998) when that one holds too.
        let step = if k == 1 { exact } else { decimal(exact) };
        if holds(step) {
            return Some((step, origin));
        }
        if step != exact && holds(exact) {
            return Some((exact, origin));
        }
    }
    None
}

/// `x` rounded to 12 significant digits.
fn decimal(x: f64) -> f64 {
    format!("{x:.11e}").parse().unwrap_or(x)
}

/// Lattices named in a message before "and N more".
const DESCRIBED: usize = 4;

/// One line listing the distinct (scale, offset) of the tiles, each with a file that has it.
pub fn describe(axis: char, tiles: &[AxisTile]) -> String {
    let mut groups: Vec<(&AxisTile, usize)> = Vec::new();
    for t in tiles {
        match groups.iter_mut().find(|(g, _)| g.scale == t.scale && g.offset == t.offset) {
            Some((_, n)) => *n += 1,
            None => groups.push((t, 1)),
        }
    }
    let mut line = groups
        .iter()
        .take(DESCRIBED)
        .map(|(t, n)| {
            let more = if *n > 1 { format!(" and {} more", n - 1) } else { String::new() };
            format!("{}{more}: {axis} scale {} offset {}", t.path.display(), t.scale, t.offset)
        })
        .collect::<Vec<_>>()
        .join("; ");
    if groups.len() > DESCRIBED {
        line += &format!("; and {} more lattices", groups.len() - DESCRIBED);
    }
    line
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiles(v: &[(f64, f64)]) -> Vec<AxisTile> {
        v.iter().map(|&(scale, offset)| AxisTile { path: PathBuf::from("t.las"), scale, offset }).collect()
    }

    #[test]
    fn decimal_scales_share_their_gcd() {
        assert_eq!(common(&tiles(&[(0.01, 0.0), (0.003, 0.0)]), 0.0), Some((0.001, 0.0)));
        let (step, _) = common(&tiles(&[(0.01, 550_000.0), (0.01, 550_000.005)]), 0.0).unwrap();
        assert_eq!(step, 0.005);
        assert_eq!(common(&tiles(&[(1e-8, 3.0), (1e-8, 3.0)]), 0.0), Some((1e-8, 3.0)));
    }

    #[test]
    fn the_maps_are_exact_integers() {
        let m = AxisMap::new(0.003, 12.0, 0.001, 0.0);
        assert_eq!(m, AxisMap::Exact { factor: 3, shift: 12_000 });
        assert_eq!(m.units(-7), -21 + 12_000);
        assert_eq!(AxisMap::new(0.01, 4_180_000.005, 0.005, 4_180_000.0), AxisMap::Exact { factor: 2, shift: 1 });
    }

    #[test]
    fn no_lattice_when_it_would_be_finer_than_allowed() {
        // An offset difference of 0.0012345 m on a 0.01 m lattice needs 1e-7 m steps.
        assert_eq!(common(&tiles(&[(0.01, 0.0), (0.01, 0.0012345)]), 1e-6), None);
        assert!(common(&tiles(&[(0.01, 0.0), (0.01, 0.0012345)]), 0.0).is_some());
        // Offsets irrational to each other (f64 noise) have no lattice f64 resolves.
        assert_eq!(common(&tiles(&[(0.01, 0.0), (0.01, std::f64::consts::PI)]), 0.0), None);
    }

    #[test]
    fn rescale_rounds_and_measures() {
        let m = AxisMap::new(0.003, 0.0, 0.01, 0.0);
        let u = m.units(7);
        assert_eq!(u, 2);
        assert!((m.moved(7, u) - 0.001).abs() < 1e-12);
    }
}
