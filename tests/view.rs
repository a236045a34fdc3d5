//! The interactive viewer, run for real: the `pointao view` binary under
//! Xvfb on the CPU adapter (lavapipe), a scripted fly-through of a small
//! scan whose last, converged frame is saved as PNG.
//!
//! Needs `xvfb-run` (Debian: `apt-get install xvfb mesa-vulkan-drivers
//! libvulkan1`); without it the test fails and says so, it never skips.

mod common;
use common::*;
use pointao::convert::ConvertOptions;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Instant;

/// A converted synthetic scan of about 50k points.
fn dataset(dir: &Path) -> PathBuf {
    let las = dir.join("scene.las");
    let config = pointao::synth::SynthConfig { points: 50_000, seed: 1, ..Default::default() };
    pointao::synth::write_scene(&las, &config, &mut |_| {}).unwrap();
    let out = dir.join("scene.octree");
    convert_to(&[las], &out, &ConvertOptions::default());
    out
}

/// `xvfb-run -a pointao <args>`, on X11 only (no Wayland even if the caller has one).
fn under_xvfb(args: &[&std::ffi::OsStr]) -> Output {
    let probe = Command::new("xvfb-run").arg("--help").output();
    if let Err(e) = probe {
        panic!(
            "xvfb-run is needed to test the viewer without a display ({e}): install xvfb \
             (Debian: apt-get install xvfb mesa-vulkan-drivers libvulkan1)"
        );
    }
    Command::new("xvfb-run")
        .arg("-a")
        .arg(bin())
        .args(args)
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .expect("run xvfb-run")
}

#[test]
fn scripted_flythrough_under_xvfb_saves_the_converged_scan() {
    let dir = tmp();
    let ds = dataset(dir.path());
    let png = dir.path().join("view.png");
    let started = Instant::now();
    let out = under_xvfb(&[
        "view".as_ref(),
        ds.as_os_str(),
        "--frames".as_ref(),
        "5".as_ref(),
        "--screenshot".as_ref(),
        png.as_os_str(),
        "--size".as_ref(),
        "320x240".as_ref(),
    ]);
    let elapsed = started.elapsed();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "pointao view failed ({}):\n{stderr}", out.status);
    eprintln!("pointao view: 5 frames in {:.1} s", elapsed.as_secs_f64());

    let image = image::open(&png).unwrap_or_else(|e| panic!("{}: {e}\n{stderr}", png.display())).to_rgba8();
    assert_eq!(image.dimensions(), (320, 240), "the screenshot has the requested size");
    // The background is black; the scan (terrain, river, buildings) covers most of the frame.
    let background = image::Rgba([0, 0, 0, 255]);
    let covered = image.pixels().filter(|p| **p != background).count();
    let fraction = covered as f64 / f64::from(320 * 240);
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
