//! A profile (cross-section): every full-resolution point within half a
//! width of a line segment in xy, written as a side-view PNG, a CSV or LAS.
//!
//! The strip is the set of points whose projection onto the segment falls on
//! it (distance along `0..=length`) and whose horizontal distance to it is at
//! most `width / 2`, both inclusive, in f64 world coordinates relative to the
//! line's start. A walk visits each node that may hold such a point (the
//! strip against the node's box, by separating axes, and the filter's clip
//! box) and tests every point of it: no LOD sampling, each point once.
//!
//! For PNG and CSV the points are held in memory (about 200 bytes each, with
//! every attribute) to be sorted by distance; LAS/LAZ goes through
//! [`crate::dataset::export`] with the strip as its region, streamed in node
//! order. Every output is staged ([`crate::staging`]): nothing half-written,
//! nothing replaced without `force`.

use crate::dataset::{
    export, for_each_node_points_in, replaceable_file, Dataset, DatasetError, ExportError, ExportFilter, PointFilter,
    Region, SurveyPoint,
};
use crate::progress::Progress;
use crate::staging::{Kind, Replace, Staging, StagingError};
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ProfileError {
    #[error("the line {line:?} has no length: its two ends are the same point in xy")]
    ZeroLength { line: [f64; 4] },
    #[error("the line {line:?} is not four finite numbers")]
    NotFinite { line: [f64; 4] },
    #[error("the width {width} is not a positive finite number")]
    Width { width: f64 },
    #[error("{}: the output's suffix names no profile format (.png, .csv, .las, .laz)", path.display())]
    Format { path: PathBuf },
    #[error("{}: drawing a PNG needs pointao built with the `figures` feature (cargo build --features figures)", path.display())]
    NoFigures { path: PathBuf },
    #[error("cannot write {}: {source}", path.display())]
    Write { path: PathBuf, source: std::io::Error },
    #[cfg(feature = "figures")]
    #[error("{}: {source}", path.display())]
    Plot { path: PathBuf, source: crate::bench::plot::PlotError },
    #[error(transparent)]
    Staging(#[from] StagingError),
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error(transparent)]
    Export(#[from] ExportError),
}

/// The strip of a profile: a segment in xy and a width across it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Strip {
    /// X0, Y0, X1, Y1.
    pub line: [f64; 4],
    pub width: f64,
    /// The unit direction from the start to the end.
    dir: [f64; 2],
    length: f64,
}

impl Strip {
    pub fn new(line: [f64; 4], width: f64) -> Result<Strip, ProfileError> {
        if line.iter().any(|v| !v.is_finite()) {
            return Err(ProfileError::NotFinite { line });
        }
        if !(width.is_finite() && width > 0.0) {
            return Err(ProfileError::Width { width });
        }
        let (dx, dy) = (line[2] - line[0], line[3] - line[1]);
        let length = dx.hypot(dy);
        if length == 0.0 {
            return Err(ProfileError::ZeroLength { line });
        }
        Ok(Strip { line, width, dir: [dx / length, dy / length], length })
    }

    pub fn length(&self) -> f64 {
        self.length
    }

    /// (distance along the line from its start, offset across it: positive
    /// to the left of the direction) of a point at `x`, `y`.
    pub fn station(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (x - self.line[0], y - self.line[1]);
        let [ux, uy] = self.dir;
        (dx * ux + dy * uy, dy * ux - dx * uy)
    }

    fn holds(&self, (distance, offset): (f64, f64)) -> bool {
        (0.0..=self.length).contains(&distance) && offset.abs() <= self.width / 2.0
    }
}

impl Region for Strip {
    /// Separating axes in xy: the world axes, the line and its normal.
    fn may_meet(&self, min: [f64; 3], max: [f64; 3]) -> bool {
        let h = self.width / 2.0;
        // A margin of rounding, so that a point on the strip's edge never loses its node.
        let eps = 1e-9 * (self.length + h + (max[0] - min[0]) + (max[1] - min[1]));
        let [x0, y0, x1, y1] = self.line;
        let (nx, ny) = (-self.dir[1] * h, self.dir[0] * h);
        let xs = [x0 + nx, x0 - nx, x1 + nx, x1 - nx];
        let ys = [y0 + ny, y0 - ny, y1 + ny, y1 - ny];
        let fold = |v: [f64; 4]| {
            (v.iter().copied().fold(f64::INFINITY, f64::min), v.iter().copied().fold(f64::NEG_INFINITY, f64::max))
        };
        let ((sx0, sx1), (sy0, sy1)) = (fold(xs), fold(ys));
        if sx1 < min[0] - eps || sx0 > max[0] + eps || sy1 < min[1] - eps || sy0 > max[1] + eps {
            return false;
        }
        let corners = [(min[0], min[1]), (max[0], min[1]), (min[0], max[1]), (max[0], max[1])];
        let stations = corners.map(|(x, y)| self.station(x, y));
        let ((d0, d1), (o0, o1)) = (fold(stations.map(|s| s.0)), fold(stations.map(|s| s.1)));
        d1 >= -eps && d0 <= self.length + eps && o1 >= -h - eps && o0 <= h + eps
    }

    fn contains(&self, p: [f64; 3]) -> bool {
        self.holds(self.station(p[0], p[1]))
    }
}

/// A point of the strip, with where it sits on the profile.
#[derive(Debug, Clone, PartialEq)]
pub struct ProfilePoint {
    pub distance: f64,
    pub offset: f64,
    pub point: SurveyPoint,
}

/// What a profile wrote.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProfileSummary {
    pub points: u64,
    pub line: [f64; 4],
    pub length: f64,
    pub width: f64,
    /// Lowest and highest z of the points; absent when there are none.
    pub z_min: Option<f64>,
    pub z_max: Option<f64>,
    pub output: PathBuf,
}

/// How a profile is drawn as a PNG.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlotOptions {
    pub size: (u32, u32),
    /// Pixels per unit of z over pixels per unit of distance: 1 draws true shapes.
    pub exaggeration: f64,
}

impl Default for PlotOptions {
    fn default() -> PlotOptions {
        PlotOptions { size: (1600, 600), exaggeration: 1.0 }
    }
}

/// The file a profile writes, by its suffix.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Png,
    Csv,
    /// LAS or LAZ (or COPC, `.copc.laz`), as [`crate::dataset::export`] writes by the suffix.
    Las,
}

impl Format {
    pub fn of(path: &Path) -> Result<Format, ProfileError> {
        let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
        match ext.as_str() {
            "png" => Ok(Format::Png),
            "csv" => Ok(Format::Csv),
            "las" | "laz" => Ok(Format::Las),
            _ => Err(ProfileError::Format { path: path.to_path_buf() }),
        }
    }
}

/// The points of `ds` in `strip` that `filter` keeps, sorted by distance (then offset).
pub fn points(
    ds: &Dataset,
    strip: &Strip,
    filter: &PointFilter,
    progress: &Progress,
) -> Result<Vec<ProfilePoint>, DatasetError> {
    let g = &ds.metadata.grid;
    let total: u64 = ds
        .nodes
        .iter()
        .filter(|n| {
            let (lo, hi) = g.node_bounds(n.key);
            let widen = |v: [f64; 3], s: f64| std::array::from_fn(|a| v[a] + s * g.scale[a]);
            filter.node_may_pass(lo, hi, g.scale) && strip.may_meet(widen(lo, -1.0), widen(hi, 1.0))
        })
        .map(|n| u64::from(n.points))
        .sum();
    progress.phase("profile", total);
    let mut out = Vec::new();
    for_each_node_points_in(ds, filter, Some(strip), |node| {
        for i in 0..node.len() {
            let w = node.world(i);
            let station = strip.station(w[0], w[1]);
            if strip.holds(station) && node.keeps(filter, i) {
                let mut point = node.point(i);
                point.id = String::new();
                out.push(ProfilePoint { distance: station.0, offset: station.1, point });
            }
        }
        progress.inc(node.len() as u64);
        Ok::<(), DatasetError>(())
    })?;
    progress.finish();
    out.sort_by(|a, b| a.distance.total_cmp(&b.distance).then(a.offset.total_cmp(&b.offset)));
    Ok(out)
}

/// The CSV header, one column per value.
pub const CSV_HEADER: &str = "distance,offset,z,x,y,classification,intensity,return_number,number_of_returns,\
                              point_source_id,gps_time,red,green,blue";

/// Writes the points as CSV: f64 as the shortest decimal that reads back the same, a field the dataset lacks empty.
pub fn write_csv(points: &[ProfilePoint], out: impl Write) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(out);
    writeln!(w, "{CSV_HEADER}")?;
    fn opt<T: std::fmt::Display>(v: Option<T>) -> String {
        v.map(|v| v.to_string()).unwrap_or_default()
    }
    for p in points {
        let s = &p.point;
        let rgb = s.rgb.map_or([None; 3], |c| c.map(Some));
        writeln!(
            w,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            p.distance,
            p.offset,
            s.z,
            s.x,
            s.y,
            opt(s.classification),
            opt(s.intensity),
            opt(s.return_number),
            opt(s.number_of_returns),
            opt(s.point_source_id),
            opt(s.gps_time),
            opt(rgb[0]),
            opt(rgb[1]),
            opt(rgb[2])
        )?;
    }
    w.flush()
}

/// Writes the profile of `ds` along `strip` to `out` (PNG, CSV or LAS/LAZ by
/// its suffix), through staging.
pub fn profile(
    ds: &Dataset,
    out: &Path,
    strip: &Strip,
    filter: &PointFilter,
    plot: &PlotOptions,
    replace: Replace,
    progress: &Progress,
) -> Result<ProfileSummary, ProfileError> {
    let format = Format::of(out)?;
    if format == Format::Png && !cfg!(feature = "figures") {
        return Err(ProfileError::NoFigures { path: out.to_path_buf() });
    }
    let summary = |points: u64, z: Option<(f64, f64)>| ProfileSummary {
        points,
        line: strip.line,
        length: strip.length,
        width: strip.width,
        z_min: z.map(|z| z.0),
        z_max: z.map(|z| z.1),
        output: out.to_path_buf(),
    };
    if format == Format::Las {
        let filter = ExportFilter { points: *filter, max_level: None, region: Some(Arc::new(*strip)) };
        let s = export(ds, out, &filter, replace)?;
        let z = (s.points > 0).then(|| las_z_range(out)).flatten();
        return Ok(summary(s.points, z));
    }
    let staging = Staging::prepare(out, Kind::File, replace, Box::new(replaceable_file(ds)))?;
    let points = points(ds, strip, filter, progress)?;
    let z = points
        .iter()
        .map(|p| p.point.z)
        .fold(None, |r: Option<(f64, f64)>, z| Some(r.map_or((z, z), |(lo, hi)| (lo.min(z), hi.max(z)))));
    let write_err = |source| ProfileError::Write { path: out.to_path_buf(), source };
    if format == Format::Csv {
        let file = std::fs::File::create(staging.path()).map_err(write_err)?;
        write_csv(&points, file).map_err(write_err)?;
    } else {
        write_png(ds, &points, strip, z, plot, out, staging.path())?;
    }
    staging.commit()?;
    Ok(summary(points.len() as u64, z))
}

/// Draws the side view ([`super::profile_plot`]) to `staged`; `out` names it in errors.
#[cfg(feature = "figures")]
fn write_png(
    ds: &Dataset,
    points: &[ProfilePoint],
    strip: &Strip,
    z: Option<(f64, f64)>,
    plot: &PlotOptions,
    out: &Path,
    staged: &Path,
) -> Result<(), ProfileError> {
    let unit = super::measure::LinearUnit::of(ds.metadata.crs.as_ref());
    let z = z.or(ds.metadata.bounds.map(|b| (b.min[2], b.max[2])));
    let image = super::profile_plot::draw(points, strip, z, &unit, plot)
        .map_err(|source| ProfileError::Plot { path: out.to_path_buf(), source })?;
    image
        .save_with_format(staged, image::ImageFormat::Png)
        .map_err(|e| ProfileError::Write { path: out.to_path_buf(), source: std::io::Error::other(e) })
}

/// Without the `figures` feature there is no plotting: the error [`profile`] gives before any work.
#[cfg(not(feature = "figures"))]
fn write_png(
    _: &Dataset,
    _: &[ProfilePoint],
    _: &Strip,
    _: Option<(f64, f64)>,
    _: &PlotOptions,
    out: &Path,
    _: &Path,
) -> Result<(), ProfileError> {
    Err(ProfileError::NoFigures { path: out.to_path_buf() })
}

/// The z range a written LAS file's header gives.
fn las_z_range(path: &Path) -> Option<(f64, f64)> {
    let reader = las::Reader::from_path(path).ok()?;
    let b = reader.header().bounds();
    Some((b.min.z, b.max.z))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn survey_strips_hold_points_on_the_segment_within_half_the_width() {
        let s = Strip::new([5e6, 5e6, 5e6 + 30.0, 5e6 + 40.0], 2.0).unwrap();
        assert_eq!(s.length(), 50.0);
        let (d, o) = s.station(5e6 + 3.0 - 0.8, 5e6 + 4.0 + 0.6);
        assert!((d - 5.0).abs() < 1e-9 && (o - 1.0).abs() < 1e-9, "{d} {o}");
        assert!(s.contains([5e6 + 3.0, 5e6 + 4.0, 0.0]));
        assert!(!s.contains([5e6 - 0.3, 5e6 - 0.4, 0.0]), "before the start");
        assert!(!s.contains([5e6 + 30.3, 5e6 + 40.4, 0.0]), "past the end");
        assert!(!s.contains([5e6 + 3.0 - 1.6, 5e6 + 4.0 + 1.2, 0.0]), "2 to the left");
        assert!(Strip::new([1.0, 2.0, 1.0, 2.0], 1.0).is_err());
        assert!(Strip::new([0.0, 0.0, 1.0, 0.0], 0.0).is_err());
        assert!(Strip::new([0.0, f64::NAN, 1.0, 0.0], 1.0).is_err());
    }

    #[test]
    fn survey_strip_node_test_skips_only_boxes_the_strip_misses() {
        // A diagonal strip from (0, 0) to (10, 10), 1 wide.
        let s = Strip::new([0.0, 0.0, 10.0, 10.0], 1.0).unwrap();
        let b = |x0: f64, y0: f64, x1: f64, y1: f64| s.may_meet([x0, y0, -1.0], [x1, y1, 1.0]);
        assert!(b(4.0, 4.0, 5.0, 5.0), "on the line");
        assert!(!b(0.0, 8.0, 2.0, 10.0), "beside it, inside its bounding box: the normal axis separates");
        assert!(!b(11.0, 11.0, 12.0, 12.0), "past the end, along the line");
        assert!(!b(20.0, 0.0, 30.0, 5.0), "outside its bounding box");
        assert!(b(-5.0, -5.0, 15.0, 15.0), "a box holding it all");
        // Every point a box holds that the strip holds keeps its box.
        for i in 0..400 {
            let (x, y) = (f64::from(i % 20) * 0.6 - 1.0, f64::from(i / 20) * 0.6 - 1.0);
            if s.contains([x, y, 0.0]) {
                assert!(s.may_meet([x, y, 0.0], [x, y, 0.0]), "({x}, {y})");
            }
        }
    }

    #[test]
    fn survey_csv_leaves_missing_fields_empty_and_prints_exact_f64() {
        let point = SurveyPoint {
            x: 5_000_000.123,
            y: 0.1 + 0.2,
            z: -1e-3,
            intensity: Some(7),
            classification: Some(2),
            return_number: None,
            number_of_returns: None,
            scan_angle: None,
            user_data: None,
            point_source_id: None,
            gps_time: Some(1.5),
            rgb: None,
            nir: None,
            extra_bytes: None,
            id: String::new(),
        };
        let mut out = Vec::new();
        write_csv(&[ProfilePoint { distance: 1.0 / 3.0, offset: -0.5, point }], &mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], CSV_HEADER);
        assert_eq!(lines[1], "0.3333333333333333,-0.5,-0.001,5000000.123,0.30000000000000004,2,7,,,,1.5,,,");
        assert_eq!(lines[0].split(',').count(), lines[1].split(',').count());
    }
}
