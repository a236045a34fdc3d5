//! `pointao measure`: a saved GeoJSON's measurements recomputed headless; a
//! volume counts the dataset's points in its box, as an independent read of
//! the LAS input with the `las` crate counts them.

use crate::common;
use common::*;
use pointao::survey::geojson::{save, SurveyFile};
use pointao::survey::{Bookmark, Kind, Measurement};

#[test]
fn measure_recomputes_saved_measurements_and_counts_volume_points() {
    let d = tmp();
    let ds = d.path().join("autzen.octree");
    convert_to(&[data("autzen_trim.laz")], &ds, &small_opts());
    let (o, z) = ([636500.25, 849100.5], 450.0);
    let (lo, hi) = ([636400.0, 849000.0, 400.0], [636700.0, 849300.0, 480.0]);
    let m = |kind, name: &str, v: Vec<[f64; 3]>| Measurement::new(kind, name, v).unwrap();
    let file = SurveyFile {
        measurements: vec![
            m(Kind::Distance, "3-4-5", vec![[o[0], o[1], z], [o[0] + 3.0, o[1] + 4.0, z]]),
            m(
                Kind::Area,
                "square",
                vec![[o[0], o[1], z], [o[0] + 1.0, o[1], z], [o[0] + 1.0, o[1] + 1.0, z], [o[0], o[1] + 1.0, z]],
            ),
            m(Kind::Volume, "box", vec![hi, lo]),
        ],
        bookmarks: vec![Bookmark { name: "v".into(), eye: [o[0], o[1], 900.0], target: [o[0], o[1], z], fov: 60.0 }],
        crs: None,
    };
    let path = d.path().join("m.geojson");
    save(&path, &file, false.into()).unwrap();

    let data = las::Reader::from_path(data("autzen_trim.laz")).unwrap().read_all().unwrap();
    let points: Vec<las::Point> = data.points().map(Result::unwrap).collect();
    let inside = |p: &&las::Point| (0..3).all(|a| [p.x, p.y, p.z][a] >= lo[a] && [p.x, p.y, p.z][a] <= hi[a]);
    let all = points.iter().filter(inside).count() as u64;
    let ground = points.iter().filter(inside).filter(|p| u8::from(p.classification) == 2).count() as u64;
    assert!(ground > 100 && ground < all, "{ground} of {all}");

    let run = |extra: &[&str]| {
        let mut args = vec!["measure", ds.to_str().unwrap(), "--measurements", path.to_str().unwrap(), "--json"];
        args.extend(extra);
        let o = pointao(&args, &[]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()
    };
    let v = run(&[]);
    let ms = &v["measurements"];
    assert_eq!(ms.as_array().unwrap().len(), 3, "bookmarks are not measurements");
    assert!((ms[0]["values"]["length"].as_f64().unwrap() - 5.0).abs() < 1e-9);
    assert_eq!(ms[1]["values"]["horizontal"].as_f64(), Some(1.0));
    assert_eq!(ms[2]["values"]["points"].as_u64(), Some(all));
    assert_eq!(ms[2]["values"]["volume"].as_f64(), Some(300.0 * 300.0 * 80.0));
    // Autzen is in Oregon's Lambert projection in international feet, and its WKT says so.
    assert_eq!(v["unit"], "ft");
    assert_eq!(ms[0]["label"], "3-4-5: 5.000 ft (horizontal 5.000 ft)");
    let v = run(&["--classes", "2"]);
    assert_eq!(v["measurements"][2]["values"]["points"].as_u64(), Some(ground));

    std::fs::write(&path, r#"{"type": "FeatureCollection", "features": [{"properties": {"kind": "area"}}]}"#).unwrap();
    let o = pointao(&["measure", ds.to_str().unwrap(), "--measurements", path.to_str().unwrap()], &[]);
    let e = one_line_failure(&o);
    assert!(e.contains("m.geojson") && e.contains("feature 0: no geometry"), "{e}");
}
