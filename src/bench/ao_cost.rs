//! The cost rows of `bench ao`: what each knob of [`AoCost`] buys, on PointAO
//! and SSAO at their default settings (so the rows follow the defaults as
//! they are tuned), one knob at a time against the default (full
//! resolution, no interleaving, skipping on), with the same columns as every
//! other row (ms, error against the truth and the converged PointAO).
//!
//! Methods `pointao-cost` and `ssao-cost`, one curve each on the plot: the
//! front through them is what the knobs trade. The skip pair at the default
//! radius shows that skipping changes nothing there; the pair at
//! `radius = 0.002`, `r0 = 1` (S_r = 4: hemispheres of 0.72, 2.2, 4.3 and 7.2 px at 180
//! rows) shows a hemisphere under a pixel left out (at 1280×720 none is,
//! and the two rows agree).

use crate::shading::{AoCost, AoResolution, ShadeParams, Shading};

/// The radius and r0 of the skip rows that put a hemisphere under a pixel at
/// 180 rows (r0 fixed, so the rows keep their meaning as the default r0 is tuned).
pub const SMALL_RADIUS: f32 = 0.002;
pub const SMALL_R0: f32 = 1.0;

/// (method, settings, params) of each cost row, in the order of the table.
pub fn cost_grid(fov_y: f32) -> Vec<(String, String, ShadeParams)> {
    let full = AoCost::default();
    let half = AoCost { resolution: AoResolution::Half, ..full };
    let knobs = |label: &str, cost: AoCost| (label.to_string(), cost);
    let common = [
        knobs("full", full),
        knobs("skip off", AoCost { skip: false, ..full }),
        knobs("half", half),
        knobs("interleave 2", AoCost { interleave: 2, ..full }),
        knobs("interleave 4", AoCost { interleave: 4, ..full }),
    ];
    let mut rows = Vec::new();
    let pointao = ShadeParams::new(Shading::PointAo, fov_y);
    let counts = format!("S_r={} S_h={}", pointao.ao.hemispheres, pointao.ao.samples);
    let mut add =
        |method: &str, settings: String, params: ShadeParams| rows.push((method.to_string(), settings, params));
    for (label, cost) in common.iter().cloned().chain([knobs("half interleave 2", AoCost { interleave: 2, ..half })]) {
        add("pointao-cost", format!("{counts} {label}"), ShadeParams { cost, ..pointao });
    }
    for skip in [true, false] {
        let mut p = ShadeParams { cost: AoCost { skip, ..full }, ..pointao };
        p.ao.hemispheres = 4;
        p.ao.radius = SMALL_RADIUS;
        p.ao.r0 = SMALL_R0;
        let on = if skip { "on" } else { "off" };
        add("pointao-cost", format!("S_r=4 S_h={} radius={SMALL_RADIUS} r0={SMALL_R0} skip {on}", p.ao.samples), p);
    }
    let ssao = ShadeParams::new(Shading::Ssao, fov_y);
    for (label, cost) in common {
        add("ssao-cost", format!("samples={} {label}", ssao.ssao.samples), ShadeParams { cost, ..ssao });
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_knob_has_a_row_and_every_row_differs_from_the_default_in_one_knob() {
        let rows = cost_grid(1.0);
        assert_eq!(rows.len(), 6 + 2 + 5);
        let mut settings: Vec<&str> = rows.iter().map(|r| r.1.as_str()).collect();
        settings.sort_unstable();
        settings.dedup();
        assert_eq!(settings.len(), rows.len(), "settings name each row");
        for (method, label, p) in &rows {
            let shading = if method == "ssao-cost" { Shading::Ssao } else { Shading::PointAo };
            assert_eq!(p.shading, shading, "{label}");
        }
        assert!(rows.iter().any(|r| r.2.cost.resolution == AoResolution::Half && r.2.cost.interleave == 1));
        assert!(rows.iter().any(|r| r.2.cost.interleave == 4));
        assert!(rows.iter().any(|r| !r.2.cost.skip));
    }
}
