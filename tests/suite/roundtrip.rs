//! Real LAS/LAZ files: convert, export, and compare every point with the input.

use crate::common;
use common::*;
use pointao::dataset::Dataset;

#[test]
fn every_manifest_file_round_trips_exactly() {
    let dir = tmp();
    let rows = manifest();
    let mut formats = std::collections::BTreeSet::new();
    for row in &rows {
        let input = data(&row.file);
        let name = row.file.replace('/', "_");
        let out = dir.path().join(format!("{name}.octree"));
        let report = convert_to(std::slice::from_ref(&input), &out, &small_opts());
        assert_eq!(report.points, row.points, "{}", row.file);

        // Counts and tight bounds agree with the independent reader.
        let info = serde_json::to_value(pointao::info::info(&out).unwrap()).unwrap();
        assert_eq!(info["points"].as_u64(), Some(row.points));
        let file_info = serde_json::to_value(pointao::info::info(&input).unwrap()).unwrap();
        assert_eq!(file_info["points"].as_u64(), Some(row.points));
        assert_eq!(file_info["point_format"].as_u64(), Some(u64::from(row.point_format)));
        for (key, want) in [("min", row.min), ("max", row.max)] {
            for v in [&info["bounds"][key], &file_info["bounds"][key]] {
                for a in 0..3 {
                    let got = v[a].as_f64().unwrap();
                    assert!((got - want[a]).abs() <= 0.006, "{} {key}[{a}]: {got} vs {}", row.file, want[a]);
                }
            }
        }

        // Export and compare every record (same scale and offset, so raw integers compare).
        let ds = Dataset::open(&out).unwrap();
        for ext in ["las", "laz"] {
            let exported = dir.path().join(format!("{name}.{ext}"));
            assert_export_equals_input(&ds, &input, &exported, row.points, &format!("{} ({ext})", row.file));
            let h_in = las::Reader::from_path(&input).unwrap().header().clone();
            let h_out = las::Reader::from_path(&exported).unwrap().header().clone();
            assert_eq!(h_in.transforms(), h_out.transforms());
            assert_eq!(h_in.point_format().to_u8().unwrap(), h_out.point_format().to_u8().unwrap());
            assert_eq!(h_in.has_crs_vlrs(), h_out.has_crs_vlrs(), "{}: CRS VLRs carried", row.file);
            assert_header_fields_kept(&row.file, &h_in, &h_out);
        }
        formats.insert(row.point_format);
    }
    assert_eq!(formats.len(), 11, "all point formats 0–10 are covered: {formats:?}");
}

/// The header fields that carry meaning survive convert and export: global
/// encoding, file source ID, GUID, system identifier, creation date (today's
/// when the input has none); the generating software is pointao.
fn assert_header_fields_kept(file: &str, h_in: &las::Header, h_out: &las::Header) {
    assert_eq!(h_in.gps_time_type(), h_out.gps_time_type(), "{file}: GPS time type");
    assert_eq!(h_in.has_synthetic_return_numbers(), h_out.has_synthetic_return_numbers(), "{file}: synthetic returns");
    if h_in.version() >= las::Version::new(1, 4) {
        assert_eq!(h_in.has_wkt_crs(), h_out.has_wkt_crs(), "{file}: WKT bit");
    }
    assert_eq!(h_in.file_source_id(), h_out.file_source_id(), "{file}: file source ID");
    assert_eq!(h_in.guid(), h_out.guid(), "{file}: GUID");
    assert_eq!(h_in.system_identifier(), h_out.system_identifier(), "{file}: system identifier");
    match h_in.date() {
        Some(d) => assert_eq!(h_out.date(), Some(d), "{file}: creation date"),
        None => {
            let today = chrono::Utc::now().date_naive();
            assert!(h_out.date().is_some_and(|d| (today - d).num_days().abs() <= 1), "{file}: today's date");
        }
    }
    assert!(h_out.generating_software().starts_with("pointao"), "{file}: {}", h_out.generating_software());
}

#[test]
fn dropping_attributes_reads_no_other_blocks() {
    let dir = tmp();
    let out = dir.path().join("i.octree");
    let opts = pointao::convert::ConvertOptions {
        attributes: Some(vec![pointao::dataset::AttributeKind::Intensity]),
        // Uncompressed (format version 2), so the size on disk shows which attributes are stored.
        compression: false,
        ..small_opts()
    };
    convert_to(&[data("extrabytes.las")], &out, &opts);
    let ds = Dataset::open(&out).unwrap();
    let names: Vec<&str> = ds.metadata.attributes.iter().map(|a| a.name.name()).collect();
    assert_eq!(names, ["position", "intensity"]);
    assert_eq!(ds.metadata.octree_bytes, 1065 * (12 + 2));
    // Export keeps positions and intensity and zeroes the rest.
    let las_out = dir.path().join("i.las");
    pointao::dataset::export(&ds, &las_out, &Default::default(), false).unwrap();
    let mut a: Vec<_> = points_of(&data("extrabytes.las")).into_iter().map(|(p, r)| (p, r[..2].to_vec())).collect();
    let mut b: Vec<_> = points_of(&las_out).into_iter().map(|(p, r)| (p, r[..2].to_vec())).collect();
    a.sort();
    b.sort();
    assert_eq!(a, b);
    assert!(points_of(&las_out).iter().all(|(_, r)| r[2..].iter().all(|&x| x == 0)));
}

#[test]
fn extra_bytes_and_crs_are_kept_in_metadata() {
    let dir = tmp();
    let out = dir.path().join("eb.octree");
    convert_to(&[data("extrabytes.las")], &out, &small_opts());
    let ds = Dataset::open(&out).unwrap();
    assert!(ds.metadata.extra_bytes > 0);
    assert!(ds.metadata.attributes.iter().any(|a| a.name == pointao::dataset::AttributeKind::ExtraBytes));
    assert!(ds.metadata.vlrs.iter().any(|v| v.user_id == "LASF_Spec" && v.record_id == 4));

    let out = dir.path().join("crs.octree");
    convert_to(&[data("autzen_trim.laz")], &out, &small_opts());
    let ds = Dataset::open(&out).unwrap();
    assert!(ds.metadata.crs.is_some(), "autzen has a CRS VLR");
}

#[test]
fn bbox_and_level_filters_select_subsets() {
    let dir = tmp();
    let out = dir.path().join("a.octree");
    convert_to(&[data("autzen_trim.laz")], &out, &small_opts());
    let ds = Dataset::open(&out).unwrap();
    let (lo, hi) = ([636500.0, 849000.0, 0.0], [636800.0, 849300.0, 1000.0]);
    let f = pointao::dataset::ExportFilter {
        points: pointao::dataset::PointFilter {
            clip: Some(pointao::dataset::ClipBox { min: lo, max: hi, outside: false }),
            ..Default::default()
        },
        max_level: None,
        region: None,
    };
    let o = dir.path().join("box.las");
    let s = pointao::dataset::export(&ds, &o, &f, false).unwrap();
    let want = world_points(&data("autzen_trim.laz"), 0.01)
        .iter()
        .filter(|(p, _)| (0..3).all(|a| p[a] as f64 * 0.01 >= lo[a] - 1e-9 && p[a] as f64 * 0.01 <= hi[a] + 1e-9))
        .count() as u64;
    assert_eq!(s.points, want);
    assert!(want > 1000 && want < 110_000);

    let o = dir.path().join("top.las");
    let f = pointao::dataset::ExportFilter { points: Default::default(), max_level: Some(1), region: None };
    let s = pointao::dataset::export(&ds, &o, &f, false).unwrap();
    let top: u64 = ds.nodes.iter().filter(|n| n.key.level <= 1).map(|n| u64::from(n.points)).sum();
    assert_eq!(s.points, top);
    assert!(top < 110_000);
}
