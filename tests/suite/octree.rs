//! Octree invariants and extreme inputs.

use crate::common;
use common::*;
use pointao::convert::{ConvertOptions, Sampling};
use pointao::dataset::{Dataset, NodeKey};
use std::collections::HashSet;

/// Checks the structural invariants of a dataset and returns its total point count.
fn check_invariants(ds: &Dataset, check_spacing: bool) -> u64 {
    let g = &ds.metadata.grid;
    let keys: HashSet<NodeKey> = ds.nodes.iter().map(|n| n.key).collect();
    assert!(ds.root().is_some(), "root exists");
    let mut total = 0u64;
    for n in &ds.nodes {
        total += u64::from(n.points);
        // The parent exists and lists this node; the listed children exist.
        if let Some(p) = n.key.parent() {
            let parent = ds.node(p).unwrap_or_else(|| panic!("{:?} has no parent", n.key));
            assert!(parent.child_mask >> n.key.digit() & 1 == 1);
        }
        for c in Dataset::children(n) {
            assert!(keys.contains(&c), "{:?} lists missing child {c:?}", n.key);
        }
        assert!(n.points > 0 || n.child_mask != 0 || n.key == NodeKey::ROOT, "empty leaf {:?}", n.key);
        // Every point lies inside its node: exactly on the lattice, and in world space.
        let idx = [n.key.x, n.key.y, n.key.z];
        let (bmin, bmax) = g.node_bounds(n.key);
        for (rel, w) in ds.cube_relative_units(n).unwrap().iter().zip(ds.world_positions(n).unwrap()) {
            for a in 0..3 {
                assert_eq!(g.cell(a, rel[a] as u32, n.key.level), idx[a], "node {:?}", n.key);
                assert!(w[a] >= bmin[a] - g.scale[a] && w[a] <= bmax[a] + g.scale[a]);
            }
        }
        // Inner nodes keep the minimum distance of their level.
        if check_spacing && n.child_mask != 0 {
            let spacing = g.spacing(n.key.level);
            let mut p = ds.world_positions(n).unwrap();
            p.sort_by(|a, b| a[0].total_cmp(&b[0]));
            for i in 0..p.len() {
                for j in i + 1..p.len() {
                    if p[j][0] - p[i][0] >= spacing {
                        break;
                    }
                    let d = ((0..3).map(|a| (p[i][a] - p[j][a]).powi(2)).sum::<f64>()).sqrt();
                    assert!(d >= spacing * (1.0 - 1e-9), "node {:?}: distance {d} < spacing {spacing}", n.key);
                }
            }
        }
    }
    // Child counts add up: subtree sums from the leaves equal the total.
    fn subtree(ds: &Dataset, key: NodeKey) -> u64 {
        let n = ds.node(key).unwrap();
        u64::from(n.points) + Dataset::children(n).map(|c| subtree(ds, c)).sum::<u64>()
    }
    assert_eq!(subtree(ds, NodeKey::ROOT), total);
    assert_eq!(total, ds.metadata.points);
    total
}

#[test]
fn invariants_hold_on_a_real_scan_for_both_samplers() {
    let dir = tmp();
    for sampling in [Sampling::Poisson, Sampling::Random] {
        let out = dir.path().join(format!("{sampling:?}"));
        let opts = ConvertOptions { sampling, max_leaf_points: 1000, max_chunk_points: Some(20_000), ..small_opts() };
        convert_to(&[data("autzen_trim.laz")], &out, &opts);
        let ds = Dataset::open(&out).unwrap();
        assert!(ds.metadata.levels >= 4, "a real tree: {} levels", ds.metadata.levels);
        assert_eq!(check_invariants(&ds, sampling == Sampling::Poisson), 110_000);
    }
}

#[test]
fn the_dataset_does_not_depend_on_chunking_or_threads() {
    let dir = tmp();
    let convert = |name: &str, chunk: u64, threads: usize| {
        let out = dir.path().join(name);
        let opts = ConvertOptions { max_leaf_points: 500, max_chunk_points: Some(chunk), threads, ..small_opts() };
        let r = convert_to(&[data("autzen_trim.laz")], &out, &opts);
        (Dataset::open(&out).unwrap(), r.chunks)
    };
    let (a, ca) = convert("a", 1_000_000, 1);
    let (b, cb) = convert("b", 3_000, 2);
    assert_eq!(ca, 1);
    assert!(cb > 10, "{cb} chunks");
    assert_same_dataset(&a, &b);
}

pub fn assert_same_dataset(a: &Dataset, b: &Dataset) {
    assert_eq!(a.nodes.len(), b.nodes.len());
    for (na, nb) in a.nodes.iter().zip(&b.nodes) {
        assert_eq!((na.key, na.child_mask, na.points), (nb.key, nb.child_mask, nb.points));
        for i in 0..a.metadata.attributes.len() {
            assert!(
                a.read_block(na, i).unwrap() == b.read_block(nb, i).unwrap(),
                "node {:?} attribute {i} differs",
                na.key
            );
        }
    }
}

fn convert_points(points: &[[f64; 3]], scale: f64, offset: [f64; 3]) -> (tempfile::TempDir, Dataset) {
    let dir = tmp();
    let las = dir.path().join("in.las");
    write_las(&las, points, [scale; 3], offset);
    let out = dir.path().join("out");
    convert_to(std::slice::from_ref(&las), &out, &small_opts());
    let ds = Dataset::open(&out).unwrap();
    check_invariants(&ds, true);
    // Exported coordinates are the input's.
    let back = dir.path().join("back.las");
    pointao::dataset::export(&ds, &back, &Default::default(), false).unwrap();
    assert_eq!(world_points(&las, scale), world_points(&back, scale));
    (dir, ds)
}

#[test]
fn one_point() {
    let (_d, ds) = convert_points(&[[550_000.123, 4_180_000.456, 12.5]], 0.001, [550_000.0, 4_180_000.0, 0.0]);
    assert_eq!(ds.metadata.points, 1);
    assert_eq!(ds.nodes.len(), 1);
    let b = ds.metadata.bounds.unwrap();
    assert_eq!(b.min, b.max);
    assert!((b.min[0] - 550_000.123).abs() < 1e-6);
}

#[test]
fn zero_points() {
    let dir = tmp();
    let las = dir.path().join("empty.las");
    write_las(&las, &[], [0.01; 3], [0.0; 3]);
    let out = dir.path().join("out");
    let r = convert_to(&[las], &out, &small_opts());
    assert_eq!(r.points, 0);
    let ds = Dataset::open(&out).unwrap();
    assert_eq!(ds.metadata.points, 0);
    assert!(ds.metadata.bounds.is_none());
    let info = serde_json::to_value(pointao::info::info(&out).unwrap()).unwrap();
    assert_eq!(info["points"], 0);
    let back = dir.path().join("back.las");
    assert_eq!(pointao::dataset::export(&ds, &back, &Default::default(), false).unwrap().points, 0);
}

#[test]
fn a_million_identical_points_do_not_split_forever() {
    let pts = vec![[100.0, 200.0, 300.0]; 1_000_000];
    let dir = tmp();
    let las = dir.path().join("dup.las");
    write_las(&las, &pts, [0.01; 3], [0.0; 3]);
    let out = dir.path().join("out");
    let r = convert_to(&[las], &out, &ConvertOptions { threads: 2, ..ConvertOptions::default() });
    assert_eq!(r.points, 1_000_000);
    let ds = Dataset::open(&out).unwrap();
    assert!(ds.metadata.levels <= 1 + pointao::dataset::MAX_LEVEL as u32);
    check_invariants(&ds, false);
}

#[test]
fn duplicates_mixed_with_a_spread_cloud() {
    let mut pts: Vec<[f64; 3]> = (0..20_000).map(|i| [(i % 150) as f64, (i / 150) as f64, (i % 7) as f64]).collect();
    pts.extend(std::iter::repeat_n([10.0, 10.0, 1.0], 50_000));
    let (_d, ds) = convert_points(&pts, 0.01, [0.0; 3]);
    assert!(ds.metadata.levels > 2);
}

#[test]
fn coordinates_at_1e7_with_millimetre_scale() {
    let pts: Vec<[f64; 3]> = (0..5000)
        .map(|i| [1e7 + (i % 71) as f64 * 0.013, -1e7 + (i / 71) as f64 * 0.017, 1e7 + (i % 13) as f64 * 0.001])
        .collect();
    let (_d, ds) = convert_points(&pts, 0.001, [1e7, -1e7, 1e7]);
    let b = ds.metadata.bounds.unwrap();
    assert!((b.min[0] - 1e7).abs() < 1e-6 && (b.min[1] + 1e7).abs() < 1e-6);
    // Node-relative positions are small integers: nothing large reaches a reader.
    let root = ds.root().unwrap();
    assert!(ds
        .read_block(root, 0)
        .unwrap()
        .chunks_exact(4)
        .all(|c| u32::from_le_bytes(c.try_into().unwrap()) < 1_000_000));
}

#[test]
fn a_millimetre_wide_cloud() {
    let pts: Vec<[f64; 3]> =
        (0..3000).map(|i| [5.0 + (i % 2) as f64 * 0.001, 5.0, 5.0 + (i % 3) as f64 * 0.0005]).collect();
    let (_d, ds) = convert_points(&pts, 0.0001, [0.0; 3]);
    assert_eq!(ds.metadata.points, 3000);
}

#[test]
fn tiles_with_mixed_scales_and_offsets_merge_exactly() {
    let dir = tmp();
    let a: Vec<[f64; 3]> =
        (0..3000).map(|i| [1000.0 + (i % 50) as f64 * 0.01, 2000.0 + (i / 50) as f64 * 0.01, 5.0]).collect();
    let b: Vec<[f64; 3]> =
        (0..3000).map(|i| [1001.0 + (i % 50) as f64 * 0.001, 2000.5 + (i / 50) as f64 * 0.003, 6.123]).collect();
    let (pa, pb) = (dir.path().join("a.las"), dir.path().join("b.las"));
    write_las(&pa, &a, [0.01; 3], [1000.0, 2000.0, 0.0]);
    write_las(&pb, &b, [0.001; 3], [0.0, 0.0, 0.0]);
    let out = dir.path().join("out");
    let r = convert_to(&[pa.clone(), pb.clone()], &out, &small_opts());
    assert_eq!(r.points, 6000);
    assert!(r.notes.iter().any(|n| n.contains("scale")));
    let ds = Dataset::open(&out).unwrap();
    check_invariants(&ds, true);
    assert_eq!(ds.metadata.grid.scale, [0.001; 3]);
    let back = dir.path().join("back.las");
    pointao::dataset::export(&ds, &back, &Default::default(), false).unwrap();
    let mut want = world_points(&pa, 0.001);
    want.extend(world_points(&pb, 0.001));
    want.sort();
    assert_eq!(want, world_points(&back, 0.001));
}

#[test]
fn tiles_of_different_point_formats_merge() {
    let dir = tmp();
    let out = dir.path().join("out");
    let r = convert_to(&[data("formats/pt1_v0.las"), data("formats/pt2_v0.las")], &out, &small_opts());
    assert_eq!(r.points, 1000);
    let ds = Dataset::open(&out).unwrap();
    assert_eq!(ds.metadata.point_format, 3, "gps time and colour together");
    check_invariants(&ds, true);
}

/// Converts a synthetic scene in a child process and returns (dataset, peak RSS).
fn convert_with_limit(scene: &std::path::Path, out: &std::path::Path, limit: &str) -> (Dataset, u64) {
    let o = std::process::Command::new(bin())
        .args(["convert", "--json", "--force", "--memory-limit", limit, "--threads", "2"])
        .arg(scene)
        .arg("-o")
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    (Dataset::open(out).unwrap(), v["peak_rss_bytes"].as_u64().unwrap())
}

#[test]
fn a_small_memory_limit_gives_the_same_dataset_and_holds() {
    let dir = tmp();
    let scene = dir.path().join("scene.las");
    let config = pointao::synth::SynthConfig { points: 1_500_000, seed: 3, ..Default::default() };
    pointao::synth::write_scene(&scene, &config, &mut |_| {}).unwrap();
    let (small, small_peak) = convert_with_limit(&scene, &dir.path().join("small"), "96M");
    let (large, large_peak) = convert_with_limit(&scene, &dir.path().join("large"), "4G");
    assert!(small.metadata.settings.max_chunk_points < large.metadata.settings.max_chunk_points);
    assert_same_dataset(&small, &large);
    assert!(small_peak < 96 << 20, "peak RSS {} MiB over the 96 MiB limit", small_peak >> 20);
    assert!(small_peak < large_peak, "the limit changes the plan: {small_peak} vs {large_peak}");
    check_invariants(&small, true);
}

/// The plan holds at any input size: four times the points (and chunks)
/// under the same small limit stays under it too, and the peak does not grow
/// with the input (the distribution buffers share a fixed budget).
#[test]
fn a_small_memory_limit_holds_at_two_input_sizes() {
    let dir = tmp();
    let mut peaks = Vec::new();
    for points in [1_500_000, 6_000_000] {
        let scene = dir.path().join(format!("scene-{points}.las"));
        let config = pointao::synth::SynthConfig { points, seed: 5, ..Default::default() };
        pointao::synth::write_scene(&scene, &config, &mut |_| {}).unwrap();
        let (ds, peak) = convert_with_limit(&scene, &dir.path().join(format!("out-{points}")), "96M");
        assert_eq!(ds.metadata.points, points);
        assert!(peak < 96 << 20, "{points} points: peak RSS {} MiB over the 96 MiB limit", peak >> 20);
        peaks.push(peak);
        std::fs::remove_file(&scene).unwrap();
    }
    assert!(
        peaks[1] as f64 <= 1.25 * peaks[0] as f64,
        "4x the points raised the peak from {} to {} MiB",
        peaks[0] >> 20,
        peaks[1] >> 20
    );
}

#[test]
fn a_memory_limit_below_the_fixed_costs_is_refused() {
    let dir = tmp();
    let o = std::process::Command::new(bin())
        .args(["convert", "-q", "--memory-limit", "10M"])
        .arg(data("simple.las"))
        .arg("-o")
        .arg(dir.path().join("out"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("too small"));
}
