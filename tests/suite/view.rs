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
