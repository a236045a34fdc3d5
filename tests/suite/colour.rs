//! Colour modes against an independent reading of the points: every scalar
//! mode's colours on a real scan, the density estimate on a scene of known
//! density, and `render --legend`'s pixels.

use crate::common::{convert_to, data, manifest, pointao, small_opts, tmp, write_las};
use pointao::dataset::Dataset;
use pointao::stream::decode::decode;
use pointao::stream::{ColorMode, ColorRange, ColorScale, ColorSpec, Ramp};
use std::collections::HashMap;

/// (lattice position at 0.01) → (intensity, return number, source id, gps time, z) as the las crate reads them.
fn las_values(path: &std::path::Path) -> HashMap<[i64; 3], (u16, u8, u16, f64, f64)> {
    let data = las::Reader::from_path(path).unwrap().read_all().unwrap();
    data.points()
        .map(|p| {
            let p = p.unwrap();
            let key = [(p.x / 0.01).round() as i64, (p.y / 0.01).round() as i64, (p.z / 0.01).round() as i64];
            (key, (p.intensity, p.return_number, p.point_source_id, p.gps_time.unwrap(), p.z))
        })
        .collect()
}

/// Each scalar mode's colour of every point of a converted real scan
/// (simple.las, point format 3; a format 6 file, whose returns take 4 bits)
/// is its ramp at the value the las crate reads for that point, over the
/// dataset's range (z: the bounds laspy reports), or over a `--range`,
/// clamped at its ends.
#[test]
fn scalar_modes_colour_a_real_scan_by_its_values() {
    for file in ["simple.las", "formats/pt6_v0.las"] {
        scalar_modes_colour_by_values(file);
    }
}

fn scalar_modes_colour_by_values(file: &str) {
    let dir = tmp();
    let src = data(file);
    convert_to(std::slice::from_ref(&src), &dir.path().join("ds"), &small_opts());
    let ds = Dataset::open(&dir.path().join("ds")).unwrap();
    let scale = ColorScale::for_dataset(&ds);
    let row = manifest().into_iter().find(|r| r.file == file).unwrap();
    let z = scale.ranges.elevation;
    assert!(
        (z.lo - row.min[2]).abs() < 0.006 && (z.hi - row.max[2]).abs() < 0.006,
        "{z:?} vs laspy {row:?}",
        row = (row.min, row.max)
    );
    let want = las_values(&src);
    let t = scale.ranges.gps_time;
    let narrow = ColorRange::new(t.lo + (t.hi - t.lo) / 3.0, t.lo + (t.hi - t.lo) * 2.0 / 3.0).unwrap();
    let specs = [
        ColorSpec::from(ColorMode::Intensity),
        ColorSpec::from(ColorMode::Elevation),
        ColorSpec { mode: ColorMode::ReturnNumber, ramp: Some(Ramp::Turbo), range: None },
        ColorSpec::from(ColorMode::SourceId),
        ColorSpec::from(ColorMode::GpsTime),
        ColorSpec { mode: ColorMode::GpsTime, ramp: Some(Ramp::Grey), range: Some(narrow) },
    ];
    for spec in specs {
        let range = scale.range(&spec, &ds);
        let (mut seen, mut colours) = (0, std::collections::HashSet::new());
        for n in &ds.nodes {
            let node = decode(&ds, n.key, spec, &scale, false).unwrap();
            // Exact positions: pt6_v0.las's header bounds make a cube of 2,700 km, past f32's centimetres.
            let exact = ds.world_positions(n).unwrap();
            for ((p, c), drawn) in exact.iter().zip(&node.colors).zip(&node.positions) {
                let at: [i64; 3] = std::array::from_fn(|a| (p[a] / 0.01).round() as i64);
                let (intensity, ret, source, gps, z) =
                    *want.get(&at).unwrap_or_else(|| panic!("{file}: {at:?} is no point of the las crate's reading"));
                let expected = match spec.mode {
                    ColorMode::Intensity => spec.ramp().rgba(range.t(f64::from(intensity)).sqrt()),
                    // The height the GPU draws (f32 from the node's corner: 6 cm steps 1,000 km from that corner).
                    ColorMode::Elevation => {
                        let drawn_z = node.origin.z + f64::from(drawn[2]);
                        assert!((drawn_z - z).abs() < 0.07, "{file}: z {z} drawn at {drawn_z}");
                        spec.ramp().rgba(range.t(drawn_z))
                    }
                    ColorMode::ReturnNumber => spec.ramp().rgba(range.t(f64::from(ret))),
                    ColorMode::SourceId => spec.ramp().rgba(range.t(f64::from(source))),
                    _ => spec.ramp().rgba(range.t(gps)),
                };
                assert_eq!(*c, expected, "{file}: {spec:?} at {at:?}");
                assert_eq!(c >> 24, 0xff, "opaque");
                colours.insert(*c);
                seen += 1;
            }
        }
        assert_eq!(seen, want.len(), "{spec:?}: every point decoded");
        assert!(colours.len() > 1, "{file}: {spec:?}: the ramp spans the data ({range:?})");
        if spec.range == Some(narrow) {
            // Times either side of the middle third take the ramp's end colours.
            assert!(colours.contains(&Ramp::Grey.rgba(0.0)) && colours.contains(&Ramp::Grey.rgba(1.0)), "clamped");
        }
    }
}

/// A grid of 16 points per m² (0.25 m apart, on a 1:20 slope so the
/// surface crosses octree cells in z), converted: every point's density is
/// 16 within 5%, as the estimator's doc says of a scan uniform at its scale.
#[test]
fn density_of_a_uniform_grid_is_its_points_per_m2() {
    let dir = tmp();
    let las = dir.path().join("grid.las");
    // 65.25 m × 65.25 m: the octree cube (65.536 m, a power of two of 1 mm steps) is 99.6% covered.
    let n = 262;
    let points: Vec<[f64; 3]> = (0..n * n)
        .map(|i| {
            let (x, y) = (f64::from(i % n) * 0.25 + 0.125, f64::from(i / n) * 0.25 + 0.125);
            [1000.0 + x, 2000.0 + y, 50.0 + x * 0.05]
        })
        .collect();
    write_las(&las, &points, [0.001; 3], [0.0; 3]);
    let opts = pointao::convert::ConvertOptions { max_leaf_points: 2_000, threads: 2, ..Default::default() };
    convert_to(&[las], &dir.path().join("ds"), &opts);
    // Paged, as a session opens it: the index reads the whole hierarchy.
    let ds = Dataset::open_paged(&dir.path().join("ds")).unwrap();
    let scale = ColorScale::for_dataset(&ds);
    let index = scale.density(&ds);
    let grid = &ds.metadata.grid;
    let mut densities = Vec::new();
    for n in ds.loaded_nodes() {
        let node = decode(&ds, n.key, ColorMode::Density, &scale, false).unwrap();
        for p in &node.positions {
            densities.push(index.at(n.key, node.origin + glam::DVec3::from(p.map(f64::from)), grid));
        }
    }
    assert_eq!(densities.len(), points.len());
    densities.sort_by(f64::total_cmp);
    let (lo, median, hi) = (densities[0], densities[densities.len() / 2], densities[densities.len() - 1]);
    eprintln!("density of a 16 pts/m² grid: min {lo:.2}, median {median:.2}, max {hi:.2}; range {:?}", index.range);
    assert!((median - 16.0).abs() < 0.8, "median {median}");
    assert!(lo > 16.0 * 0.95 && hi < 16.0 * 1.05, "{lo}..{hi}");
}

/// `render --legend` changes pixels only in the legend's corner, and some there.
#[test]
fn render_legend_changes_only_its_corner() {
    let dir = tmp();
    let ds = dir.path().join("ds");
    convert_to(&[data("simple.las")], &ds, &small_opts());
    let plain = dir.path().join("plain.png");
    let legend = dir.path().join("legend.png");
    let args = ["render", "--size", "320x200", "--color", "gps-time", "--shading", "none"];
    for (out, extra) in [(&plain, None), (&legend, Some("--legend"))] {
        let mut a: Vec<&str> = args.to_vec();
        a.extend(extra);
        a.push("-o");
        let o = pointao(&a, &[out, &ds]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let (a, b) = (image::open(&plain).unwrap().to_rgba8(), image::open(&legend).unwrap().to_rgba8());
    let opened = Dataset::open(&ds).unwrap();
    let scale = ColorScale::for_dataset(&opened);
    let spec = ColorSpec::from(ColorMode::GpsTime);
    let l = scale.legend(&spec, &opened, &[0; 256], "").unwrap();
    let (x0, y0, w, h) = pointao::stream::colour_legend::legend_rect(&l, 320, 200).unwrap();
    let mut inside = 0;
    for (x, y, p) in b.enumerate_pixels() {
        if p != a.get_pixel(x, y) {
            assert!(x >= x0 && x < x0 + w && y >= y0 && y < y0 + h, "({x}, {y}) changed outside the legend");
            inside += 1;
        }
    }
    assert!(inside > (w * h / 2) as usize, "{inside} pixels of the legend drawn");
}
