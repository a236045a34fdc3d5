//! The survey tools' exactness: filters keep exactly the points an
//! independent reader's test keeps, a pick returns an input point of the
//! right surface at UTM-sized offsets, and the GPU filters draw only what
//! passes without uploading again.

use crate::common::{self, bin, data, tmp};
use glam::DVec3;
use pointao::camera::Camera;
use pointao::dataset::{ClassSet, ClipBox, PointFilter, ReturnFilter};
use pointao::render::filter::FrameFilter;
use pointao::render::{FrameParams, Renderer, SplatMode};
use pointao::stream::{Session, SessionOptions};
use std::collections::HashMap;
use std::path::Path;
use std::process::Command;

/// Every point of a LAS/LAZ file, its fields read from the raw records as
/// the LAS 1.4 specification lays them out (the `las` crate's `Point` turns
/// class 12 into an overlap flag): (x, y, z, class, return number, number of returns).
fn las_points(path: &Path) -> Vec<([f64; 3], u8, u8, u8)> {
    let mut reader = las::Reader::from_path(path).unwrap();
    let t = *reader.header().transforms();
    let extended = reader.header().point_format().is_extended;
    let data = reader.read_all().unwrap();
    data.raw_bytes()
        .chunks_exact(data.record_len())
        .map(|r| {
            let i32_at = |o: usize| i32::from_le_bytes(r[o..o + 4].try_into().unwrap());
            let xyz = [t.x.direct(i32_at(0)), t.y.direct(i32_at(4)), t.z.direct(i32_at(8))];
            if extended {
                (xyz, r[16], r[14] & 0x0f, r[14] >> 4)
            } else {
                (xyz, r[15] & 0x1f, r[14] & 0x07, (r[14] >> 3) & 0x07)
            }
        })
        .collect()
}

fn sorted_xyz(points: impl IntoIterator<Item = [f64; 3]>) -> Vec<[u64; 3]> {
    let mut v: Vec<[u64; 3]> = points.into_iter().map(|p| p.map(f64::to_bits)).collect();
    v.sort();
    v
}

/// `export --clip-box --classes --returns` writes exactly the points the
/// `las` crate's view of the input keeps under the same test, on real scans.
#[test]
fn export_filters_keep_what_an_independent_reader_keeps() {
    let dir = tmp();
    for (file, classes, returns) in [
        ("autzen_trim.laz", "2", None),
        ("formats/pt6_v0.las", "0-11", Some("first")),
        ("32-1-472-150-76.laz", "1,2,9", Some("last")),
    ] {
        let input = data(file);
        let points = las_points(&input);
        let ds = dir.path().join(format!("{}.ds", file.replace('/', "_")));
        common::convert_to(std::slice::from_ref(&input), &ds, &common::small_opts());
        // A box over the middle of the points (10th to 90th percentile a
        // side: one scan has a far outlier), its faces between lattice steps (no ties).
        let percentile = |a: usize, q: f64| {
            let mut v: Vec<f64> = points.iter().map(|(p, ..)| p[a]).collect();
            v.sort_by(f64::total_cmp);
            v[((v.len() - 1) as f64 * q) as usize]
        };
        let bmin: [f64; 3] = std::array::from_fn(|a| percentile(a, 0.1) + 1e-5);
        let bmax: [f64; 3] = std::array::from_fn(|a| percentile(a, 0.9) + 1e-5);
        let set = |s: &str| {
            let mut c = ClassSet::NONE;
            for part in s.split(',') {
                let (a, b) = part.split_once('-').unwrap_or((part, part));
                (a.parse::<u8>().unwrap()..=b.parse::<u8>().unwrap()).for_each(|k| c.insert(k));
            }
            c
        };
        let classes_set = set(classes);
        let rule = returns.map(|r| ReturnFilter::parse(r).unwrap());
        for outside in [false, true] {
            let keep = |p: &[f64; 3], c: u8, n: u8, of: u8| {
                let inside = (0..3).all(|a| p[a] >= bmin[a] && p[a] <= bmax[a]);
                inside != outside && classes_set.contains(c) && rule.is_none_or(|r| r.keeps(n, of))
            };
            let want = sorted_xyz(points.iter().filter(|(p, c, n, of)| keep(p, *c, *n, *of)).map(|(p, ..)| *p));
            assert!(!want.is_empty(), "{file} (outside {outside}): the test keeps some points");
            assert!(want.len() < points.len(), "{file}: the test drops some points");
            let out = dir.path().join(format!("{}_{outside}.las", file.replace('/', "_")));
            let bbox = format!("{},{},{},{},{},{}", bmin[0], bmin[1], bmin[2], bmax[0], bmax[1], bmax[2]);
            let mut args = vec![
                "export",
                ds.to_str().unwrap(),
                "-o",
                out.to_str().unwrap(),
                "--clip-box",
                &bbox,
                "--classes",
                classes,
            ];
            if outside {
                args.push("--clip-outside");
            }
            if let Some(r) = returns {
                args.extend(["--returns", r]);
            }
            let o = Command::new(bin()).args(&args).output().unwrap();
            assert!(o.status.success(), "{file}: {}", String::from_utf8_lossy(&o.stderr));
            let got = sorted_xyz(las_points(&out).into_iter().map(|(p, ..)| p));
            assert_eq!(got.len(), want.len(), "{file} (outside {outside}): exported count");
            assert_eq!(got, want, "{file} (outside {outside}): exported coordinates");
        }
    }
}

/// Ground (class 2, z = 100) on a 0.5 m grid over 40 × 40 m and a roof
/// (class 6, z = 110) over its middle 10 × 10 m, at (5e6, 5e6): the input points by position.
fn write_ground_and_roof(path: &Path) -> HashMap<[u64; 3], u8> {
    const O: f64 = 5e6;
    let mut builder = las::Builder::from((1, 2));
    builder.point_format = las::point::Format::new(1).unwrap();
    let t = |offset| las::Transform { scale: 0.001, offset };
    builder.transforms = las::Vector { x: t(O), y: t(O), z: t(0.0) };
    let mut w = las::Writer::from_path(path, builder.into_header().unwrap()).unwrap();
    let mut points = HashMap::new();
    let mut put = |x: f64, y: f64, z: f64, class: u8| {
        let p = las::Point {
            x,
            y,
            z,
            classification: las::point::Classification::new(class).unwrap(),
            return_number: 1,
            number_of_returns: 1,
            gps_time: Some(0.0),
            ..Default::default()
        };
        w.write_point(p).unwrap();
        points.insert([x, y, z].map(f64::to_bits), class);
    };
    for i in 0..=80 {
        for j in 0..=80 {
            put(O + f64::from(i) * 0.5 - 20.0, O + f64::from(j) * 0.5 - 20.0, 100.0, 2);
        }
    }
    for i in 0..=40 {
        for j in 0..=40 {
            put(O + f64::from(i) * 0.25 - 5.0, O + f64::from(j) * 0.25 - 5.0, 110.0, 6);
        }
    }
    w.close().unwrap();
    points
}

fn pick_json(ds: &Path, extra: &[&str], pixel: &str) -> serde_json::Value {
    let mut args = vec![
        "pick",
        ds.to_str().unwrap(),
        "--eye",
        "5000000,4999970,140",
        "--target",
        "5000000,5000000,110",
        "--size",
        "320x240",
        "--pixel",
        pixel,
        "--json",
    ];
    args.extend(extra);
    let o = Command::new(bin()).args(&args).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// A pick returns an input point exactly (its f64 coordinates, to the bit),
/// on the nearer surface, at 5e6 m; nothing where nothing is drawn; and it
/// honours the class and clip filters.
#[test]
fn picks_return_input_points_of_the_right_surface_at_utm_offsets() {
    let dir = tmp();
    let las = dir.path().join("roof.las");
    let input = write_ground_and_roof(&las);
    let ds = dir.path().join("roof.ds");
    common::convert_to(&[las], &ds, &common::small_opts());
    let xyz = |v: &serde_json::Value| -> [f64; 3] { ["x", "y", "z"].map(|k| v["point"][k].as_f64().unwrap()) };
    let is_input = |p: [f64; 3]| input.get(&p.map(f64::to_bits)).copied();

    // The centre of the view is on the roof.
    let centre = pick_json(&ds, &[], "160,120");
    let p = xyz(&centre);
    assert_eq!(is_input(p), Some(6), "centre pick {p:?} is a roof point of the input");
    assert_eq!(centre["point"]["classification"], 6);
    assert!((p[0] - 5e6).abs() < 1.0 && (p[1] - 5e6).abs() < 1.0, "near the view's centre: {p:?}");
    // Near the frame's bottom edge the ground is in view, in front of the roof.
    for pixel in ["100,235", "220,235"] {
        let v = pick_json(&ds, &[], pixel);
        let p = xyz(&v);
        assert_eq!(is_input(p), Some(2), "{pixel}: {p:?} is a ground point of the input");
        assert_eq!(p[2], 100.0);
    }
    // The top corners look past the scan's end: nothing is drawn there.
    assert_eq!(pick_json(&ds, &[], "0,0")["point"], serde_json::Value::Null);
    // Filtered to the ground, or clipped below the roof, the centre picks the
    // ground behind it, where the centre's ray (down 45°) meets z = 100: 10 m past the roof's centre.
    for extra in [&["--classes", "2"][..], &["--clip-box", "4999000,4999000,0,5001000,5001000,105"]] {
        let v = pick_json(&ds, extra, "160,120");
        let p = xyz(&v);
        assert_eq!(is_input(p), Some(2), "{extra:?}: {p:?} is a ground point");
        assert!((p[0] - 5e6).abs() < 1.0 && (p[1] - 5e6 - 10.0).abs() < 1.0, "{extra:?}: behind the roof: {p:?}");
    }
}

/// The GPU filters on both splat paths: with only the roof's class, only
/// roof-coloured pixels are drawn, and changing the filter of a converged
/// view uploads nothing.
#[test]
fn gpu_filters_draw_only_what_passes_and_upload_nothing() {
    let dir = tmp();
    let las = dir.path().join("roof.las");
    write_ground_and_roof(&las);
    let ds = dir.path().join("roof.ds");
    common::convert_to(&[las], &ds, &common::small_opts());
    let ctx = common::gpu_context();
    let options = SessionOptions {
        color: pointao::stream::ColorMode::Classification.into(),
        tags: true,
        min_node_px: 1.0,
        ..SessionOptions::default()
    };
    let mut session = Session::open(&ds, options).unwrap();
    let camera = Camera::new(DVec3::new(5e6, 4_999_960.0, 140.0), DVec3::new(5e6, 5e6, 100.0), 60.0);
    let (w, h) = (160, 120);
    let mut renderer = Renderer::new(ctx, w, h);
    let roof = pointao::stream::colour::class_color(6).to_le_bytes();
    let ground = pointao::stream::colour::class_color(2).to_le_bytes();
    for splat in [SplatMode::Compute, SplatMode::Quad] {
        let base = FrameParams { blend: false, fill: false, ..FrameParams::new(&camera, w, h).with_splat(splat) };
        session.converge(ctx, &mut renderer, &camera, &base).unwrap();
        let count = |img: &image::RgbaImage, c: [u8; 4]| img.pixels().filter(|p| p.0[..3] == c[..3]).count();
        let all = renderer.read_color(ctx).unwrap();
        assert!(count(&all, roof) > 100 && count(&all, ground) > 100, "{splat:?}: both surfaces drawn");
        for (filter, kept, dropped) in [
            (PointFilter { classes: Some(ClassSet::of([6])), ..Default::default() }, roof, ground),
            (
                PointFilter {
                    clip: Some(ClipBox { min: [4.9e6, 4.9e6, 0.0], max: [5.1e6, 5.1e6, 105.0], outside: false }),
                    ..Default::default()
                },
                ground,
                roof,
            ),
            (PointFilter { returns: Some(ReturnFilter::Number(2)), ..Default::default() }, [0; 4], roof),
        ] {
            let params = FrameParams { filter: FrameFilter::new(&filter, camera.eye), ..base };
            let stats = session.frame(ctx, &mut renderer, &camera, &params, true).unwrap();
            assert_eq!(stats.points_uploaded, 0, "{splat:?} {filter:?}: a filter change uploads nothing");
            let img = renderer.read_color(ctx).unwrap();
            assert_eq!(count(&img, dropped), 0, "{splat:?} {filter:?}: a dropped point is drawn");
            if kept != [0; 4] {
                assert!(count(&img, kept) > 100, "{splat:?} {filter:?}: the kept points are drawn");
            } else {
                assert!(img.pixels().all(|p| p.0[..3] == [0, 0, 0]), "{splat:?}: no second returns, nothing drawn");
            }
        }
    }
}
