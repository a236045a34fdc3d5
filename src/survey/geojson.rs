//! Measurements and camera bookmarks saved as a GeoJSON FeatureCollection,
//! so a GIS opens them over the same ground.
//!
//! Each measurement is a feature whose geometry holds its vertices as 3D
//! positions `[x, y, z]` in the dataset's CRS: a `Point` (point), a
//! `LineString` (distance, height; a volume's two opposite corners) or a
//! `Polygon` (area: the ring, closed as GeoJSON asks). Its `properties` are
//! `kind`, `name` and the computed values ([`Values`]), which loading
//! ignores and recomputes from the geometry. A bookmark is a `Point` at the
//! eye with `"kind": "bookmark"` and `eye`, `target`, `fov` (vertical,
//! degrees).
//!
//! Coordinates are written by serde_json as the shortest decimal that reads
//! back as the same f64 (and parsed with its `float_roundtrip` feature), so
//! a save and a load give the vertices bit for bit.
//!
//! The collection names its CRS in a `"crs"` member, the GeoJSON 2008 form
//! `{"type": "name", "properties": {"name": …}}` with `EPSG:CODE` or the
//! WKT as the dataset has it. RFC 7946 dropped that member (its positions
//! are WGS 84 longitude and latitude); the UTM coordinates here are not, and
//! QGIS and GDAL read the member and place them right.

use super::measure::{Kind, MeasureError, Measurement};
use crate::dataset::Crs;
use crate::staging::{Kind as OutputKind, Refusal, Replace, Staging, StagingError};
use serde_json::{json, Map, Value};
use std::path::{Path, PathBuf};

/// A saved view: where the eye is, what it looks at, and the vertical field of view in degrees.
#[derive(Debug, Clone, PartialEq)]
pub struct Bookmark {
    pub name: String,
    pub eye: [f64; 3],
    pub target: [f64; 3],
    pub fov: f64,
}

/// What a survey file holds.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SurveyFile {
    pub measurements: Vec<Measurement>,
    pub bookmarks: Vec<Bookmark>,
    /// The CRS name of the `"crs"` member, as written.
    pub crs: Option<String>,
}

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GeoJsonError {
    #[error("{}: {problem}", path.display())]
    Invalid { path: PathBuf, problem: String },
    #[error("cannot read {}: {source}", path.display())]
    Read { path: PathBuf, source: std::io::Error },
    #[error("cannot write {}: {source}", path.display())]
    Write { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Staging(#[from] StagingError),
}

/// How the `"crs"` member names a dataset's CRS: `EPSG:CODE`, else its WKT.
pub fn crs_name(crs: Option<&Crs>) -> Option<String> {
    let c = crs?;
    c.epsg.map(|e| format!("EPSG:{e}")).or_else(|| c.wkt.clone())
}

fn position(p: &[f64; 3]) -> Value {
    json!([p[0], p[1], p[2]])
}

/// The collection as a JSON value.
pub fn to_value(file: &SurveyFile) -> Value {
    let mut features = Vec::new();
    for m in &file.measurements {
        let coords: Vec<Value> = m.vertices.iter().map(position).collect();
        let geometry = match m.kind {
            Kind::Point => json!({"type": "Point", "coordinates": coords[0]}),
            Kind::Area => {
                let mut ring = coords;
                ring.push(ring[0].clone());
                json!({"type": "Polygon", "coordinates": [ring]})
            }
            _ => json!({"type": "LineString", "coordinates": coords}),
        };
        let mut properties = Map::new();
        properties.insert("kind".into(), m.kind.name().into());
        properties.insert("name".into(), m.name.clone().into());
        if let Ok(Value::Object(values)) = serde_json::to_value(m.values()) {
            properties.extend(values);
        }
        features.push(json!({"type": "Feature", "geometry": geometry, "properties": properties}));
    }
    for b in &file.bookmarks {
        features.push(json!({
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": position(&b.eye)},
            "properties": {"kind": "bookmark", "name": b.name, "eye": position(&b.eye), "target": position(&b.target), "fov": b.fov},
        }));
    }
    let mut collection = json!({"type": "FeatureCollection", "features": features});
    if let Some(name) = &file.crs {
        collection["crs"] = json!({"type": "name", "properties": {"name": name}});
    }
    collection
}

/// Parses a collection; the error is the problem, without the file.
pub fn from_value(v: &Value) -> Result<SurveyFile, String> {
    if v.get("type").and_then(Value::as_str) != Some("FeatureCollection") {
        return Err("not a GeoJSON FeatureCollection (no \"type\": \"FeatureCollection\")".into());
    }
    let crs = v.pointer("/crs/properties/name").and_then(Value::as_str).map(str::to_string);
    let features = v.get("features").and_then(Value::as_array).ok_or("the collection has no \"features\" list")?;
    let mut file = SurveyFile { crs, ..SurveyFile::default() };
    for (i, f) in features.iter().enumerate() {
        let problem = |p: String| format!("feature {i}: {p}");
        let props = f.get("properties").and_then(Value::as_object).ok_or_else(|| problem("no properties".into()))?;
        let kind = props.get("kind").and_then(Value::as_str).ok_or_else(|| problem("no \"kind\"".into()))?;
        let name = props.get("name").and_then(Value::as_str).unwrap_or("").to_string();
        if kind == "bookmark" {
            let get = |key: &str| props.get(key).ok_or_else(|| problem(format!("bookmark has no \"{key}\"")));
            let eye = vertex(get("eye")?).map_err(|e| problem(format!("eye: {e}")))?;
            let target = vertex(get("target")?).map_err(|e| problem(format!("target: {e}")))?;
            let fov =
                get("fov")?.as_f64().filter(|f| f.is_finite()).ok_or_else(|| problem("fov is not a number".into()))?;
            file.bookmarks.push(Bookmark { name, eye, target, fov });
            continue;
        }
        let kind = Kind::from_name(kind).ok_or_else(|| {
            let kinds: Vec<&str> = Kind::ALL.iter().map(|k| k.name()).collect();
            problem(format!("kind {kind:?} is none of {}, bookmark", kinds.join(", ")))
        })?;
        let vertices = geometry_vertices(f.get("geometry"), kind).map_err(problem)?;
        let m = Measurement::new(kind, name, vertices).map_err(|e: MeasureError| problem(e.to_string()))?;
        file.measurements.push(m);
    }
    Ok(file)
}

/// A position `[x, y, z]`.
fn vertex(v: &Value) -> Result<[f64; 3], String> {
    let a = v.as_array().filter(|a| a.len() == 3).ok_or_else(|| format!("{v} is not a position [x, y, z]"))?;
    let c: Vec<f64> = a.iter().filter_map(Value::as_f64).collect();
    match c[..] {
        [x, y, z] => Ok([x, y, z]),
        _ => Err(format!("{v} is not a position [x, y, z]")),
    }
}

/// The vertices of a measurement of `kind` from its geometry (a Polygon's ring unclosed).
fn geometry_vertices(g: Option<&Value>, kind: Kind) -> Result<Vec<[f64; 3]>, String> {
    let g = g.filter(|g| !g.is_null()).ok_or("no geometry")?;
    let ty = g.get("type").and_then(Value::as_str).unwrap_or("");
    let want = match kind {
        Kind::Point => "Point",
        Kind::Area => "Polygon",
        _ => "LineString",
    };
    if ty != want {
        return Err(format!("a {} measurement's geometry is a {want}, not {ty:?}", kind.name()));
    }
    let coords = g.get("coordinates").ok_or("the geometry has no coordinates")?;
    let list = |v: &Value| -> Result<Vec<[f64; 3]>, String> {
        v.as_array().ok_or_else(|| format!("{v} is not a list of positions"))?.iter().map(vertex).collect()
    };
    match kind {
        Kind::Point => Ok(vec![vertex(coords)?]),
        Kind::Area => {
            let rings = coords.as_array().filter(|r| !r.is_empty()).ok_or("a Polygon without a ring")?;
            let mut ring = list(&rings[0])?;
            if ring.len() < 2 || ring.first() != ring.last() {
                return Err("the Polygon's ring is not closed (its last position is not its first)".into());
            }
            ring.pop();
            Ok(ring)
        }
        _ => list(coords),
    }
}

/// Writes `file` to `path` through a staging file (nothing half-written is
/// left; an existing file is replaced only with `replace.force`).
pub fn save(path: &Path, file: &SurveyFile, replace: Replace) -> Result<(), GeoJsonError> {
    let check: crate::staging::Check = Box::new(|p: &Path| match std::fs::symlink_metadata(p) {
        Ok(m) if m.is_file() => Ok(()),
        Ok(m) => Err(Refusal::NotAFile { kind: crate::staging::kind_name(m.file_type()) }),
        Err(_) => Err(Refusal::NotAFile { kind: "missing file" }),
    });
    let staging = Staging::prepare(path, OutputKind::File, replace, check)?;
    let text = serde_json::to_string_pretty(&to_value(file)).expect("JSON values always print");
    std::fs::write(staging.path(), text + "\n")
        .map_err(|source| GeoJsonError::Write { path: path.to_path_buf(), source })?;
    staging.commit()?;
    Ok(())
}

/// Reads a survey file.
pub fn load(path: &Path) -> Result<SurveyFile, GeoJsonError> {
    let text = std::fs::read(path).map_err(|source| GeoJsonError::Read { path: path.to_path_buf(), source })?;
    let invalid = |problem: String| GeoJsonError::Invalid { path: path.to_path_buf(), problem };
    let v: Value = serde_json::from_slice(&text).map_err(|e| invalid(format!("not JSON: {e}")))?;
    from_value(&v).map_err(invalid)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> SurveyFile {
        let o = 5_123_456.789_012_345;
        let m = |kind, name: &str, v: Vec<[f64; 3]>| Measurement::new(kind, name, v).unwrap();
        SurveyFile {
            measurements: vec![
                m(Kind::Point, "pole", vec![[o, 1e7 + 0.1, 0.1 + 0.2]]),
                m(Kind::Distance, "fence", vec![[o, o, 12.5], [o + 1.0 / 3.0, o - 7.7, 13.0], [o, o + 1e-3, 1e-300]]),
                m(Kind::Height, "", vec![[o, o, 1.0], [o, o, 2.0 / 3.0]]),
                m(Kind::Area, "roof", vec![[o, o, 0.0], [o + 1.0, o, 0.0], [o + 1.0, o + 1.0, std::f64::consts::PI]]),
                m(Kind::Angle, "corner", vec![[o, o, 0.0], [o + 1.0, o, 0.0], [o + 1.0, o + 1.0, 0.0]]),
                m(Kind::Volume, "pile", vec![[o, o, 0.0], [o + 2.0, o + 3.0, 4.0]]),
            ],
            bookmarks: vec![Bookmark {
                name: "north".into(),
                eye: [o, o - 100.0, 50.0],
                target: [o, o, 0.0],
                fov: 60.0,
            }],
            crs: Some("EPSG:32632".into()),
        }
    }

    #[test]
    fn survey_geojson_round_trips_bit_exact() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("survey.geojson");
        let file = sample();
        save(&path, &file, Replace::default()).unwrap();
        let back = load(&path).unwrap();
        assert_eq!(back, file);
        for (a, b) in back.measurements.iter().zip(&file.measurements) {
            for (p, q) in a.vertices.iter().zip(&b.vertices) {
                assert_eq!(p.map(f64::to_bits), q.map(f64::to_bits));
            }
        }
        // A second save does not replace the file without force.
        let e = save(&path, &file, Replace::default()).unwrap_err();
        assert!(e.to_string().contains("use --force"), "{e}");
        save(&path, &file, Replace { force: true, clean_stale: None }).unwrap();
    }

    #[test]
    fn survey_geojson_holds_geometries_values_and_crs() {
        let v = to_value(&sample());
        assert_eq!(v["crs"]["properties"]["name"], "EPSG:32632");
        let f = &v["features"];
        assert_eq!(f[0]["geometry"]["type"], "Point");
        assert_eq!(f[1]["geometry"]["type"], "LineString");
        assert_eq!(f[3]["geometry"]["type"], "Polygon");
        let ring = f[3]["geometry"]["coordinates"][0].as_array().unwrap();
        assert_eq!((ring.len(), &ring[0]), (4, &ring[3]), "the ring is closed");
        assert_eq!(f[4]["properties"]["kind"], "angle");
        assert!((f[4]["properties"]["degrees"].as_f64().unwrap() - 90.0).abs() < 1e-9);
        assert_eq!(f[5]["properties"]["volume"], 24.0);
        assert_eq!(f[6]["properties"]["kind"], "bookmark");
        assert_eq!(f[6]["properties"]["fov"], 60.0);
        assert_eq!(crs_name(Some(&Crs { wkt: Some("W".into()), epsg: Some(26910) })).as_deref(), Some("EPSG:26910"));
    }

    #[test]
    fn survey_bad_geojson_is_one_line_naming_file_and_problem() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.geojson");
        let cases = [
            ("{", "not JSON"),
            (r#"{"type": "Feature"}"#, "not a GeoJSON FeatureCollection"),
            (
                r#"{"type": "FeatureCollection", "features": [{"properties": {"kind": "spline"}}]}"#,
                "feature 0: kind \"spline\"",
            ),
            (
                r#"{"type": "FeatureCollection", "features": [{"geometry": {"type": "LineString", "coordinates": [[1, 2, 3]]}, "properties": {"kind": "distance"}}]}"#,
                "feature 0: a distance measurement takes at least 2 vertices, not 1",
            ),
            (
                r#"{"type": "FeatureCollection", "features": [{"geometry": {"type": "Point", "coordinates": [1, 2]}, "properties": {"kind": "point"}}]}"#,
                "feature 0: [1,2] is not a position",
            ),
            (
                r#"{"type": "FeatureCollection", "features": [{"geometry": {"type": "Polygon", "coordinates": [[[0,0,0],[1,0,0],[1,1,0]]]}, "properties": {"kind": "area"}}]}"#,
                "not closed",
            ),
        ];
        for (text, problem) in cases {
            std::fs::write(&path, text).unwrap();
            let e = load(&path).unwrap_err().to_string();
            assert!(e.starts_with(&path.display().to_string()) && e.contains(problem) && !e.contains('\n'), "{e}");
        }
        let e = load(&dir.path().join("missing.geojson")).unwrap_err().to_string();
        assert!(e.starts_with("cannot read") && e.contains("missing.geojson"), "{e}");
    }
}
