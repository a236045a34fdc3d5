//! What a colour mode needs besides its attribute: the ramp a scalar goes
//! through, the range it is stretched over, and the legend that explains it.
//!
//! A [`ColorSpec`] (mode, ramp, optional range) is what the loader caches
//! nodes under, so switching ramp or range in the viewer loads nodes anew in
//! the new colours and never mixes two. Ranges are compared by their bits,
//! which makes the spec `Eq + Hash`.
//!
//! The ramps are colorous's (viridis, turbo, ColorBrewer greys), except
//! [`Ramp::Classic`], the blue → green → yellow → red ramp elevation has
//! always had (the README's images use it), kept as elevation's default.
//! Each scalar's default range comes from the dataset ([`ScalarRanges`]):
//! the z bounds for elevation, the coarsest nodes' points for the rest (a
//! spatially even sample of the whole scan), or the density index's
//! percentiles ([`super::density`]).

use crate::dataset::AttributeKind;

/// How points are coloured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ColorMode {
    /// The scan's RGB (elevation where the dataset has none).
    Rgb,
    /// Return intensity, stretched by a square root over its range.
    Intensity,
    /// Height over the dataset's z range.
    Elevation,
    /// ASPRS classes in a fixed palette.
    Classification,
    /// Return number (1 = first) over 1 to the most returns a pulse has.
    ReturnNumber,
    /// Point source ID (flight line) over the dataset's range of IDs.
    SourceId,
    /// GPS time over the dataset's span.
    GpsTime,
    /// Full-resolution points per square world unit around each point (m² in a metric CRS),
    /// estimated from the hierarchy ([`super::density`]).
    Density,
}

impl ColorMode {
    /// Every mode, in the order the viewer's keys and panel offer them.
    pub const ALL: [ColorMode; 8] = [
        ColorMode::Rgb,
        ColorMode::Intensity,
        ColorMode::Elevation,
        ColorMode::Classification,
        ColorMode::ReturnNumber,
        ColorMode::SourceId,
        ColorMode::GpsTime,
        ColorMode::Density,
    ];

    /// The attribute this mode reads besides positions.
    pub fn attribute(self) -> Option<AttributeKind> {
        match self {
            ColorMode::Rgb => Some(AttributeKind::Rgb),
            ColorMode::Intensity => Some(AttributeKind::Intensity),
            ColorMode::Elevation | ColorMode::Density => None,
            ColorMode::Classification => Some(AttributeKind::Classification),
            ColorMode::ReturnNumber => Some(AttributeKind::Returns),
            ColorMode::SourceId => Some(AttributeKind::PointSourceId),
            ColorMode::GpsTime => Some(AttributeKind::GpsTime),
        }
    }

    /// Whether the mode is a scalar through a ramp (not RGB, not the class palette).
    pub fn is_scalar(self) -> bool {
        !matches!(self, ColorMode::Rgb | ColorMode::Classification)
    }

    /// The ramp a scalar mode takes when none is asked for: grey for
    /// intensity and the classic ramp for elevation (their look before
    /// ramps could be chosen), viridis (perceptually uniform) for the rest.
    pub fn default_ramp(self) -> Ramp {
        match self {
            ColorMode::Intensity => Ramp::Grey,
            ColorMode::Elevation => Ramp::Classic,
            _ => Ramp::Viridis,
        }
    }

    /// A short name, for the panel, the HUD and the legend.
    pub fn name(self) -> &'static str {
        match self {
            ColorMode::Rgb => "RGB",
            ColorMode::Intensity => "Intensity",
            ColorMode::Elevation => "Elevation",
            ColorMode::Classification => "Classification",
            ColorMode::ReturnNumber => "Return number",
            ColorMode::SourceId => "Point source ID",
            ColorMode::GpsTime => "GPS time",
            ColorMode::Density => "Density",
        }
    }

    /// The unit of the mode's values, for the legend.
    pub fn unit(self) -> &'static str {
        match self {
            ColorMode::Elevation => "m",
            ColorMode::GpsTime => "s",
            ColorMode::Density => "pts/m²",
            _ => "",
        }
    }
}

/// A colour ramp for scalar modes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Ramp {
    /// Blue → green → yellow → red: elevation's ramp since the first release.
    Classic,
    /// Perceptually uniform, readable in grey and by most colour-blind viewers.
    Viridis,
    /// Google's rainbow with smooth lightness: more hues, less uniform.
    Turbo,
    /// Black → white.
    Grey,
}

impl Ramp {
    pub const ALL: [Ramp; 4] = [Ramp::Classic, Ramp::Viridis, Ramp::Turbo, Ramp::Grey];

    pub fn name(self) -> &'static str {
        match self {
            Ramp::Classic => "classic",
            Ramp::Viridis => "viridis",
            Ramp::Turbo => "turbo",
            Ramp::Grey => "grey",
        }
    }

    /// The ramp's colour at `t` in [0, 1] (clamped; NaN is 0) as RGBA8, red in the low byte.
    pub fn rgba(self, t: f32) -> u32 {
        let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
        let [r, g, b] = match self {
            Ramp::Classic => classic(t),
            Ramp::Viridis => colorous::VIRIDIS.eval_continuous(f64::from(t)).as_array(),
            Ramp::Turbo => colorous::TURBO.eval_continuous(f64::from(t)).as_array(),
            // ColorBrewer's greys run light to dark.
            Ramp::Grey => colorous::GREYS.eval_continuous(f64::from(1.0 - t)).as_array(),
        };
        rgba(r, g, b)
    }
}

/// The classic ramp's five stops, interpolated linearly.
fn classic(t: f32) -> [u8; 3] {
    const STOPS: [[f32; 3]; 5] =
        [[0.15, 0.2, 0.65], [0.1, 0.6, 0.75], [0.35, 0.75, 0.3], [0.95, 0.85, 0.25], [0.8, 0.25, 0.15]];
    let t = t * (STOPS.len() - 1) as f32;
    let i = (t as usize).min(STOPS.len() - 2);
    let f = t - i as f32;
    std::array::from_fn(|k| ((STOPS[i][k] * (1.0 - f) + STOPS[i + 1][k] * f) * 255.0) as u8)
}

pub(crate) fn rgba(r: u8, g: u8, b: u8) -> u32 {
    u32::from(r) | u32::from(g) << 8 | u32::from(b) << 16 | 0xff << 24
}

/// A scalar's range, `lo < hi`, both finite; equal and hashed by bits.
#[derive(Debug, Clone, Copy)]
pub struct ColorRange {
    pub lo: f64,
    pub hi: f64,
}

impl ColorRange {
    /// `lo..hi`, or why not.
    pub fn new(lo: f64, hi: f64) -> Result<ColorRange, String> {
        if lo.is_finite() && hi.is_finite() && lo < hi {
            Ok(ColorRange { lo, hi })
        } else {
            Err(format!("a colour range needs two finite numbers LO < HI, got {lo},{hi}"))
        }
    }

    /// A range from measured extremes, widened where they coincide so it always spans something.
    pub fn measured(lo: f64, hi: f64) -> ColorRange {
        let (lo, hi) = if lo.is_finite() && hi.is_finite() { (lo, hi) } else { (0.0, 1.0) };
        ColorRange { lo, hi: if hi > lo { hi } else { lo + 1.0 } }
    }

    /// Where `v` falls in the range, clamped to [0, 1]; NaN is 0.
    pub fn t(&self, v: f64) -> f32 {
        let t = ((v - self.lo) / (self.hi - self.lo)) as f32;
        if t.is_nan() {
            0.0
        } else {
            t.clamp(0.0, 1.0)
        }
    }
}

impl PartialEq for ColorRange {
    fn eq(&self, o: &Self) -> bool {
        (self.lo.to_bits(), self.hi.to_bits()) == (o.lo.to_bits(), o.hi.to_bits())
    }
}

impl Eq for ColorRange {}

impl std::hash::Hash for ColorRange {
    fn hash<H: std::hash::Hasher>(&self, h: &mut H) {
        (self.lo.to_bits(), self.hi.to_bits()).hash(h)
    }
}

/// A colour mode with its ramp and range: what a node is decoded and cached for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ColorSpec {
    pub mode: ColorMode,
    /// `None`: the mode's [`ColorMode::default_ramp`].
    pub ramp: Option<Ramp>,
    /// `None`: the dataset's range for the mode ([`ScalarRanges`]).
    pub range: Option<ColorRange>,
}

impl From<ColorMode> for ColorSpec {
    fn from(mode: ColorMode) -> ColorSpec {
        ColorSpec { mode, ramp: None, range: None }
    }
}

impl ColorSpec {
    /// The ramp in effect.
    pub fn ramp(&self) -> Ramp {
        self.ramp.unwrap_or(self.mode.default_ramp())
    }
}

/// Each scalar mode's default range, measured from the dataset when it opens
/// (density's comes with its index, built when first needed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScalarRanges {
    pub elevation: ColorRange,
    /// 0 to the coarse sample's 99th percentile: a few specular returns do not turn everything dark.
    pub intensity: ColorRange,
    pub return_number: ColorRange,
    pub source_id: ColorRange,
    pub gps_time: ColorRange,
}

/// ASPRS standard classes (LAS 1.4 table 17) in the colours viewers use.
pub fn class_color(class: u8) -> u32 {
    match class {
        2 => rgba(170, 130, 80),       // ground
        3 => rgba(140, 200, 110),      // low vegetation
        4 => rgba(80, 170, 60),        // medium vegetation
        5 => rgba(30, 120, 30),        // high vegetation
        6 => rgba(220, 80, 60),        // building
        7 => rgba(255, 0, 255),        // low point (noise)
        9 => rgba(60, 120, 230),       // water
        10 => rgba(120, 120, 120),     // rail
        11 => rgba(90, 90, 90),        // road surface
        13..=16 => rgba(240, 220, 60), // wires and towers
        17 => rgba(255, 140, 0),       // bridge deck
        18 => rgba(255, 0, 128),       // high noise
        _ => rgba(200, 200, 200),      // never classified, unclassified, others
    }
}

/// The ASPRS name of a class (LAS 1.4 table 17).
pub fn class_name(class: u8) -> &'static str {
    match class {
        0 => "Never classified",
        1 => "Unclassified",
        2 => "Ground",
        3 => "Low vegetation",
        4 => "Medium vegetation",
        5 => "High vegetation",
        6 => "Building",
        7 => "Low point (noise)",
        8 => "Model key-point",
        9 => "Water",
        10 => "Rail",
        11 => "Road surface",
        12 => "Overlap",
        13 => "Wire – guard",
        14 => "Wire – conductor",
        15 => "Transmission tower",
        16 => "Wire connector",
        17 => "Bridge deck",
        18 => "High noise",
        19..=63 => "Reserved",
        _ => "User defined",
    }
}

/// What a legend shows for a colour spec in effect.
#[derive(Debug, Clone, PartialEq)]
pub enum Legend {
    /// A scalar: the ramp from `range.lo` to `range.hi`, in `unit`.
    Ramp { title: &'static str, unit: &'static str, ramp: Ramp, range: ColorRange, sqrt: bool },
    /// Classes: one row per class with its colour, name and the points of it counted (`counted` says over what).
    Classes { rows: Vec<ClassRow>, counted: &'static str },
}

/// One class in a classification legend.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClassRow {
    pub class: u8,
    pub color: u32,
    pub name: &'static str,
    pub count: u64,
}

impl Legend {
    /// Class rows from per-class counts (classes with no points are left out), in class order.
    pub fn classes(counts: &[u64; 256], counted: &'static str) -> Legend {
        let rows = (0..=255u8)
            .filter(|&c| counts[usize::from(c)] > 0)
            .map(|c| ClassRow { class: c, color: class_color(c), name: class_name(c), count: counts[usize::from(c)] })
            .collect();
        Legend::Classes { rows, counted }
    }

    /// The label of a ramp end, at a precision its range needs (none for a range of whole numbers: IDs, returns).
    pub fn label(range: &ColorRange, v: f64) -> String {
        let span = range.hi - range.lo;
        let decimals = if span >= 100.0 || (range.lo.fract() == 0.0 && range.hi.fract() == 0.0) {
            0
        } else if span >= 1.0 {
            1
        } else {
            3
        };
        let text = format!("{v:.decimals$}");
        // -0.3 at no decimals is "0", not "-0".
        if text.trim_start_matches('-').chars().all(|c| c == '0' || c == '.') {
            text.trim_start_matches('-').to_string()
        } else {
            text
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    #[test]
    fn ramps_clamp_and_never_take_nan() {
        for ramp in Ramp::ALL {
            assert_eq!(ramp.rgba(-3.0), ramp.rgba(0.0), "{ramp:?}");
            assert_eq!(ramp.rgba(7.0), ramp.rgba(1.0), "{ramp:?}");
            assert_eq!(ramp.rgba(f32::NAN), ramp.rgba(0.0), "{ramp:?}");
            assert_ne!(ramp.rgba(0.0), ramp.rgba(1.0), "{ramp:?} spans colours");
        }
        assert_eq!(Ramp::Grey.rgba(0.0), rgba(0, 0, 0));
        assert_eq!(Ramp::Grey.rgba(1.0), rgba(255, 255, 255));
        let r = ColorRange::new(10.0, 20.0).unwrap();
        assert_eq!((r.t(5.0), r.t(15.0), r.t(25.0), r.t(f64::NAN)), (0.0, 0.5, 1.0, 0.0));
        assert_eq!(r.t(f64::INFINITY), 1.0);
        assert!(ColorRange::new(2.0, 1.0).is_err() && ColorRange::new(f64::NAN, 1.0).is_err());
        assert_eq!(ColorRange::measured(3.0, 3.0).hi, 4.0);
    }

    #[test]
    fn specs_differ_by_ramp_and_range_as_cache_keys() {
        let base = ColorSpec::from(ColorMode::GpsTime);
        let turbo = ColorSpec { ramp: Some(Ramp::Turbo), ..base };
        let ranged = ColorSpec { range: Some(ColorRange::new(0.0, 1.0).unwrap()), ..base };
        let set: HashSet<ColorSpec> = [base, turbo, ranged, base].into_iter().collect();
        assert_eq!(set.len(), 3);
        assert_eq!(base.ramp(), Ramp::Viridis);
        assert_eq!(ColorSpec::from(ColorMode::Elevation).ramp(), Ramp::Classic);
    }

    #[test]
    fn labels_take_the_precision_of_their_range() {
        let ids = ColorRange::new(7326.0, 7327.0).unwrap();
        assert_eq!(Legend::label(&ids, ids.lo), "7326");
        let z = ColorRange::new(406.26, 520.51).unwrap();
        assert_eq!(Legend::label(&z, z.lo), "406");
        let d = ColorRange::new(0.043, 0.359).unwrap();
        assert_eq!(Legend::label(&d, d.hi), "0.359");
        let low = ColorRange::new(-0.3, 227.0).unwrap();
        assert_eq!(Legend::label(&low, low.lo), "0");
    }

    #[test]
    fn class_legend_lists_the_classes_counted() {
        let mut counts = [0u64; 256];
        counts[2] = 5;
        counts[6] = 1;
        let Legend::Classes { rows, .. } = Legend::classes(&counts, "in view") else { panic!() };
        assert_eq!(
            rows.iter().map(|r| (r.class, r.name, r.count)).collect::<Vec<_>>(),
            [(2, "Ground", 5), (6, "Building", 1)]
        );
    }
}
