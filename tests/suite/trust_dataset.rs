//! Trust in a dataset: damage is found and named, header fields survive an
//! export, and nothing panics, dies of SIGBUS or waits forever on a node that
//! cannot be read.

use crate::common;
use common::*;
use pointao::dataset::{Dataset, DatasetError, ExportError, HIERARCHY_FILE, METADATA_FILE, OCTREE_FILE};
use pointao::stream::{ColorMode, ColorScale, Loader};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;

/// simple.las (1065 points) converted into many small nodes.
fn dataset(dir: &Path, name: &str) -> PathBuf {
    let out = dir.join(name);
    convert_to(&[data("simple.las")], &out, &small_opts());
    out
}

/// The same with one flat hierarchy (format version 3), whose records sit at
/// fixed offsets a test can edit (a paged one refuses any edit by its CRCs).
fn dataset_flat(dir: &Path, name: &str) -> PathBuf {
    let out = dir.join(name);
    let opts = pointao::convert::ConvertOptions { paging: false, ..small_opts() };
    convert_to(&[data("simple.las")], &out, &opts);
    out
}

/// The same, uncompressed (format version 2: what a version 1 dataset is made from).
fn dataset_v2(dir: &Path, name: &str) -> PathBuf {
    let out = dir.join(name);
    let opts = pointao::convert::ConvertOptions { compression: false, ..small_opts() };
    convert_to(&[data("simple.las")], &out, &opts);
    out
}

/// Every record of an export, sorted (positions as stored integers).
/// Every point of a LAS file: lattice XYZ and the rest of the record.
type Points = Vec<([i64; 3], Vec<u8>)>;

fn exported_points(ds: &Dataset, out: &Path) -> Result<Points, ExportError> {
    let _ = std::fs::remove_file(out);
    pointao::dataset::export(ds, out, &Default::default(), false)?;
    let mut p = points_of(out);
    p.sort();
    Ok(p)
}

fn open_err(path: &Path) -> DatasetError {
    match Dataset::open(path) {
        Ok(_) => panic!("{} opened", path.display()),
        Err(e) => e,
    }
}

/// Runs `pointao ARGS`; checks for a non-zero exit with one line on stderr,
/// no panic, holding every needle.
fn fails_in_one_line(args: &[&std::ffi::OsStr], needles: &[&str]) -> String {
    // The Vulkan loader complains on stderr where no runtime folder is set.
    let runtime = tmp();
    let o = Command::new(bin()).args(args).env("XDG_RUNTIME_DIR", runtime.path()).output().unwrap();
    let err = one_line_failure(&o);
    for n in needles {
        assert!(err.contains(n), "{err:?} should mention {n:?}");
    }
    err
}

/// `export`, `info` and `render` of `ds` each fail in one line naming `needles`, and write nothing.
fn commands_refuse(ds: &Path, dir: &Path, needles: &[&str]) {
    let las = dir.join("refused.las");
    let png = dir.join("refused.png");
    fails_in_one_line(&["export".as_ref(), ds.as_os_str(), "-o".as_ref(), las.as_os_str()], needles);
    fails_in_one_line(&["info".as_ref(), ds.as_os_str()], needles);
    fails_in_one_line(&["render".as_ref(), ds.as_os_str(), "-o".as_ref(), png.as_os_str()], needles);
    assert!(!las.exists() && !png.exists(), "no output from a refused dataset");
}

fn edit_metadata(ds: &Path, edit: impl FnOnce(&mut serde_json::Value)) {
    let p = ds.join(METADATA_FILE);
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    edit(&mut v);
    std::fs::write(&p, serde_json::to_string_pretty(&v).unwrap()).unwrap();
}

#[test]
fn one_byte_changed_in_hierarchy_is_refused() {
    let dir = tmp();
    let ds_path = dataset_flat(dir.path(), "d.octree");
    let good = Dataset::open(&ds_path).unwrap();
    let want = exported_points(&good, &dir.path().join("good.las")).unwrap();
    assert_eq!(want.len(), 1065);
    let rec = good.metadata.hierarchy_record_size;
    assert!(good.nodes.len() > 5, "{} nodes", good.nodes.len());
    drop(good);
    let hier = std::fs::read(ds_path.join(HIERARCHY_FILE)).unwrap();
    let out = dir.path().join("changed.las");
    let (mut refused, mut harmless) = (0, 0);
    for i in 0..hier.len() {
        // Bytes 2–3 and 20–23 of a record are reserved.
        if matches!(i % rec, 2 | 3 | 20..=23) {
            continue;
        }
        for flip in [0x01u8, 0x80] {
            let mut changed = hier.clone();
            changed[i] ^= flip;
            std::fs::write(ds_path.join(HIERARCHY_FILE), &changed).unwrap();
            // Either the change is refused (on open or while reading), or the export is exactly right.
            match Dataset::open(&ds_path).map(|ds| exported_points(&ds, &out)) {
                Err(DatasetError::Corrupt { path, .. }) => {
                    assert!(path.ends_with(HIERARCHY_FILE) || path.ends_with(OCTREE_FILE), "{path:?}");
                    refused += 1;
                }
                Err(e) => panic!("byte {i} ^ {flip:#x}: {e}"),
                Ok(Err(ExportError::Dataset(DatasetError::Corrupt { .. }))) => refused += 1,
                Ok(Err(e)) => panic!("byte {i} ^ {flip:#x}: {e}"),
                Ok(Ok(points)) => {
                    assert!(points == want, "byte {i} ^ {flip:#x}: export differs ({} points)", points.len());
                    harmless += 1;
                }
            }
        }
    }
    assert!(refused > 1000 && harmless < refused / 20, "{refused} refused, {harmless} harmless");
    std::fs::write(ds_path.join(HIERARCHY_FILE), &hier).unwrap();

    // The case of the issue: a child mask bit cleared hid a subtree from export.
    let ds = Dataset::open(&ds_path).unwrap();
    let root_mask_at = 1;
    let mask = ds.nodes[0].child_mask;
    drop(ds);
    let mut changed = hier.clone();
    changed[root_mask_at] = mask & (mask - 1);
    std::fs::write(ds_path.join(HIERARCHY_FILE), &changed).unwrap();
    let e = open_err(&ds_path);
    assert!(e.to_string().contains("missing from its parent's child mask"), "{e}");
    commands_refuse(&ds_path, dir.path(), &[HIERARCHY_FILE, "child mask"]);
}

#[test]
fn zero_scale_in_metadata_is_refused() {
    let dir = tmp();
    let ds = dataset(dir.path(), "d.octree");
    let original = std::fs::read(ds.join(METADATA_FILE)).unwrap();
    edit_metadata(&ds, |v| v["grid"]["scale"][0] = 0.0.into());
    let e = open_err(&ds);
    assert!(e.to_string().contains("x scale 0"), "{e}");
    commands_refuse(&ds, dir.path(), &[METADATA_FILE, "x scale 0"]);

    // Every number a coordinate depends on, and the totals, are cross-checked.
    type Edit = fn(&mut serde_json::Value);
    let cases: [(Edit, &str); 10] = [
        (|v| v["grid"]["scale"][2] = (-0.01).into(), "z scale -0.01"),
        (|v| v["grid"]["size_units"][1] = (v["grid"]["size_units"][1].as_u64().unwrap() * 2).into(), "lattice steps"),
        (|v| v["grid"]["min_units"][0] = i64::MAX.into(), "64-bit lattice"),
        (
            |v| v["grid"]["min_units"][0] = (v["grid"]["min_units"][0].as_i64().unwrap() + 100).into(),
            "outside the octree cube",
        ),
        (|v| v["grid"]["max_level"] = 30.into(), "deepest level 30"),
        (|v| v["points"] = 1064.into(), "metadata.json says 1064"),
        (|v| v["levels"] = 1.into(), "below the dataset's 1 levels"),
        (|v| v["point_format"] = 11.into(), "point format 11"),
        (|v| v["attributes"][1]["record_offset"] = 13.into(), "has no such field"),
        (|v| v["octree_bytes"] = 7.into(), "metadata.json says 7"),
    ];
    for (edit, needle) in cases {
        std::fs::write(ds.join(METADATA_FILE), &original).unwrap();
        edit_metadata(&ds, edit);
        let e = open_err(&ds);
        assert!(matches!(e, DatasetError::Corrupt { .. }), "{needle}: {e}");
        assert!(e.to_string().contains(needle), "{e:?} should say {needle:?}");
    }
}

#[test]
fn random_bytes_in_octree_are_detected() {
    let dir = tmp();
    let ds_path = dataset(dir.path(), "d.octree");
    let octree = std::fs::read(ds_path.join(OCTREE_FILE)).unwrap();
    let n = octree.len();
    for at in [0, n / 3, n / 2, n - 8] {
        let mut changed = octree.clone();
        for (k, b) in changed[at..at + 8].iter_mut().enumerate() {
            *b ^= 0xa5 ^ k as u8;
        }
        std::fs::write(ds_path.join(OCTREE_FILE), &changed).unwrap();
        // Opening reads no block; reading the damaged one fails, naming it.
        let ds = Dataset::open(&ds_path).unwrap();
        let e = exported_points(&ds, &dir.path().join("x.las")).expect_err("the export is refused");
        let msg = e.to_string();
        assert!(msg.contains(OCTREE_FILE) && msg.contains("does not match its checksum"), "{msg}");
        assert!(msg.contains("level-"), "names the node: {msg}");
        assert!(!dir.path().join("x.las").exists(), "no partial export");
        assert!(pointao::info::info(&ds_path).is_err(), "info reads every block");
    }
    commands_refuse(&ds_path, dir.path(), &[OCTREE_FILE, "checksum"]);
}

/// A LAS 1.4 point format 6 file with every header field set that an export must keep.
fn las_with_header(path: &Path, source_id: u16, system: &str, date: Option<chrono::NaiveDate>, guid: uuid::Uuid) {
    let mut b = las::Builder::from((1, 4));
    b.point_format = las::point::Format::new(6).unwrap();
    b.transforms = las::Vector {
        x: las::Transform { scale: 0.01, offset: 0.0 },
        y: las::Transform { scale: 0.01, offset: 0.0 },
        z: las::Transform { scale: 0.01, offset: 0.0 },
    };
    b.gps_time_type = las::GpsTimeType::Standard;
    b.file_source_id = source_id;
    b.guid = guid;
    b.date = date;
    b.system_identifier = system.into();
    b.generating_software = "a scanner's own tool".into();
    let mut w = las::Writer::from_path(path, b.into_header().unwrap()).unwrap();
    for i in 0..500 {
        let f = f64::from(i);
        w.write_point(las::Point {
            x: 100.0 + f * 0.37 % 50.0,
            y: 200.0 + f * 0.11 % 20.0,
            z: f * 0.01,
            gps_time: Some(1e8 + f),
            return_number: 1,
            number_of_returns: 1,
            ..Default::default()
        })
        .unwrap();
    }
    w.close().unwrap();
}

fn exported_header(inputs: &[PathBuf], dir: &Path, name: &str) -> las::Header {
    let ds_path = dir.join(format!("{name}.octree"));
    convert_to(inputs, &ds_path, &small_opts());
    let out = dir.join(format!("{name}.las"));
    pointao::dataset::export(&Dataset::open(&ds_path).unwrap(), &out, &Default::default(), false).unwrap();
    las::Reader::from_path(&out).unwrap().header().clone()
}

#[test]
fn export_keeps_global_encoding_source_id_guid() {
    let dir = tmp();
    let guid = uuid::Uuid::from_bytes([7, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15]);
    let date = chrono::NaiveDate::from_yo_opt(2019, 200);
    let a = dir.path().join("a.las");
    las_with_header(&a, 4711, "ALS80-HP", date, guid);
    let raw = |path: &Path| {
        let mut f = std::fs::File::open(path).unwrap();
        las::raw::Header::read_from(&mut f).unwrap()
    };
    assert_eq!(raw(&a).global_encoding, 17, "standard GPS time and WKT");

    let h = exported_header(std::slice::from_ref(&a), dir.path(), "one");
    assert_eq!(h.gps_time_type(), las::GpsTimeType::Standard);
    assert_eq!(h.file_source_id(), 4711);
    assert_eq!(h.guid(), guid);
    assert_eq!(h.date(), date);
    assert_eq!(h.system_identifier(), "ALS80-HP");
    assert!(h.generating_software().starts_with("pointao"), "{}", h.generating_software());
    assert_eq!(raw(&dir.path().join("one.las")).global_encoding, 17);

    // Several sources: what all agree on is kept, the rest is what the merge implies.
    let b = dir.path().join("b.las");
    las_with_header(&b, 4712, "ALS70", chrono::NaiveDate::from_yo_opt(2020, 1), guid);
    let h = exported_header(&[a, b], dir.path(), "merged");
    assert_eq!(h.gps_time_type(), las::GpsTimeType::Standard, "both use standard GPS time");
    assert_eq!(h.guid(), guid, "both name the same project");
    assert_eq!(h.file_source_id(), 0, "no one source");
    assert_eq!(h.system_identifier(), "MERGE");
    assert_eq!(h.date(), Some(chrono::Utc::now().date_naive()), "a merge is created when it is exported");
}

#[test]
fn export_writes_a_creation_date() {
    let dir = tmp();
    let a = dir.path().join("undated.las");
    las_with_header(&a, 1, "X", None, uuid::Uuid::nil());
    let before = chrono::Utc::now().date_naive();
    let h = exported_header(&[a], dir.path(), "exported");
    let after = chrono::Utc::now().date_naive();
    let date = h.date().expect("a creation date");
    assert!(date == before || date == after, "{date} is today");

    // A version 1 dataset (no header fields) gets today's date too.
    let ds_path = dataset_v2(dir.path(), "v1.octree");
    make_version_1(&ds_path);
    let out = dir.path().join("v1.las");
    pointao::dataset::export(&Dataset::open(&ds_path).unwrap(), &out, &Default::default(), false).unwrap();
    let date = las::Reader::from_path(&out).unwrap().header().date().expect("a creation date");
    assert!(date == before || date == chrono::Utc::now().date_naive());
}

/// Rewrites a version 2 dataset as version 1 wrote it: no checksums, no header fields.
fn make_version_1(ds: &Path) {
    let m = Dataset::open(ds).unwrap().metadata;
    let attrs = m.attributes.len();
    let (v2, v1) = (24 + 20 * attrs, 24 + 16 * attrs);
    let hier = std::fs::read(ds.join(HIERARCHY_FILE)).unwrap();
    let old: Vec<u8> = hier.chunks_exact(v2).flat_map(|r| r[..v1].to_vec()).collect();
    std::fs::write(ds.join(HIERARCHY_FILE), old).unwrap();
    edit_metadata(ds, |v| {
        v["version"] = 1.into();
        v["hierarchy_record_size"] = v1.into();
        v.as_object_mut().unwrap().remove("header");
    });
}

#[test]
fn version_1_datasets_still_open() {
    let dir = tmp();
    let ds_path = dataset_v2(dir.path(), "d.octree");
    let want = exported_points(&Dataset::open(&ds_path).unwrap(), &dir.path().join("v2.las")).unwrap();
    make_version_1(&ds_path);
    let ds = Dataset::open(&ds_path).unwrap();
    assert_eq!(ds.metadata.version, 1);
    assert!(ds.nodes.iter().all(|n| n.checksums.is_empty()));
    assert_eq!(exported_points(&ds, &dir.path().join("v1.las")).unwrap(), want);
    assert_eq!(serde_json::to_value(pointao::info::info(&ds_path).unwrap()).unwrap()["format_version"], 1);
    // A version this build does not know is refused, saying what to do.
    edit_metadata(&ds_path, |v| v["version"] = 9.into());
    let e = open_err(&ds_path).to_string();
    assert!(e.contains("version 9") && e.contains("convert the sources again"), "{e}");
}

#[test]
fn max_leaf_points_above_chunk_cap_does_not_panic() {
    let dir = tmp();
    let out = dir.path().join("big.octree");
    let o = Command::new(bin())
        .args(["convert", "-q", "--threads", "2", "--max-leaf-points", "1000001"])
        .arg(data("simple.las"))
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let ds = Dataset::open(&out).unwrap();
    assert_eq!((ds.nodes.len(), ds.metadata.points), (1, 1065), "all points fit one leaf");
    assert_eq!(ds.metadata.settings.max_leaf_points, 1_000_001);
    // A leaf no memory limit holds is refused with the numbers.
    let huge = dir.path().join("huge.octree");
    let input = data("simple.las");
    let args = ["convert", "-q", "--max-leaf-points", "100000000000"].map(std::ffi::OsStr::new);
    let args: Vec<&std::ffi::OsStr> =
        args.into_iter().chain([input.as_os_str(), "-o".as_ref(), huge.as_os_str()]).collect();
    fails_in_one_line(&args, &["--max-leaf-points 100000000000", "--memory-limit"]);
    assert!(!huge.exists());
}

#[test]
fn info_refuses_a_node_level_beyond_the_levels() {
    let dir = tmp();
    let ds_path = dataset_flat(dir.path(), "d.octree");
    let ds = Dataset::open(&ds_path).unwrap();
    let (levels, rec) = (ds.metadata.levels, ds.metadata.hierarchy_record_size);
    let last = ds.nodes.len() - 1;
    assert_eq!(u32::from(ds.nodes[last].key.level), levels - 1, "breadth first: the last node is deepest");
    drop(ds);
    let mut hier = std::fs::read(ds_path.join(HIERARCHY_FILE)).unwrap();
    hier[last * rec] = levels as u8;
    std::fs::write(ds_path.join(HIERARCHY_FILE), &hier).unwrap();
    let needle = format!("lies below the dataset's {levels} levels");
    fails_in_one_line(&["info".as_ref(), ds_path.as_os_str()], &[HIERARCHY_FILE, &needle]);
    fails_in_one_line(&["info".as_ref(), "--json".as_ref(), ds_path.as_os_str()], &[HIERARCHY_FILE, &needle]);
}

/// Every node of `ds` requested at once; every request comes back.
fn load_all(ds: &Arc<Dataset>) -> (Vec<pointao::stream::DecodedNode>, Vec<pointao::stream::LoadFailure>) {
    let mut loader = Loader::new(ds.clone(), ColorScale::for_dataset(ds), 2, ds.nodes.len(), false);
    for n in &ds.nodes {
        assert!(loader.request(n.key, ColorMode::Rgb));
    }
    let (mut ok, mut failed) = (Vec::new(), Vec::new());
    while let Some(r) = loader.wait() {
        match r {
            Ok(node) => ok.push(node),
            Err(f) => failed.push(f),
        }
    }
    assert_eq!(loader.in_flight(), 0, "every request left the in-flight set");
    (ok, failed)
}

#[test]
fn truncated_octree_while_rendering_is_an_error_not_sigbus() {
    let dir = tmp();
    let ds_path = dataset(dir.path(), "d.octree");
    let ds = Arc::new(Dataset::open(&ds_path).unwrap());
    let len = std::fs::metadata(ds_path.join(OCTREE_FILE)).unwrap().len();
    // Shortened under the open dataset, as a rewrite or a full disk would.
    std::fs::OpenOptions::new().write(true).open(ds_path.join(OCTREE_FILE)).unwrap().set_len(len / 2).unwrap();
    let (ok, failed) = load_all(&ds);
    assert_eq!(ok.len() + failed.len(), ds.nodes.len());
    assert!(!ok.is_empty() && !failed.is_empty(), "{} loaded, {} failed", ok.len(), failed.len());
    for f in &failed {
        let msg = f.to_string();
        assert!(msg.contains(OCTREE_FILE) && msg.contains("past the end of the file"), "{msg}");
        assert!(msg.contains(&f.key.0.to_string()), "names the node: {msg}");
    }
    // Export from the same open dataset fails the same way, and writes nothing.
    let out = dir.path().join("t.las");
    let e = pointao::dataset::export(&ds, &out, &Default::default(), false).expect_err("refused");
    assert!(e.to_string().contains("past the end of the file"), "{e}");
    assert!(!out.exists());
}

#[test]
fn failed_node_load_leaves_in_flight() {
    let dir = tmp();
    let ds_path = dataset(dir.path(), "d.octree");
    let ds = Arc::new(Dataset::open(&ds_path).unwrap());
    // Damage the position block of the last node.
    let (key, (offset, _)) = (ds.nodes.last().unwrap().key, ds.nodes.last().unwrap().blocks[0]);
    let mut octree = std::fs::read(ds_path.join(OCTREE_FILE)).unwrap();
    octree[offset as usize] ^= 0xff;
    std::fs::write(ds_path.join(OCTREE_FILE), octree).unwrap();
    let (ok, failed) = load_all(&ds);
    assert_eq!(ok.len(), ds.nodes.len() - 1);
    assert_eq!(failed.len(), 1);
    assert_eq!(failed[0].key, (key, ColorMode::Rgb.into()));
    assert!(failed[0].to_string().contains("position block"), "{}", failed[0]);

    // A key the hierarchy does not have comes back as an error too, never as silence.
    let mut loader = Loader::new(ds.clone(), ColorScale::for_dataset(&ds), 1, 4, false);
    let absent = pointao::dataset::NodeKey { level: 19, x: 1, y: 2, z: 3 };
    assert!(loader.request(absent, ColorMode::Intensity));
    let r = loader.wait().expect("the request comes back");
    assert_eq!(r.err().map(|f| f.key), Some((absent, ColorMode::Intensity.into())));
    assert_eq!(loader.in_flight(), 0);
    assert!(loader.wait().is_none(), "nothing left to wait for");
}

#[test]
fn render_names_the_node_that_cannot_be_loaded() {
    let dir = tmp();
    let ds_path = dataset(dir.path(), "d.octree");
    let ds = Dataset::open(&ds_path).unwrap();
    let root = ds.root().unwrap();
    let (offset, _) = root.blocks[0];
    drop(ds);
    let mut octree = std::fs::read(ds_path.join(OCTREE_FILE)).unwrap();
    octree[offset as usize + 3] ^= 0x10;
    std::fs::write(ds_path.join(OCTREE_FILE), octree).unwrap();
    let png = dir.path().join("r.png");
    let o = Command::new(bin())
        .args(["render", "--size", "160x100", "--shading", "none", "--json"])
        .arg(&ds_path)
        .arg("-o")
        .arg(&png)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "render succeeded");
    assert!(!err.contains("panicked"), "{err}");
    let last = err.trim().lines().last().unwrap_or_default();
    assert!(last.contains(OCTREE_FILE) && last.contains("level-0 node (0, 0, 0)"), "{err}");
    assert!(!png.exists(), "no image from a frame with a node missing");
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["failed_nodes"][0]["key"]["level"], 0, "{v}");
    assert_eq!(v["complete"], false);
}
