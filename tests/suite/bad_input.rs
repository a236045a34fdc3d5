//! Bad input: one line naming the file and the problem, a non-zero exit, no panic, no partial output.

use crate::common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Runs `pointao convert INPUT -o OUT` and checks the failure contract; returns stderr.
fn convert_fails(input: &Path, out: &Path, needle: &str) -> String {
    let o = Command::new(bin()).args(["convert", "-q"]).arg(input).arg("-o").arg(out).output().unwrap();
    let err = one_line_failure(&o);
    assert!(err.contains(needle), "{err:?} should mention {needle:?}");
    assert!(!out.exists(), "no partial dataset at {out:?}");
    let parent = out.parent().unwrap();
    if parent.is_dir() {
        let leftovers: Vec<PathBuf> = std::fs::read_dir(parent)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.to_string_lossy().contains("pointao-tmp"))
            .collect();
        assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
    }
    err
}

fn patched(dir: &Path, src: &str, name: &str, patch: impl FnOnce(&mut Vec<u8>)) -> PathBuf {
    let mut bytes = std::fs::read(data(src)).unwrap();
    patch(&mut bytes);
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

#[test]
fn not_a_las_file() {
    let d = tmp();
    let p = d.path().join("notes.las");
    std::fs::write(&p, "hello, this is text").unwrap();
    let err = convert_fails(&p, &d.path().join("out"), "not a LAS/LAZ file");
    assert!(err.contains("notes.las"));
}

#[test]
fn missing_file() {
    let d = tmp();
    let err = convert_fails(&d.path().join("nope.las"), &d.path().join("out"), "cannot open");
    assert!(err.contains("nope.las"));
}

#[test]
fn truncated_las() {
    let d = tmp();
    let p = patched(d.path(), "simple.las", "cut.las", |b| b.truncate(b.len() - 1000));
    let err = convert_fails(&p, &d.path().join("out"), "truncated");
    assert!(err.contains("cut.las"));
}

#[test]
fn truncated_laz() {
    let d = tmp();
    let p = patched(d.path(), "autzen_trim.laz", "cut.laz", |b| b.truncate(b.len() / 2));
    let err = convert_fails(&p, &d.path().join("out"), "cut.laz");
    assert!(err.contains("decode") || err.contains("truncated") || err.contains("point count"), "{err}");
}

/// simple.las is LAS 1.2: the legacy point count is the u32 at byte 107.
fn set_count(b: &mut [u8], delta: i64) {
    let n = u32::from_le_bytes(b[107..111].try_into().unwrap());
    b[107..111].copy_from_slice(&((i64::from(n) + delta) as u32).to_le_bytes());
}

#[test]
fn header_point_count_too_high() {
    let d = tmp();
    let p = patched(d.path(), "simple.las", "more.las", |b| set_count(b, 10));
    convert_fails(&p, &d.path().join("out"), "header says 1075 points");
}

#[test]
fn laz_point_count_wrong() {
    let d = tmp();
    let p = patched(d.path(), "autzen_trim.laz", "count.laz", |b| set_count(b, 200_000));
    convert_fails(&p, &d.path().join("out"), "count.laz");
}

/// The x scale factor is the f64 at byte 131 of every LAS header.
#[test]
fn zero_scale() {
    let d = tmp();
    let p = patched(d.path(), "simple.las", "zero.las", |b| b[131..139].copy_from_slice(&0f64.to_le_bytes()));
    convert_fails(&p, &d.path().join("out"), "invalid x scale 0");
}

#[test]
fn nan_scale() {
    let d = tmp();
    let p = patched(d.path(), "simple.las", "nan.las", |b| b[147..155].copy_from_slice(&f64::NAN.to_le_bytes()));
    convert_fails(&p, &d.path().join("out"), "invalid z scale NaN");
}

#[test]
fn unsupported_laz_compressor() {
    let d = tmp();
    let p = patched(d.path(), "simple.laz", "comp.laz", |b| {
        let at = b.windows(14).position(|w| w == b"laszip encoded").expect("LASzip VLR");
        // VLR header: reserved (2), user id (16) at +2, record id, length, description; data follows 54 bytes in.
        let data = at - 2 + 54;
        b[data..data + 2].copy_from_slice(&7u16.to_le_bytes());
    });
    convert_fails(&p, &d.path().join("out"), "unsupported LAZ compressor 7");
}

#[test]
fn unwritable_output() {
    let d = tmp();
    let file = d.path().join("plain-file");
    std::fs::write(&file, "x").unwrap();
    let o = Command::new(bin())
        .args(["convert", "-q"])
        .arg(data("simple.las"))
        .arg("-o")
        .arg(file.join("out"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("cannot write") && err.contains("plain-file"), "{err}");
}

#[test]
fn existing_output_needs_force_and_survives_a_failed_force() {
    let d = tmp();
    let out = d.path().join("ds");
    let ok = Command::new(bin()).args(["convert", "-q"]).arg(data("simple.las")).arg("-o").arg(&out).output().unwrap();
    assert!(ok.status.success());
    let meta = std::fs::read(out.join("metadata.json")).unwrap();
    let again =
        Command::new(bin()).args(["convert", "-q"]).arg(data("simple.las")).arg("-o").arg(&out).output().unwrap();
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
    // A failing --force run leaves the old dataset as it was.
    let bad = d.path().join("bad.las");
    std::fs::write(&bad, "garbage").unwrap();
    let f = Command::new(bin()).args(["convert", "-q", "--force"]).arg(&bad).arg("-o").arg(&out).output().unwrap();
    assert!(!f.status.success());
    assert_eq!(std::fs::read(out.join("metadata.json")).unwrap(), meta);
    let f = Command::new(bin())
        .args(["convert", "-q", "--force"])
        .arg(data("simple.laz"))
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    assert!(f.status.success());
    // --force never replaces something that is not a dataset.
    let other = d.path().join("photos");
    std::fs::create_dir(&other).unwrap();
    std::fs::write(other.join("a.jpg"), "x").unwrap();
    let f = Command::new(bin())
        .args(["convert", "-q", "--force"])
        .arg(data("simple.las"))
        .arg("-o")
        .arg(&other)
        .output()
        .unwrap();
    assert!(!f.status.success());
    assert!(other.join("a.jpg").exists());
}

#[test]
fn info_and_export_report_bad_paths_in_one_line() {
    let d = tmp();
    for args in [vec!["info", "/nonexistent/x.las"], vec!["export", "/nonexistent/ds", "-o", "/tmp/x.las"]] {
        let o = Command::new(bin()).args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success());
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains("/nonexistent/"), "{err}");
    }
    let _ = d;
}
