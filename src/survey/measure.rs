//! Measurements in f64 world coordinates: a point, a polyline's lengths, a
//! height difference, a polygon's area, an angle and a box's volume with the
//! count of dataset points inside it.
//!
//! Survey data sits at UTM-size offsets (5e6 m and beyond), where a product
//! of two raw coordinates (2.5e13) has lost the millimetres. Every formula
//! here first subtracts the first vertex (exact for vertices within a factor
//! two of each other, Sterbenz), works in that local frame, and adds terms
//! with Neumaier's compensated sum, so a unit square at (5e6, 5e6) measures
//! 1 to the last bit. Nothing goes through the renderer's camera-relative f32.
//!
//! Lengths are in the CRS's linear unit ([`LinearUnit::of`]: what the WKT
//! says, else metres); z is taken to be in the same unit.

use crate::dataset::{for_each_node_points_in, Crs, Dataset, DatasetError, PointFilter, Region};
use serde::{Deserialize, Serialize};

/// What a measurement measures, and how many vertices it takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// One vertex: its coordinates.
    Point,
    /// A polyline of two or more vertices: each segment's length and the total, 3D and horizontal.
    Distance,
    /// Two vertices: the second's height above the first.
    Height,
    /// A polygon ring of three or more vertices (not closed: the last joins the first).
    Area,
    /// Three vertices: the angle at the second.
    Angle,
    /// Two opposite corners of an axis-aligned box.
    Volume,
}

impl Kind {
    pub const ALL: [Kind; 6] = [Kind::Point, Kind::Distance, Kind::Height, Kind::Area, Kind::Angle, Kind::Volume];

    pub fn name(self) -> &'static str {
        match self {
            Kind::Point => "point",
            Kind::Distance => "distance",
            Kind::Height => "height",
            Kind::Area => "area",
            Kind::Angle => "angle",
            Kind::Volume => "volume",
        }
    }

    pub fn from_name(s: &str) -> Option<Kind> {
        Kind::ALL.into_iter().find(|k| k.name() == s)
    }

    /// The vertex counts it takes: (least, most).
    pub fn vertices(self) -> (usize, usize) {
        match self {
            Kind::Point => (1, 1),
            Kind::Distance => (2, usize::MAX),
            Kind::Height | Kind::Volume => (2, 2),
            Kind::Area => (3, usize::MAX),
            Kind::Angle => (3, 3),
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum MeasureError {
    #[error("a {} measurement takes {}, not {count}", kind.name(), vertex_count(*kind))]
    Vertices { kind: Kind, count: usize },
    #[error("vertex {index} of a {} measurement is not finite ({:?})", kind.name(), vertex)]
    NotFinite { kind: Kind, index: usize, vertex: [f64; 3] },
}

fn vertex_count(kind: Kind) -> String {
    match kind.vertices() {
        (a, b) if a == b => format!("{a} vertices").replace("1 vertices", "1 vertex"),
        (a, _) => format!("at least {a} vertices"),
    }
}

/// A named measurement: its kind and its vertices in world coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct Measurement {
    pub kind: Kind,
    pub name: String,
    pub vertices: Vec<[f64; 3]>,
}

/// One segment of a polyline.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Segment {
    pub length: f64,
    pub horizontal: f64,
}

/// What a measurement computes, in the CRS's unit (degrees for angles).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Values {
    Point {
        x: f64,
        y: f64,
        z: f64,
    },
    Distance {
        segments: Vec<Segment>,
        /// Sum of the 3D segment lengths.
        length: f64,
        /// Sum of the segments' lengths in xy.
        horizontal: f64,
    },
    Height {
        /// z of the second vertex minus z of the first.
        height: f64,
        horizontal: f64,
        /// The straight 3D distance.
        slope: f64,
    },
    Area {
        /// Shoelace area of the ring in xy.
        horizontal: f64,
        /// The ring's vector area's magnitude ([`area`]).
        area: f64,
        /// Closed perimeter in 3D.
        perimeter: f64,
    },
    Angle {
        degrees: f64,
    },
    Volume {
        min: [f64; 3],
        max: [f64; 3],
        volume: f64,
        /// Dataset points inside the box (and passing the filter); `None` where no dataset was given.
        #[serde(skip_serializing_if = "Option::is_none")]
        points: Option<u64>,
    },
}

/// Neumaier's compensated sum: exact to a rounding of the result for sums
/// whose terms cancel (a shoelace's), where a plain sum loses digits.
#[derive(Debug, Clone, Copy, Default)]
pub struct Sum {
    sum: f64,
    compensation: f64,
}

impl Sum {
    pub fn add(&mut self, v: f64) {
        let t = self.sum + v;
        self.compensation += if self.sum.abs() >= v.abs() { (self.sum - t) + v } else { (v - t) + self.sum };
        self.sum = t;
    }

    pub fn value(&self) -> f64 {
        self.sum + self.compensation
    }
}

fn sum(values: impl IntoIterator<Item = f64>) -> f64 {
    let mut s = Sum::default();
    values.into_iter().for_each(|v| s.add(v));
    s.value()
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn norm(v: [f64; 3]) -> f64 {
    v[0].hypot(v[1]).hypot(v[2])
}

fn cross(u: [f64; 3], v: [f64; 3]) -> [f64; 3] {
    [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
}

/// The length of each segment of a polyline, 3D and in xy.
pub fn segments(vertices: &[[f64; 3]]) -> Vec<Segment> {
    vertices
        .windows(2)
        .map(|w| {
            let d = sub(w[1], w[0]);
            Segment { length: norm(d), horizontal: d[0].hypot(d[1]) }
        })
        .collect()
}

/// A ring's (horizontal, 3D) area. Horizontal: the shoelace formula in xy.
/// 3D: the magnitude of the vector area ½ Σ pᵢ × pᵢ₊₁ (pᵢ relative to the
/// first vertex), which is a planar polygon's exact area, convex or not, and
/// for a ring that is not planar the area of its projection onto the plane
/// that makes it largest (Newell's normal, the best-fit plane's). A fan of
/// triangles would count a concave ring's folded-over triangles twice.
pub fn area(ring: &[[f64; 3]]) -> (f64, f64) {
    let Some(&origin) = ring.first() else { return (0.0, 0.0) };
    let local: Vec<[f64; 3]> = ring.iter().map(|&p| sub(p, origin)).collect();
    let mut vector = [Sum::default(); 3];
    for (i, p) in local.iter().enumerate() {
        let c = cross(*p, local[(i + 1) % local.len()]);
        (0..3).for_each(|a| vector[a].add(c[a]));
    }
    let v = vector.map(|s| 0.5 * s.value());
    (v[2].abs(), norm(v))
}

/// The angle at `b` between `a` and `c`, degrees: atan2(|u × v|, u · v), stable near 0° and 180°.
pub fn angle(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> f64 {
    let (u, v) = (sub(a, b), sub(c, b));
    let dot = sum([u[0] * v[0], u[1] * v[1], u[2] * v[2]]);
    norm(cross(u, v)).atan2(dot).to_degrees()
}

/// An axis-aligned box as a [`Region`], to count the points in a volume.
#[derive(Debug, Clone, Copy)]
struct BoxRegion {
    min: [f64; 3],
    max: [f64; 3],
}

impl Region for BoxRegion {
    fn may_meet(&self, min: [f64; 3], max: [f64; 3]) -> bool {
        (0..3).all(|a| max[a] >= self.min[a] && min[a] <= self.max[a])
    }

    fn contains(&self, p: [f64; 3]) -> bool {
        (0..3).all(|a| p[a] >= self.min[a] && p[a] <= self.max[a])
    }
}

/// The points of `ds` inside the box `min`..`max` (inclusive) that `filter` keeps.
pub fn count_in_box(ds: &Dataset, filter: &PointFilter, min: [f64; 3], max: [f64; 3]) -> Result<u64, DatasetError> {
    let region = BoxRegion { min, max };
    let mut n = 0u64;
    for_each_node_points_in(ds, filter, Some(&region), |node| {
        n += (0..node.len()).filter(|&i| region.contains(node.world(i)) && node.keeps(filter, i)).count() as u64;
        Ok::<(), DatasetError>(())
    })?;
    Ok(n)
}

impl Measurement {
    pub fn new(kind: Kind, name: impl Into<String>, vertices: Vec<[f64; 3]>) -> Result<Measurement, MeasureError> {
        let (least, most) = kind.vertices();
        if vertices.len() < least || vertices.len() > most {
            return Err(MeasureError::Vertices { kind, count: vertices.len() });
        }
        if let Some(index) = vertices.iter().position(|v| v.iter().any(|c| !c.is_finite())) {
            return Err(MeasureError::NotFinite { kind, index, vertex: vertices[index] });
        }
        Ok(Measurement { kind, name: name.into(), vertices })
    }

    /// The values, without a dataset (a volume's point count is `None`).
    pub fn values(&self) -> Values {
        let v = &self.vertices;
        match self.kind {
            Kind::Point => Values::Point { x: v[0][0], y: v[0][1], z: v[0][2] },
            Kind::Distance => {
                let segments = segments(v);
                let length = sum(segments.iter().map(|s| s.length));
                let horizontal = sum(segments.iter().map(|s| s.horizontal));
                Values::Distance { segments, length, horizontal }
            }
            Kind::Height => {
                let d = sub(v[1], v[0]);
                Values::Height { height: d[2], horizontal: d[0].hypot(d[1]), slope: norm(d) }
            }
            Kind::Area => {
                let (horizontal, area) = area(v);
                let mut ring = v.clone();
                ring.push(v[0]);
                let perimeter = sum(segments(&ring).iter().map(|s| s.length));
                Values::Area { horizontal, area, perimeter }
            }
            Kind::Angle => Values::Angle { degrees: angle(v[0], v[1], v[2]) },
            Kind::Volume => {
                let (min, max) = self.corners();
                let volume = (max[0] - min[0]) * (max[1] - min[1]) * (max[2] - min[2]);
                Values::Volume { min, max, volume, points: None }
            }
        }
    }

    /// The values, a volume's point count read from `ds` as `filter` keeps points.
    pub fn values_in(&self, ds: &Dataset, filter: &PointFilter) -> Result<Values, DatasetError> {
        let mut values = self.values();
        if let Values::Volume { min, max, points, .. } = &mut values {
            *points = Some(count_in_box(ds, filter, *min, *max)?);
        }
        Ok(values)
    }

    /// A box's (min, max) corners from its two vertices (any two opposite corners).
    fn corners(&self) -> ([f64; 3], [f64; 3]) {
        let (a, b) = (self.vertices[0], self.vertices[1]);
        (std::array::from_fn(|i| a[i].min(b[i])), std::array::from_fn(|i| a[i].max(b[i])))
    }

    /// What the viewer writes beside it: the value and its unit.
    pub fn label(&self, values: &Values, unit: &LinearUnit) -> String {
        let u = &unit.symbol;
        let name = if self.name.is_empty() { String::new() } else { format!("{}: ", self.name) };
        let text = match values {
            Values::Point { x, y, z } => format!("{} {} {} {u}", fixed(*x), fixed(*y), fixed(*z)),
            Values::Distance { segments, length, horizontal } if segments.len() > 1 => {
                format!("{} {u} ({} segments; horizontal {} {u})", fixed(*length), segments.len(), fixed(*horizontal))
            }
            Values::Distance { length, horizontal, .. } => {
                format!("{} {u} (horizontal {} {u})", fixed(*length), fixed(*horizontal))
            }
            Values::Height { height, horizontal, .. } => {
                format!(
                    "Δz {}{} {u} (horizontal {} {u})",
                    if *height > 0.0 { "+" } else { "" },
                    fixed(*height),
                    fixed(*horizontal)
                )
            }
            Values::Area { horizontal, area, .. } => {
                format!("{} {u}² (horizontal; 3D {} {u}²)", fixed(*horizontal), fixed(*area))
            }
            Values::Angle { degrees } => format!("{degrees:.2}°"),
            Values::Volume { volume, points, .. } => match points {
                Some(n) => format!("{} {u}³, {} points", fixed(*volume), crate::progress::count(*n)),
                None => format!("{} {u}³", fixed(*volume)),
            },
        };
        format!("{name}{text}")
    }
}

/// A value for a label: millimetres (3 decimals) for everyday sizes, 4
/// significant digits below 0.1, so a 1e-3 extent does not read "0.001" for 0.0014.
fn fixed(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 || !v.is_finite() || a >= 0.1 {
        format!("{v:.3}")
    } else {
        let digits = (3 - a.log10().floor() as i32).max(0) as usize;
        format!("{v:.digits$}")
    }
}

/// The unit lengths are measured in: its symbol and its size in metres.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearUnit {
    pub symbol: String,
    pub metres: f64,
}

impl LinearUnit {
    pub fn metre() -> LinearUnit {
        LinearUnit { symbol: "m".into(), metres: 1.0 }
    }

    /// The linear unit a CRS's WKT names (a projected, compound, geocentric
    /// or local system's `UNIT`, or a WKT2 axis's `LENGTHUNIT`); metres where
    /// there is no WKT (an EPSG code alone: no database here to look it up)
    /// or it names none. A geographic system's unit is an angle, so its
    /// horizontal lengths here are meaningless, and metres is said too.
    pub fn of(crs: Option<&Crs>) -> LinearUnit {
        crs.and_then(|c| c.wkt.as_deref()).and_then(wkt_linear_unit).unwrap_or_else(LinearUnit::metre)
    }
}

/// One WKT element: its keyword and its arguments (quoted text, numbers or elements).
#[derive(Debug)]
enum Wkt {
    Element(String, Vec<Wkt>),
    Text(String),
}

/// Parses WKT 1 or 2 (brackets or parentheses) into elements; `None` if it is not WKT.
fn parse_wkt(s: &str) -> Option<Wkt> {
    fn element(s: &[u8], i: &mut usize) -> Option<Wkt> {
        let skip = |i: &mut usize| {
            while *i < s.len() && s[*i].is_ascii_whitespace() {
                *i += 1;
            }
        };
        skip(i);
        if s.get(*i) == Some(&b'"') {
            let start = *i + 1;
            *i = start + s[start..].iter().position(|&c| c == b'"')?;
            let text = String::from_utf8_lossy(&s[start..*i]).into_owned();
            *i += 1;
            return Some(Wkt::Text(text));
        }
        let start = *i;
        while *i < s.len() && !b"[](),".contains(&s[*i]) {
            *i += 1;
        }
        let word = String::from_utf8_lossy(&s[start..*i]).trim().to_string();
        skip(i);
        if !matches!(s.get(*i), Some(b'[' | b'(')) {
            return Some(Wkt::Text(word));
        }
        *i += 1;
        let mut args = Vec::new();
        loop {
            args.push(element(s, i)?);
            skip(i);
            match s.get(*i)? {
                b',' => *i += 1,
                b']' | b')' => {
                    *i += 1;
                    return Some(Wkt::Element(word.to_ascii_uppercase(), args));
                }
                _ => return None,
            }
        }
    }
    let mut i = 0;
    element(s.trim().as_bytes(), &mut i)
}

fn wkt_linear_unit(wkt: &str) -> Option<LinearUnit> {
    fn children<'a>(args: &'a [Wkt], keyword: &'a str) -> impl Iterator<Item = &'a [Wkt]> + 'a {
        args.iter().filter_map(move |a| match a {
            Wkt::Element(k, v) if k == keyword => Some(v.as_slice()),
            _ => None,
        })
    }
    fn unit(args: &[Wkt]) -> Option<LinearUnit> {
        let (Some(Wkt::Text(name)), Some(Wkt::Text(size))) = (args.first(), args.get(1)) else { return None };
        let metres: f64 = size.parse().ok().filter(|m: &f64| m.is_finite() && *m > 0.0)?;
        let symbol = match name.to_ascii_lowercase().as_str() {
            "metre" | "meter" | "metres" | "meters" | "m" => "m".to_string(),
            "us survey foot" | "foot_us" | "us_survey_foot" | "foot us" => "US ft".to_string(),
            "foot" | "international foot" | "foot_international" | "ft" => "ft".to_string(),
            _ => name.clone(),
        };
        Some(LinearUnit { symbol, metres })
    }
    fn of(e: &Wkt) -> Option<LinearUnit> {
        let Wkt::Element(keyword, args) = e else { return None };
        match keyword.as_str() {
            "PROJCS" | "GEOCCS" | "LOCAL_CS" => children(args, "UNIT").next().and_then(unit),
            "COMPD_CS" | "COMPOUNDCRS" => args.iter().find_map(of),
            "PROJCRS" | "ENGCRS" | "ENGINEERINGCRS" | "GEODCRS" | "GEODETICCRS" | "PROJECTEDCRS" => {
                children(args, "LENGTHUNIT")
                    .next()
                    .or_else(|| children(args, "AXIS").find_map(|axis| children(axis, "LENGTHUNIT").next()))
                    .and_then(unit)
            }
            _ => None,
        }
    }
    of(&parse_wkt(wkt)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(kind: Kind, v: &[[f64; 3]]) -> Values {
        Measurement::new(kind, "", v.to_vec()).unwrap().values()
    }

    fn rel(a: f64, b: f64) -> f64 {
        ((a - b) / b).abs()
    }

    #[test]
    fn survey_unit_squares_at_utm_offsets_have_area_one() {
        for o in [0.0, 5e6, 1e7] {
            let sq = [[o, o, 100.0], [o + 1.0, o, 100.0], [o + 1.0, o + 1.0, 100.0], [o, o + 1.0, 100.0]];
            let Values::Area { horizontal, area, perimeter } = m(Kind::Area, &sq) else { panic!() };
            assert!(rel(horizontal, 1.0) < 1e-9 && rel(area, 1.0) < 1e-9, "at {o}: {horizontal} {area}");
            assert_eq!(perimeter, 4.0);
        }
        // The naive shoelace on raw coordinates at 1e7 is off: the test can tell.
        let o = 1e7 + 0.1;
        let raw = [[o, o], [o + 1.0, o], [o + 1.0, o + 1.0], [o, o + 1.0]];
        let naive: f64 = (0..4).map(|i| raw[i][0] * raw[(i + 1) % 4][1] - raw[(i + 1) % 4][0] * raw[i][1]).sum();
        assert!(rel(0.5 * naive, 1.0) > 1e-9, "naive {naive}");
    }

    #[test]
    fn survey_areas_at_tiny_and_huge_extents_and_tilted_planes() {
        // 2⁻¹⁰ stands for a 1e-3 extent: vertices at 5e6 + k × 1e-3 are not f64s, and the test
        // is of the arithmetic, not of the rounding of its input.
        let tiny = 1.0 / 1024.0;
        for (o, s) in [(5e6, tiny), (5e6, 1e5), (1e7, tiny), (1e7, 1e5)] {
            // A concave L of 3 unit squares, scaled by s, in xy.
            let l = [[0., 0.], [2., 0.], [2., 1.], [1., 1.], [1., 2.], [0., 2.]];
            let ring: Vec<[f64; 3]> = l.iter().map(|p| [o + p[0] * s, o + p[1] * s, 7.0]).collect();
            let Values::Area { horizontal, area, .. } = m(Kind::Area, &ring) else { panic!() };
            assert!(rel(horizontal, 3.0 * s * s) < 1e-9 && rel(area, 3.0 * s * s) < 1e-9, "{o} {s}: {horizontal}");
            // The same L tilted 60° about x: horizontal area halves, 3D area stays.
            let (c, sn) = (0.5, 3f64.sqrt() / 2.0);
            let tilted: Vec<[f64; 3]> =
                l.iter().map(|p| [o + p[0] * s, o + p[1] * s * c, 300.0 + p[1] * s * sn]).collect();
            let Values::Area { horizontal, area, .. } = m(Kind::Area, &tilted) else { panic!() };
            assert!(rel(horizontal, 1.5 * s * s) < 1e-9, "{o} {s}: {horizontal}");
            assert!(rel(area, 3.0 * s * s) < 1e-9, "{o} {s}: {area}");
        }
    }

    #[test]
    fn survey_distances_heights_and_angles_are_closed_form_at_offsets() {
        for o in [5e6, 1e7] {
            for s in [1.0 / 1024.0, 1.0, 1e5] {
                let a = [o, o, 50.0];
                let b = [o + 3.0 * s, o, 50.0];
                let c = [o + 3.0 * s, o + 4.0 * s, 50.0];
                let Values::Distance { segments, length, horizontal } = m(Kind::Distance, &[a, b, c, a]) else {
                    panic!()
                };
                assert_eq!(segments.len(), 3);
                assert!(rel(segments[2].length, 5.0 * s) < 1e-9, "{}", segments[2].length);
                assert!(rel(length, 12.0 * s) < 1e-9 && rel(horizontal, 12.0 * s) < 1e-9);
                assert!(rel(angle(a, b, c), 90.0) < 1e-12, "{}", angle(a, b, c));
                assert!(rel(angle(b, a, c), 4f64.atan2(3.0).to_degrees()) < 1e-9);
                let Values::Area { horizontal, .. } = m(Kind::Area, &[a, b, c]) else { panic!() };
                assert!(rel(horizontal, 6.0 * s * s) < 1e-9);
                // A 3-4-5 in the vertical plane: height 4 s over 3 s.
                let up = [o + 3.0 * s, o, 50.0 + 4.0 * s];
                let Values::Height { height, horizontal, slope } = m(Kind::Height, &[a, up]) else { panic!() };
                assert!(rel(height, 4.0 * s) < 1e-9 && rel(horizontal, 3.0 * s) < 1e-9 && rel(slope, 5.0 * s) < 1e-9);
            }
        }
        // A right angle in 3D, and a straight one.
        assert!(rel(angle([1e7, 0.0, 1.0], [1e7, 0.0, 0.0], [1e7 + 1.0, 1.0, 0.0]), 90.0) < 1e-12);
        assert!(rel(angle([5e6 - 1.0, 5e6, 0.0], [5e6, 5e6, 0.0], [5e6 + 2.0, 5e6, 0.0]), 180.0) < 1e-12);
    }

    #[test]
    fn survey_volumes_take_any_two_opposite_corners() {
        let Values::Volume { min, max, volume, points } =
            m(Kind::Volume, &[[5e6 + 2.0, 5e6, 10.0], [5e6, 5e6 + 3.0, 6.0]])
        else {
            panic!()
        };
        assert_eq!((min, max), ([5e6, 5e6, 6.0], [5e6 + 2.0, 5e6 + 3.0, 10.0]));
        assert_eq!((volume, points), (24.0, None));
    }

    #[test]
    fn survey_measurements_refuse_wrong_vertex_counts() {
        let e = Measurement::new(Kind::Angle, "a", vec![[0.0; 3]; 2]).unwrap_err();
        assert_eq!(e.to_string(), "a angle measurement takes 3 vertices, not 2");
        let e = Measurement::new(Kind::Point, "p", vec![]).unwrap_err();
        assert_eq!(e.to_string(), "a point measurement takes 1 vertex, not 0");
        assert!(Measurement::new(Kind::Area, "", vec![[0.0; 3]; 2]).is_err());
        assert!(Measurement::new(Kind::Distance, "", vec![[0.0, f64::NAN, 0.0], [0.0; 3]]).is_err());
    }

    #[test]
    fn survey_units_come_from_the_wkt() {
        let utm = r#"PROJCS["NAD83 / UTM zone 10N",GEOGCS["NAD83",UNIT["degree",0.0174532925199433]],UNIT["metre",1,AUTHORITY["EPSG","9001"]],AUTHORITY["EPSG","26910"]]"#;
        let feet = r#"COMPD_CS["x",PROJCS["NAD83 / Oregon GIC Lambert (ft)",GEOGCS["NAD83",UNIT["degree",0.0174532925199433]],UNIT["foot",0.3048]],VERT_CS["NAVD88",UNIT["foot",0.3048]]]"#;
        let wkt2 = r#"PROJCRS["WGS 84 / UTM zone 32N",BASEGEOGCRS["WGS 84",ANGLEUNIT["degree",0.0174532925199433]],CONVERSION["UTM zone 32N",PARAMETER["False easting",500000,LENGTHUNIT["metre",1]]],CS[Cartesian,2],AXIS["(E)",east,ORDER[1],LENGTHUNIT["US survey foot",0.304800609601219]],AXIS["(N)",north,ORDER[2],LENGTHUNIT["US survey foot",0.304800609601219]]]"#;
        let crs = |w: &str| Crs { wkt: Some(w.into()), epsg: None };
        assert_eq!(LinearUnit::of(Some(&crs(utm))), LinearUnit::metre());
        assert_eq!(LinearUnit::of(Some(&crs(feet))), LinearUnit { symbol: "ft".into(), metres: 0.3048 });
        assert_eq!(LinearUnit::of(Some(&crs(wkt2))).symbol, "US ft");
        assert_eq!(LinearUnit::of(Some(&crs(r#"GEOGCS["WGS 84",UNIT["degree",0.01745]]"#))), LinearUnit::metre());
        assert_eq!(LinearUnit::of(Some(&crs("not wkt ["))), LinearUnit::metre());
        assert_eq!(LinearUnit::of(None), LinearUnit::metre());
    }

    #[test]
    fn survey_labels_carry_value_and_unit() {
        let ft = LinearUnit { symbol: "ft".into(), metres: 0.3048 };
        let d = Measurement::new(Kind::Distance, "fence", vec![[5e6, 5e6, 0.0], [5e6 + 3.0, 5e6 + 4.0, 0.0]]).unwrap();
        assert_eq!(d.label(&d.values(), &ft), "fence: 5.000 ft (horizontal 5.000 ft)");
        let a = Measurement::new(Kind::Area, "", vec![[0.0; 3], [1e-3, 0.0, 0.0], [1e-3, 1e-3, 0.0]]).unwrap();
        assert_eq!(a.label(&a.values(), &LinearUnit::metre()), "0.0000005000 m² (horizontal; 3D 0.0000005000 m²)");
        let h = Measurement::new(Kind::Height, "", vec![[0.0; 3], [1.0, 0.0, 2.5]]).unwrap();
        assert_eq!(h.label(&h.values(), &LinearUnit::metre()), "Δz +2.500 m (horizontal 1.000 m)");
        let v = Measurement::new(Kind::Volume, "", vec![[0.0; 3], [1.0, 2.0, 3.0]]).unwrap();
        let mut values = v.values();
        if let Values::Volume { points, .. } = &mut values {
            *points = Some(12345);
        }
        assert_eq!(v.label(&values, &LinearUnit::metre()), "6.000 m³, 12,345 points");
    }
}
