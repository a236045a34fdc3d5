//! The conversion's phases run one by one on real files.

use super::*;

/// A LAS 1.2 file of format 0 with `xs` as its points' x (y = z = 0), scale 1.
fn write(path: &Path, xs: &[f64]) {
    let mut b = las::Builder::from((1, 2));
    b.transforms = las::Vector { x: las::Transform { scale: 1.0, offset: 0.0 }, ..Default::default() };
    b.transforms.y.scale = 1.0;
    b.transforms.z.scale = 1.0;
    let mut w = las::Writer::from_path(path, b.into_header().unwrap()).unwrap();
    for &x in xs {
        w.write_point(las::Point { x, return_number: 1, number_of_returns: 1, ..Default::default() }).unwrap();
    }
    w.close().unwrap();
}

#[test]
fn a_file_changed_between_count_and_distribute_is_a_chunk_count_error() {
    let d = tempfile::tempdir().unwrap();
    let las = d.path().join("a.las");
    write(&las, &(0..1000).map(f64::from).collect::<Vec<_>>());
    let files = vec![InputFile::open(&las).unwrap()];
    let schema = Schema::for_inputs(&files, None, None).unwrap();
    let grid = header_grid(&files, &schema).unwrap();
    let progress = Progress::new(false);
    let counts =
        count::count(&files, &count::Share::all(&files, &grid), &[], &schema, &grid, 2, 256, &progress).unwrap();
    let plan = count::plan_chunks(&counts, 100);
    // Rewritten with as many points, but some far outside the cube counted
    // (which once wrapped into an out-of-range cell index: a panic).
    write(&las, &(0..1000).map(|i| f64::from(i) * 1e6).collect::<Vec<_>>());
    let chunks = d.path().join("chunks");
    std::fs::create_dir(&chunks).unwrap();
    let owned = vec![true; plan.chunks.len()];
    let sources = distribute::Sources { inputs: &files, tiles: &[0], owned: &owned };
    let e = distribute::distribute(&sources, &schema, &grid, &plan, &chunks, 2, 256, 1 << 16, &progress).unwrap_err();
    assert!(matches!(e, ConvertError::ChunkCount { .. }), "{e}");
    assert!(e.to_string().contains("an input file changed during the conversion"), "{e}");
}
