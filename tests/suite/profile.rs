//! `pointao profile`: the strip's points are every input point within half
//! the width of the segment (counted independently from the LAS input with
//! the `las` crate), CSV values are the input's exactly, filters hold, LAS
//! output holds the same points, and bad input is one line.

use crate::common;
use common::*;
use std::path::Path;

/// An input point as the `las` crate reads it.
#[derive(Debug, Clone, PartialEq)]
struct Pt {
    x: f64,
    y: f64,
    z: f64,
    class: u8,
    intensity: u16,
    ret: (u8, u8),
    gps: Option<f64>,
}

fn read(path: &Path) -> Vec<Pt> {
    let data = las::Reader::from_path(path).unwrap().read_all().unwrap();
    data.points()
        .map(|p| {
            let p = p.unwrap();
            Pt {
                x: p.x,
                y: p.y,
                z: p.z,
                class: u8::from(p.classification),
                intensity: p.intensity,
                ret: (p.return_number, p.number_of_returns),
                gps: p.gps_time,
            }
        })
        .collect()
}

/// The points in the strip, by the closed form: the projection's parameter
/// t in [0, 1] and the perpendicular distance |cross| / L at most w / 2.
fn in_strip(points: &[Pt], [x0, y0, x1, y1]: [f64; 4], width: f64) -> Vec<Pt> {
    let (ex, ey) = (x1 - x0, y1 - y0);
    let l2 = ex * ex + ey * ey;
    points
        .iter()
        .filter(|p| {
            let (dx, dy) = (p.x - x0, p.y - y0);
            let t = (dx * ex + dy * ey) / l2;
            let across = (dx * ey - dy * ex).abs() / l2.sqrt();
            (0.0..=1.0).contains(&t) && across <= width / 2.0
        })
        .cloned()
        .collect()
}

/// The CSV's rows as points, and its distance column.
fn read_csv(path: &Path) -> (Vec<Pt>, Vec<f64>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(pointao::survey::profile::CSV_HEADER));
    let (mut points, mut distances) = (Vec::new(), Vec::new());
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f.len(), 14, "{line}");
        let num = |i: usize| f[i].parse::<f64>().unwrap_or_else(|_| panic!("column {i} of {line}"));
        distances.push(num(0));
        points.push(Pt {
            x: num(3),
            y: num(4),
            z: num(2),
            class: f[5].parse().unwrap(),
            intensity: f[6].parse().unwrap(),
            ret: (f[7].parse().unwrap(), f[8].parse().unwrap()),
            gps: (!f[10].is_empty()).then(|| num(10)),
        });
    }
    (points, distances)
}

fn sorted(mut v: Vec<Pt>) -> Vec<Pt> {
    v.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)).then(a.z.total_cmp(&b.z)));
    v
}

fn line_arg(l: [f64; 4]) -> String {
    l.map(|v| v.to_string()).join(",")
}

/// Runs `profile` with `--json`; returns the summary.
fn profile(ds: &Path, line: [f64; 4], width: f64, out: &Path, extra: &[&str]) -> serde_json::Value {
    let (line, width) = (line_arg(line), width.to_string());
    let mut args = vec!["profile", ds.to_str().unwrap(), "--line", &line, "--width", &width];
    args.extend(["-o", out.to_str().unwrap(), "--json"]);
    args.extend(extra);
    let o = pointao(&args, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

fn autzen(dir: &Path) -> std::path::PathBuf {
    let ds = dir.join("autzen.octree");
    convert_to(&[data("autzen_trim.laz")], &ds, &small_opts());
    ds
}

/// Across autzen's corner to corner, not through any lattice point's edge case.
const AUTZEN_LINE: [f64; 4] = [636010.123, 848950.456, 637170.789, 849480.012];

#[test]
fn profile_csv_is_every_point_of_the_strip_with_the_inputs_exact_values() {
    let d = tmp();
    let ds = autzen(d.path());
    let input = read(&data("autzen_trim.laz"));
    let want = in_strip(&input, AUTZEN_LINE, 23.7);
    assert!(want.len() > 1000 && want.len() < input.len() / 4, "{} of {}", want.len(), input.len());
    let out = d.path().join("p.csv");
    let s = profile(&ds, AUTZEN_LINE, 23.7, &out, &[]);
    assert_eq!(s["points"].as_u64(), Some(want.len() as u64));
    let (got, distances) = read_csv(&out);
    assert_eq!(got.len(), want.len());
    assert!(distances.windows(2).all(|w| w[0] <= w[1]), "rows are sorted by distance");
    assert!(distances[0] >= 0.0 && *distances.last().unwrap() <= s["length"].as_f64().unwrap());
    // Bit for bit the input's coordinates and fields.
    assert!(sorted(got) == sorted(want.clone()), "the CSV's points are not the strip's");
    let z_min = want.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
    assert_eq!(s["z_min"].as_f64(), Some(z_min));
}

#[test]
fn profile_filters_hold_and_las_output_has_the_same_points() {
    let d = tmp();
    let ds = autzen(d.path());
    let input = read(&data("autzen_trim.laz"));
    let strip = in_strip(&input, AUTZEN_LINE, 40.0);
    let want: Vec<Pt> = strip.iter().filter(|p| p.class == 2 && p.ret.0 == 1).cloned().collect();
    assert!(!want.is_empty() && want.len() < strip.len(), "{} of {}", want.len(), strip.len());
    let filters = ["--classes", "2", "--returns", "first"];
    let csv = d.path().join("ground.csv");
    profile(&ds, AUTZEN_LINE, 40.0, &csv, &filters);
    let (got, _) = read_csv(&csv);
    assert!(sorted(got) == sorted(want.clone()));
    let las = d.path().join("ground.laz");
    let s = profile(&ds, AUTZEN_LINE, 40.0, &las, &filters);
    assert_eq!(s["points"].as_u64(), Some(want.len() as u64));
    assert!(sorted(read(&las)) == sorted(want), "the LAZ's points are not the strip's");
    // A clip box that takes half the strip.
    let clip = "636000,848900,0,636600,849600,1000";
    let half: Vec<Pt> = strip.iter().filter(|p| p.x <= 636600.0).cloned().collect();
    let s = profile(&ds, AUTZEN_LINE, 40.0, &d.path().join("half.csv"), &["--clip-box", clip]);
    assert_eq!(s["points"].as_u64(), Some(half.len() as u64));
    assert!(!half.is_empty() && half.len() < strip.len());
}

#[test]
fn profile_at_utm_offsets_keeps_lattice_coordinates_exact() {
    // A 0.5 m grid at (5e6, 5e6), 1 mm lattice.
    let d = tmp();
    let pts: Vec<[f64; 3]> = (0..120 * 120)
        .map(|i| [5e6 + f64::from(i % 120) * 0.5, 5e6 + f64::from(i / 120) * 0.5, 100.0 + f64::from(i % 7) * 0.001])
        .collect();
    let las = d.path().join("grid.las");
    write_las(&las, &pts, [0.001; 3], [5e6, 5e6, 0.0]);
    let ds = d.path().join("grid.octree");
    convert_to(std::slice::from_ref(&las), &ds, &small_opts());
    let line = [5e6 + 1.1, 5e6 + 2.3, 5e6 + 40.7, 5e6 + 51.9];
    let want = in_strip(&read(&las), line, 3.3);
    assert!(want.len() > 400, "{}", want.len());
    let out = d.path().join("grid.csv");
    profile(&ds, line, 3.3, &out, &[]);
    let (got, distances) = read_csv(&out);
    assert!(sorted(got.clone()) == sorted(want));
    let (ex, ey) = (line[2] - line[0], line[3] - line[1]);
    for (p, d) in got.iter().zip(&distances) {
        let along = ((p.x - line[0]) * ex + (p.y - line[1]) * ey) / ex.hypot(ey);
        assert!((d - along).abs() < 1e-9, "distance {d} of ({}, {}) is {along}", p.x, p.y);
    }
}

#[test]
fn profile_bad_lines_widths_suffixes_and_existing_outputs_are_one_line() {
    let d = tmp();
    let ds = autzen(d.path());
    let out = d.path().join("p.csv");
    let run = |line: &str, width: &str, out: &Path, extra: &[&str]| {
        let mut args = vec!["profile", ds.to_str().unwrap(), "--line", line, "--width", width, "-o"];
        args.push(out.to_str().unwrap());
        args.extend(extra);
        pointao(&args, &[])
    };
    for (line, width, needle) in [
        ("1,2,3", "5", "--line"),
        ("636100,849000,636100,849000", "5", "no length"),
        ("636100,849000,nan,849100", "5", "--line"),
        ("636100,849000,636200,849100", "0", "width"),
        ("636100,849000,636200,849100", "-2", "width"),
    ] {
        let e = one_line_failure(&run(line, width, &out, &[]));
        assert!(e.contains(needle), "{line} {width}: {e}");
        assert!(!out.exists(), "{line} {width}: no output on error");
    }
    let e = one_line_failure(&run("636100,849000,636200,849100", "5", &d.path().join("p.txt"), &[]));
    assert!(e.contains("p.txt") && e.contains(".csv"), "{e}");
    // An existing file stays without --force, and is replaced with it.
    std::fs::write(&out, "keep me").unwrap();
    let e = one_line_failure(&run("636100,849000,636200,849100", "5", &out, &[]));
    assert!(e.contains("--force"), "{e}");
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "keep me");
    assert!(run("636100,849000,636200,849100", "5", &out, &["--force"]).status.success());
    assert!(std::fs::read_to_string(&out).unwrap().starts_with("distance,"));
}

#[cfg(feature = "figures")]
#[test]
fn profile_png_is_a_side_view_in_the_class_colours() {
    let d = tmp();
    let ds = autzen(d.path());
    let out = d.path().join("p.png");
    let s = profile(&ds, AUTZEN_LINE, 23.7, &out, &[]);
    assert!(s["points"].as_u64().unwrap() > 1000);
    let img = image::open(&out).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (1600, 600));
    // Ground (class 2) points are drawn in the ground colour.
    let ground = pointao::stream::colour::class_color(2).to_le_bytes();
    let n = img.pixels().filter(|p| p.0 == [ground[0], ground[1], ground[2]]).count();
    assert!(n > 500, "{n} ground pixels");
    let small = d.path().join("small.png");
    let o = pointao(&["profile", ds.to_str().unwrap(), "--line", &line_arg(AUTZEN_LINE), "--width", "5"], &[]);
    assert!(!o.status.success(), "-o is required");
    let o = pointao(
        &["profile", ds.to_str().unwrap(), "--line", &line_arg(AUTZEN_LINE), "--width", "5", "--size", "100x50"],
        &[Path::new("-o"), &small],
    );
    let e = one_line_failure(&o);
    assert!(e.contains("too small") && !small.exists(), "{e}");
}
