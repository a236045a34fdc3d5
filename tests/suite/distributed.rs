//! Distributed conversion through the binary: `plan`, `convert --plan
//! --subset` and `merge` give the single-machine dataset (the same nodes,
//! the same blocks byte for byte; only where the blocks lie in `octree.bin`
//! differs), refuse parts that are missing, repeated, of another plan or
//! damaged with one line and no output, and survive a killed subset.

use crate::common;
use common::*;
use pointao::dataset::Dataset;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn run(args: &[&str], paths: &[&Path]) -> Output {
    pointao(args, paths)
}

fn ok(o: &Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A synthetic scene of `points` points in `dir`.
fn synth(dir: &Path, points: u64) -> PathBuf {
    let las = dir.join("scene.las");
    ok(&run(&["synth", "-q", "--points", &points.to_string(), "-o", s(&las)], &[]));
    las
}

/// Small chunks and leaves, so a small scene has many chunks and page groups.
const SMALL: [&str; 4] = ["--max-chunk-points", "20000", "--max-leaf-points", "2000"];

/// Plans `input` in `n` subsets, builds every part and merges them into `dir/merged-N`.
fn distributed(input: &Path, dir: &Path, n: u32, settings: &[&str]) -> PathBuf {
    let plan = dir.join(format!("plan-{n}.json"));
    let mut args = vec!["plan", "-q", s(input), "-o", s(&plan), "--subsets"];
    let count = n.to_string();
    args.push(&count);
    args.extend_from_slice(settings);
    ok(&run(&args, &[]));
    let parts: Vec<PathBuf> = (0..n).map(|i| dir.join(format!("part-{n}-{i}"))).collect();
    for (i, part) in parts.iter().enumerate() {
        ok(&run(&["convert", "-q", "--plan", s(&plan), "--subset", &i.to_string(), "-o", s(part)], &[]));
    }
    let out = dir.join(format!("merged-{n}"));
    let mut args = vec!["merge", "-q", "--plan", s(&plan), "-o", s(&out)];
    args.extend(parts.iter().map(|p| s(p)));
    ok(&run(&args, &[]));
    out
}

fn single(input: &Path, out: &Path, settings: &[&str]) {
    let mut args = vec!["convert", "-q", s(input), "-o", s(out)];
    args.extend_from_slice(settings);
    ok(&run(&args, &[]));
}

/// The metadata as JSON without the one field block offsets change: the root page's CRC.
fn metadata_but_root_crc(ds: &Path) -> serde_json::Value {
    let mut m: serde_json::Value = serde_json::from_slice(&std::fs::read(ds.join("metadata.json")).unwrap()).unwrap();
    if let Some(pages) = m.get_mut("hierarchy_pages") {
        pages["root"]["crc"] = serde_json::Value::Null;
    }
    m
}

/// `a` and `b` hold the same nodes (key, child mask, points, each block's
/// size and CRC) and the same bytes in every block; their metadata differ in
/// the root page's CRC at most; a full export of each is the same file.
fn assert_same_dataset(a: &Path, b: &Path) {
    let (da, db) = (Dataset::open(a).unwrap(), Dataset::open(b).unwrap());
    let nodes = |d: &Dataset| {
        let mut n = d.loaded_nodes();
        n.sort_by_key(|n| n.key);
        n
    };
    let (na, nb) = (nodes(&da), nodes(&db));
    assert_eq!(na.len(), nb.len(), "{} and {}: node counts", a.display(), b.display());
    for (x, y) in na.iter().zip(&nb) {
        assert_eq!((x.key, x.child_mask, x.points, &x.checksums), (y.key, y.child_mask, y.points, &y.checksums));
        let sizes = |n: &pointao::dataset::Node| n.blocks.iter().map(|b| b.1).collect::<Vec<_>>();
        assert_eq!(sizes(x), sizes(y), "{}", x.key);
        for i in 0..x.blocks.len() {
            assert_eq!(da.read_block(x, i).unwrap(), db.read_block(y, i).unwrap(), "{} block {i}", x.key);
        }
    }
    assert_eq!(metadata_but_root_crc(a), metadata_but_root_crc(b));
    let dir = a.parent().unwrap();
    let (ea, eb) = (dir.join("a.las"), dir.join("b.las"));
    ok(&run(&["export", s(a), "--force", "-o", s(&ea)], &[]));
    ok(&run(&["export", s(b), "--force", "-o", s(&eb)], &[]));
    assert!(std::fs::read(&ea).unwrap() == std::fs::read(&eb).unwrap(), "the exports differ");
}

#[test]
fn merged_dataset_equals_the_single_machine_conversion() {
    let d = tmp();
    let las = synth(d.path(), 400_000);
    let one = d.path().join("single");
    single(&las, &one, &SMALL);
    for n in [1, 3, 8] {
        let merged = distributed(&las, d.path(), n, &SMALL);
        assert_same_dataset(&one, &merged);
    }
    // Chunk sizes that make each page group a chunk above level 4 (4 chunks at level 1), and
    // that put many chunks at level 5 under each level-4 group (820 chunks in 241 groups):
    // there a subset samples the levels between its chunks and its groups' roots.
    for (name, settings, n) in [
        ("coarse", ["--max-chunk-points", "150000", "--max-leaf-points", "2000"], 2),
        ("fine", ["--max-chunk-points", "1000", "--max-leaf-points", "500"], 5),
    ] {
        let one = d.path().join(format!("single-{name}"));
        single(&las, &one, &settings);
        let plan = d.path().join(format!("plan-{name}.json"));
        let mut args = vec!["plan", "-q", s(&las), "-o", s(&plan), "--subsets", "1"];
        args.extend_from_slice(&settings);
        ok(&run(&args, &[]));
        let planned: serde_json::Value = serde_json::from_slice(&std::fs::read(&plan).unwrap()).unwrap();
        let levels: Vec<u64> =
            planned["chunks"].as_array().unwrap().iter().map(|c| c["key"]["level"].as_u64().unwrap()).collect();
        match name {
            "coarse" => assert!(levels.iter().all(|&l| l < 4), "{levels:?}"),
            _ => assert!(levels.iter().filter(|&&l| l > 4).count() > 100, "{levels:?}"),
        }
        let merged = distributed(&las, d.path(), n, &settings);
        assert_same_dataset(&one, &merged);
        std::fs::rename(&merged, d.path().join(format!("merged-{name}"))).unwrap();
    }
}

#[test]
fn merged_real_laz_file_equals_the_single_machine_conversion() {
    // A real LAZ tile (110,000 points): single-machine reads it from its decoded spill, a subset decodes it itself.
    let d = tmp();
    let laz = data("autzen_trim.laz");
    let settings = ["--max-chunk-points", "5000", "--max-leaf-points", "500"];
    let one = d.path().join("single");
    single(&laz, &one, &settings);
    let merged = distributed(&laz, d.path(), 4, &settings);
    assert_same_dataset(&one, &merged);
}

#[test]
fn inputs_read_by_url_give_the_points_of_the_same_files_read_from_disk() {
    // A real HTTP server (the one `pointao serve` runs) serves a synthetic LAS and a real LAZ tile; the plan,
    // the subsets and the merge read them by URL through range requests.
    let d = tmp();
    let served = d.path().join("served");
    std::fs::create_dir(&served).unwrap();
    let las = synth(&served, 120_000);
    std::fs::copy(data("autzen_trim.laz"), served.join("autzen.laz")).unwrap();
    let server = pointao::serve::Server::start(&served, "127.0.0.1:0", pointao::serve::Fault::None).unwrap();
    for (file, local, n) in [("scene.las", las.clone(), 3), ("autzen.laz", served.join("autzen.laz"), 2)] {
        let url = format!("{}/{file}", server.url());
        let dir = d.path().join(file);
        std::fs::create_dir(&dir).unwrap();
        let merged = distributed(Path::new(&url), &dir, n, &SMALL);
        let plan: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join(format!("plan-{n}.json"))).unwrap()).unwrap();
        assert_eq!(plan["inputs"][0]["path"], url.as_str(), "the plan names the URL");
        let one = dir.join("single");
        single(&local, &one, &SMALL);
        let (a, b) = (dir.join("a.las"), dir.join("b.las"));
        ok(&run(&["export", s(&one), "-o", s(&a)], &[]));
        ok(&run(&["export", s(&merged), "-o", s(&b)], &[]));
        assert!(std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap(), "{file}: the exports differ");
        let count = |ds: &Path| Dataset::open(ds).unwrap().loaded_nodes().len();
        assert_eq!(count(&one), count(&merged), "{file}: the same nodes");
    }
}

#[test]
fn a_count_split_by_input_file_gives_the_same_plan_and_refuses_shares_that_do_not_add_up() {
    let d = tmp();
    let tiles: Vec<PathBuf> = (1..=4)
        .map(|seed| {
            let las = d.path().join(format!("tile-{seed}.las"));
            let (seed, points) = (seed.to_string(), (20_000 * seed).to_string());
            ok(&run(&["synth", "-q", "--seed", &seed, "--points", &points, "-o", s(&las)], &[]));
            las
        })
        .collect();
    let tile_args: Vec<&str> = tiles.iter().map(|t| s(t)).collect();
    let plan_with = |out: &Path, extra: &[&str]| {
        let mut args = vec!["plan", "-q", "-o", s(out), "--subsets", "3"];
        args.extend_from_slice(&tile_args);
        args.extend_from_slice(&SMALL);
        args.extend_from_slice(extra);
        run(&args, &[])
    };
    let direct = d.path().join("direct.json");
    ok(&plan_with(&direct, &[]));
    let shares: Vec<PathBuf> = (0..3).map(|k| d.path().join(format!("counts-{k}.json"))).collect();
    for (k, file) in shares.iter().enumerate() {
        let mut args = vec!["plan", "-q", "--count-share"];
        let share = format!("{k}/3");
        args.extend([share.as_str(), "-o", s(file)]);
        args.extend_from_slice(&tile_args);
        args.extend_from_slice(&SMALL);
        ok(&run(&args, &[]));
    }
    let added = d.path().join("added.json");
    let mut extra = vec!["--counts"];
    extra.extend(shares.iter().rev().map(|p| s(p)));
    ok(&plan_with(&added, &extra));
    assert!(std::fs::read(&direct).unwrap() == std::fs::read(&added).unwrap(), "the same plan, byte for byte");

    let refused = |extra: &[&str], says: &str| {
        let out = d.path().join("refused.json");
        let o = plan_with(&out, extra);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(says) && err.trim().lines().count() == 1, "{says}: {err}");
        assert!(!out.exists(), "no plan written");
    };
    refused(&["--counts", s(&shares[0]), s(&shares[1])], "share 2 of 3: no counts file given");
    refused(&["--counts", s(&shares[0]), s(&shares[0]), s(&shares[2])], "again");
    // Counts of other inputs: the first tile alone.
    let alone = d.path().join("alone.json");
    ok(&run(&["plan", "-q", "--count-share", "0/1", "-o", s(&alone), tile_args[0], SMALL[0], SMALL[1]], &[]));
    refused(&["--counts", s(&alone)], "counted other inputs");
}

/// A plan of `n` subsets of `las` in `dir` and its parts; returns (plan, parts).
fn plan_and_parts(las: &Path, dir: &Path, n: u32, settings: &[&str]) -> (PathBuf, Vec<PathBuf>) {
    let merged = distributed(las, dir, n, settings);
    std::fs::remove_dir_all(merged).unwrap();
    let plan = dir.join(format!("plan-{n}.json"));
    (plan, (0..n).map(|i| dir.join(format!("part-{n}-{i}"))).collect())
}

fn merge(plan: &Path, parts: &[&Path], out: &Path) -> Output {
    let mut c = Command::new(bin());
    c.args(["merge", "-q", "--plan"]).arg(plan).arg("-o").arg(out).args(parts);
    c.output().unwrap()
}

#[test]
fn merge_refuses_missing_repeated_foreign_and_damaged_parts_with_one_line() {
    let d = tmp();
    let las = synth(d.path(), 100_000);
    let (plan, parts) = plan_and_parts(&las, d.path(), 3, &SMALL);
    let out = d.path().join("out");
    let p: Vec<&Path> = parts.iter().map(|p| p.as_path()).collect();

    let err = one_line_failure(&merge(&plan, &[p[0], p[2]], &out));
    assert!(err.contains("subset 1 of 3: no part given") && err.contains(s(&plan)), "{err}");
    let err = one_line_failure(&merge(&plan, &[p[0], p[1], p[2], p[1]], &out));
    assert!(err.contains(s(p[1])) && err.contains("is subset 1 again"), "{err}");
    let err = one_line_failure(&merge(&plan, &[p[0], p[1], &d.path().join("nowhere")], &out));
    assert!(err.contains("nowhere: no such part"), "{err}");

    // A part of another plan (other settings): named, with both hashes.
    let other = d.path().join("other");
    std::fs::create_dir(&other).unwrap();
    let (_, foreign) = plan_and_parts(&las, &other, 3, &["--max-chunk-points", "20000"]);
    let err = one_line_failure(&merge(&plan, &[p[0], &foreign[1], p[2]], &out));
    assert!(err.contains(s(&foreign[1])) && err.contains("was built from another plan"), "{err}");

    // Damage: a flipped byte in the residues, in the node records; a cut octree.bin.
    for (file, cut) in [("residues.bin", false), ("nodes.bin", false), ("octree.bin", true)] {
        let path = parts[2].join(file);
        let good = std::fs::read(&path).unwrap();
        let mut bad = good.clone();
        if cut {
            bad.truncate(bad.len() - 1);
        } else {
            bad[good.len() / 2] ^= 0x40;
        }
        std::fs::write(&path, &bad).unwrap();
        let err = one_line_failure(&merge(&plan, &p, &out));
        assert!(err.contains(s(p[2])) && err.contains(file), "{file}: {err}");
        assert!(!out.exists(), "no output after a refused merge");
        std::fs::write(&path, &good).unwrap();
    }
    let staging: Vec<_> = std::fs::read_dir(d.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains("pointao-tmp"))
        .collect();
    assert!(staging.is_empty(), "no staging left behind");
    ok(&merge(&plan, &p, &out));
}

#[test]
fn a_part_of_an_older_plan_is_refused_and_replaced_only_with_force() {
    let d = tmp();
    let las = synth(d.path(), 100_000);
    let (_, old_parts) = plan_and_parts(&las, d.path(), 2, &SMALL);
    // The plan is made again with other settings: the old part no longer belongs.
    let plan = d.path().join("plan-new.json");
    ok(&run(&["plan", "-q", s(&las), "-o", s(&plan), "--subsets", "2", "--max-leaf-points", "3000"], &[]));
    let part = &old_parts[0];
    let o = run(&["convert", "-q", "--plan", s(&plan), "--subset", "0", "-o", s(part)], &[]);
    let err = one_line_failure(&o);
    assert!(err.contains("output exists (use --force"), "{err}");
    let o = run(&["convert", "--json", "--force", "--plan", s(&plan), "--subset", "0", "-o", s(part)], &[]);
    let report: serde_json::Value = serde_json::from_str(&ok(&o)).unwrap();
    assert_eq!(report["kept"], false, "{report}");
    // A setting the plan fixes is refused beside --plan.
    let o = run(&["convert", "--plan", s(&plan), "--subset", "1", "-o", s(&old_parts[1]), "--sampling", "random"], &[]);
    assert!(one_line_failure(&o).contains("--sampling with --plan"));
    // An input changed since the plan is refused, naming it.
    let copy = d.path().join("copy.las");
    std::fs::copy(&las, &copy).unwrap();
    let plan2 = d.path().join("plan-copy.json");
    ok(&run(&["plan", "-q", s(&copy), "-o", s(&plan2), "--subsets", "2"], &[]));
    let f = std::fs::OpenOptions::new().append(true).open(&copy).unwrap();
    f.set_len(f.metadata().unwrap().len() + 10).unwrap();
    let o = run(&["convert", "--plan", s(&plan2), "--subset", "1", "-o", s(&d.path().join("p1"))], &[]);
    let err = one_line_failure(&o);
    assert!(err.contains(s(&copy)) && err.contains("changed since the plan"), "{err}");
}

fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap().trim().to_string()
}

#[test]
fn a_subset_killed_midway_is_retried_to_the_same_result_and_a_complete_part_is_kept() {
    let d = tmp();
    let las = synth(d.path(), 1_500_000);
    let settings = ["--max-chunk-points", "100000"];
    let one = d.path().join("single");
    single(&las, &one, &settings);
    let plan = d.path().join("plan.json");
    ok(&run(&["plan", "-q", s(&las), "-o", s(&plan), "--subsets", "2", settings[0], settings[1]], &[]));
    let part0 = d.path().join("part0");
    // Kill subset 0 once its staging folder holds chunk files (mid-distribute or later).
    let mut child = Command::new(bin())
        .args(["convert", "-q", "--plan", s(&plan), "--subset", "0", "-o", s(&part0), "--threads", "1"])
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    let staging = loop {
        let found = std::fs::read_dir(d.path())
            .unwrap()
            .filter_map(|e| e.ok())
            .map(|e| e.path())
            .find(|p| p.to_string_lossy().contains(".part0.pointao-tmp-") && p.join("new/chunks").exists());
        if let Some(s) = found {
            break s;
        }
        assert!(child.try_wait().unwrap().is_none(), "the subset ended before it could be killed");
        assert!(started.elapsed().as_secs() < 60, "no staging folder appeared");
        std::thread::sleep(std::time::Duration::from_millis(5));
    };
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(staging.exists() && !part0.exists(), "SIGKILL leaves the staging folder, and no part");

    // Another host's live staging beside the part: a retry here must leave it alone.
    let theirs = d.path().join(".part1.pointao-tmp-4242-0");
    std::fs::create_dir_all(theirs.join("new")).unwrap();
    let created = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_secs();
    std::fs::write(
        theirs.join("owner"),
        format!("pid 4242\nstart 1\nboot x\nhost not-{}\ncreated {created}\ntarget part1\n", host_name()),
    )
    .unwrap();

    // The engine's retry: the dead run's staging is removed (same host, owner dead), the part built.
    let o = run(&["convert", "-q", "--plan", s(&plan), "--subset", "0", "-o", s(&part0)], &[]);
    ok(&o);
    assert!(!staging.exists(), "the killed run's staging is swept");
    let part1 = d.path().join("part1");
    let o = run(&["convert", "-q", "--plan", s(&plan), "--subset", "1", "-o", s(&part1)], &[]);
    ok(&o);
    assert!(theirs.join("owner").exists(), "another host's staging is never removed");
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("a run on host not-"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );

    // A retry of a complete part keeps it untouched.
    let before = std::fs::metadata(part0.join("octree.bin")).unwrap().modified().unwrap();
    let o = run(&["convert", "--json", "--plan", s(&plan), "--subset", "0", "-o", s(&part0)], &[]);
    let report: serde_json::Value = serde_json::from_str(&ok(&o)).unwrap();
    assert_eq!(report["kept"], true, "{report}");
    assert_eq!(std::fs::metadata(part0.join("octree.bin")).unwrap().modified().unwrap(), before);

    let merged = d.path().join("merged");
    ok(&merge(&plan, &[&part1, &part0], &merged));
    assert_same_dataset(&one, &merged);
}
