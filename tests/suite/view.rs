//! The interactive viewer, run for real: the `pointao view` binary under
//! Xvfb on the CPU adapter (lavapipe), a scripted fly-through of a small
//! scan whose last, converged frame is saved as PNG.
//!
//! Needs `xvfb-run` (Debian: `apt-get install xvfb mesa-vulkan-drivers
//! libvulkan1 xauth`); without it the test fails and says so, it never skips.

use crate::common;
use common::*;
use pointao::convert::ConvertOptions;
use std::ffi::OsStr;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus};
use std::time::{Duration, Instant};

/// A converted synthetic scan of about 50k points.
fn dataset(dir: &Path) -> PathBuf {
    let las = dir.join("scene.las");
    let config = pointao::synth::SynthConfig { points: 50_000, seed: 1, ..Default::default() };
    pointao::synth::write_scene(&las, &config, &mut |_| {}).unwrap();
    let out = dir.join("scene.octree");
    convert_to(&[las], &out, &ConvertOptions::default());
    out
}

/// Longest a viewer run may take before the test kills it and fails.
const LIMIT: Duration = Duration::from_secs(120);

/// `xvfb-run -a pointao <args>`, on X11 only (no Wayland even if the caller
/// has one); (exit status, stderr). Killed with its X server past [`LIMIT`].
fn under_xvfb(dir: &Path, args: &[&OsStr]) -> (ExitStatus, String) {
    if let Err(e) = Command::new("xvfb-run").arg("--help").output() {
        panic!(
            "xvfb-run is needed to test the viewer without a display ({e}): install it \
             (Debian: apt-get install xvfb xauth mesa-vulkan-drivers libvulkan1)"
        );
    }
    let log = dir.join("xvfb-run.log");
    let mut child = Command::new("xvfb-run")
        .arg("-a")
        .arg(bin())
        .args(args)
        .env_remove("WAYLAND_DISPLAY")
        .stdout(std::fs::File::create(dir.join("xvfb-run.out")).unwrap())
        .stderr(std::fs::File::create(&log).unwrap())
        .process_group(0)
        .spawn()
        .expect("start xvfb-run");
    let started = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if started.elapsed() > LIMIT {
            // The whole group: xvfb-run, Xvfb and pointao.
            let _ = Command::new("kill").arg("-KILL").arg(format!("-{}", child.id())).status();
            let _ = child.wait();
            let stderr = std::fs::read_to_string(&log).unwrap_or_default();
            panic!("pointao view did not finish within {LIMIT:?}:\n{stderr}");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    (status, std::fs::read_to_string(&log).unwrap_or_default())
}

#[test]
fn scripted_flythrough_under_xvfb_saves_the_converged_scan() {
    let dir = tmp();
    let ds = dataset(dir.path());
    let png = dir.path().join("view.png");
    let started = Instant::now();
    let (status, stderr) = under_xvfb(
        dir.path(),
        &[
            "view".as_ref(),
            ds.as_os_str(),
            "--frames".as_ref(),
            "5".as_ref(),
            "--screenshot".as_ref(),
            png.as_os_str(),
            "--size".as_ref(),
            "320x240".as_ref(),
        ],
    );
    let elapsed = started.elapsed();
    assert!(status.success(), "pointao view failed ({status}):\n{stderr}");

    let image = image::open(&png).unwrap_or_else(|e| panic!("{}: {e}\n{stderr}", png.display())).to_rgba8();
    assert_eq!(image.dimensions(), (320, 240), "the screenshot has the requested size");
    // The background is black; the scan (terrain, river, buildings) covers most of the frame.
    let background = image::Rgba([0, 0, 0, 255]);
    let covered = image.pixels().filter(|p| **p != background).count();
    let fraction = covered as f64 / f64::from(320 * 240);
    eprintln!(
        "pointao view: 5 frames in {:.1} s, {:.0} % of the pixels show the scan",
        elapsed.as_secs_f64(),
        fraction * 100.0
    );
    assert!(fraction > 0.3, "only {:.0} % of the pixels show the scan", fraction * 100.0);
}

#[test]
fn view_of_a_missing_dataset_fails_naming_it() {
    let dir = tmp();
    let missing = dir.path().join("no-such.octree");
    let out = Command::new(bin())
        .arg("view")
        .arg(&missing)
        .args(["--frames", "1"])
        .env("DISPLAY", ":0")
        .output()
        .expect("run pointao");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("no-such.octree"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn view_without_a_display_says_so() {
    let dir = tmp();
    let ds = dataset(dir.path());
    let out = Command::new(bin())
        .arg("view")
        .arg(&ds)
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .expect("run pointao");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("no display") && stderr.contains("xvfb-run"), "{stderr}");
}

/// A scripted session under Xvfb places a distance measurement by two clicks
/// (replayed through the viewer's click handler on the converged frame) and
/// saves it as GeoJSON: both vertices are input points, bit for bit, the
/// saved length is their f64 distance, and `pointao measure` reads it back.
#[test]
fn a_scripted_distance_measurement_saves_exact_geojson() {
    let dir = tmp();
    let ds = dataset(dir.path());
    let input: std::collections::HashSet<[u64; 3]> = {
        let data = las::Reader::from_path(dir.path().join("scene.las")).unwrap().read_all().unwrap();
        data.points().map(|p| p.unwrap()).map(|p| [p.x, p.y, p.z].map(f64::to_bits)).collect()
    };
    let ds_meta = pointao::dataset::Dataset::open(&ds).unwrap().metadata;
    let b = ds_meta.bounds.unwrap();
    let centre: [f64; 3] = std::array::from_fn(|a| 0.5 * (b.min[a] + b.max[a]));
    let path = dir.path().join("path.json");
    let eye = [centre[0], b.min[1] - 0.3 * (b.max[1] - b.min[1]), b.max[2] + 0.6 * (b.max[0] - b.min[0])];
    std::fs::write(&path, serde_json::json!({"fov": 60, "keyframes": [{"eye": eye, "target": centre}]}).to_string())
        .unwrap();
    let geojson = dir.path().join("survey.geojson");
    let (status, stderr) = under_xvfb(
        dir.path(),
        &[
            "view".as_ref(),
            ds.as_os_str(),
            "--frames".as_ref(),
            "2".as_ref(),
            "--path".as_ref(),
            path.as_os_str(),
            "--size".as_ref(),
            "320x240".as_ref(),
            "--tool".as_ref(),
            "distance".as_ref(),
            "--click".as_ref(),
            "120,150".as_ref(),
            "--click".as_ref(),
            "220,170".as_ref(),
            "--measurements".as_ref(),
            geojson.as_os_str(),
        ],
    );
    assert!(status.success(), "pointao view failed ({status}):\n{stderr}");
    let file = pointao::survey::geojson::load(&geojson).unwrap_or_else(|e| panic!("{e}\n{stderr}"));
    assert_eq!(file.measurements.len(), 1, "one distance measurement: {:?}", file.measurements);
    let m = &file.measurements[0];
    assert_eq!(m.kind, pointao::survey::measure::Kind::Distance);
    assert_eq!(m.vertices.len(), 2);
    for v in &m.vertices {
        assert!(input.contains(&v.map(f64::to_bits)), "vertex {v:?} is an input point");
    }
    let (a, c) = (glam::DVec3::from(m.vertices[0]), glam::DVec3::from(m.vertices[1]));
    assert!((a - c).length() > 1.0, "two different points: {a:?} {c:?}");
    let text = std::fs::read_to_string(&geojson).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let saved = v.to_string();
    assert!(saved.contains(&format!("{}", (a - c).length())), "the saved length is the f64 distance: {saved}");
    let o = Command::new(bin())
        .args(["measure", ds.to_str().unwrap(), "--measurements", geojson.to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
