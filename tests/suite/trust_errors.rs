//! Errors reported as their cause: what failed, in which file, once.

use crate::common;
use common::*;
use std::os::unix::process::ExitStatusExt;
use std::process::Command;

/// A write that fails under the octree writer (here the file size limit of
/// `ulimit -f`, as a full disk would) is reported as that write, naming
/// octree.bin and the OS error, not as the workers' closed channel.
#[test]
fn a_failed_octree_write_is_reported_as_its_cause() {
    let d = tempfile::tempdir().unwrap();
    let las = d.path().join("scene.las");
    let o = Command::new(bin()).args(["synth", "-q", "--points", "500000", "-o"]).arg(&las).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = d.path().join("out");
    // 8000 blocks of 512 bytes (4,096,000 bytes): every chunk file (50,000 points of 36 bytes) and the
    // residues written before it fit, octree.bin (18 MB) does not, and the writer's first 4 MiB write
    // passes the limit while the workers still send nodes.
    let script = format!(
        "ulimit -f 8000 && exec '{}' convert -q --threads 2 --max-chunk-points 50000 --max-leaf-points 500 '{}' -o '{}'",
        bin().display(),
        las.display(),
        out.display()
    );
    let o = Command::new("sh").arg("-c").arg(&script).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.signal(), None, "SIGXFSZ must not kill the run: {err}");
    assert!(!o.status.success(), "accepted under the limit: {err}");
    assert_eq!(err.trim().lines().count(), 1, "one line: {err:?}");
    assert!(err.contains("octree.bin") && err.contains("cannot write"), "names the file: {err:?}");
    assert_eq!(err.matches("File too large").count(), 1, "the OS error once: {err:?}");
    assert!(!err.contains("internal error") && !err.contains("writer stopped"), "{err:?}");
    assert!(!out.exists());
    let left: Vec<_> = std::fs::read_dir(d.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(left.len(), 1, "only the input is left: {left:?}");
}
