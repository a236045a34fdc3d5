//! The preprocessor: LAS/LAZ tiles → octree dataset, out of core.
//!
//! [`convert`] reads as the list of its phases:
//!
//! 1. **open**: check every input header; agree on one schema (point format, a
//!    lattice per axis that holds every tile exactly, [`lattice`]) and one CRS ([`crs`]);
//! 2. **count**: count points into a coarse grid ([`count`]), find tight bounds;
//! 3. **distribute**: write each point into the file of its chunk ([`distribute`]);
//! 4. **index**: build and sample each chunk's subtree in memory, in parallel ([`index`]);
//! 5. **upper**: sample the levels above the chunks ([`upper`]);
//! 6. **finish**: write hierarchy and metadata, rename the staging folder into place.
//!
//! Memory is bounded by `--memory-limit`, split between the batches in flight,
//! the distribution buffers and the chunks being indexed; the chunk size follows
//! from it. Everything is written into a staging folder ([`crate::staging`])
//! that is renamed into place only when complete, so a failed or killed run
//! never leaves something that looks like a dataset, and `--force` loses the
//! old dataset only on success.

mod batches;
mod budget;
pub mod count;
mod crs;
pub mod distribute;
mod error;
pub mod extra;
pub mod index;
pub mod lattice;
mod output;
pub mod sampler;
pub mod schema;
mod sort;
mod spill;
pub mod subset;
mod upper;
mod writer;

pub use error::ConvertError;
pub use sampler::Sampling;

use crate::dataset::{
    block_checksum, grid::MAX_CUBE_UNITS, hex, write_pages, AttributeKind, Bounds, Grid, HeaderFields, HierarchyPages,
    Metadata, NodeKey, NodeRecord, Settings, SourceFile, StoredAttribute, StoredVlr, FLAT_FORMAT_VERSION, FORMAT_NAME,
    FORMAT_VERSION, HIERARCHY_FILE, METADATA_FILE, OCTREE_FILE, PAGE_LEVELS, UNCOMPRESSED_FORMAT_VERSION,
};
use crate::input::InputFile;
use crate::progress::Progress;
use crate::staging::Replace;
use budget::Budget;
use crossbeam::channel::unbounded;
use index::{chunk_rule, Indexer, PointSet, Workspace};
use sampler::Sampler;
use schema::Schema;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;
use writer::{BlockEncoding, OctreeWriter};

/// How to convert.
#[derive(Debug, Clone)]
pub struct ConvertOptions {
    /// Attributes to store besides positions; `None`: everything the input has.
    pub attributes: Option<Vec<AttributeKind>>,
    pub sampling: Sampling,
    /// Peak memory the conversion plans for, bytes.
    pub memory_limit: u64,
    pub threads: usize,
    /// Replace an existing dataset at the output path.
    pub force: bool,
    /// Also remove other hosts' staging folders beside the output older than this.
    pub clean_stale: Option<std::time::Duration>,
    pub progress: bool,
    /// Nodes with more points are split (unless at the deepest level or all duplicates).
    pub max_leaf_points: usize,
    /// Overrides the chunk size derived from the memory limit (tests, tuning).
    pub max_chunk_points: Option<u64>,
    /// Store every point on this scale per axis (offsets: the first tile's),
    /// rounding those that are not on it; the report says how far they moved.
    pub rescale: Option<[f64; 3]>,
    /// Merge tiles whose coordinate systems differ (with a warning) instead of refusing.
    pub ignore_crs_mismatch: bool,
    /// Compress node blocks (format version 3); off writes version 2, whose
    /// blocks are the raw per-attribute arrays (readable by older builds and
    /// by tools that map them directly, and a little faster to convert).
    pub compression: bool,
    /// With compression: store the hierarchy in pages a viewer reads on
    /// demand (format version 4); off writes one flat hierarchy (version 3).
    pub paging: bool,
    /// Measure each phase's peak RSS (the benches): resets the process's peak
    /// counter at each phase, so tools outside (`time -v`, `getrusage`) then
    /// see only the last phase's peak. Off for `convert`.
    pub phase_memory: bool,
}

impl Default for ConvertOptions {
    fn default() -> Self {
        ConvertOptions {
            attributes: None,
            sampling: Sampling::Poisson,
            memory_limit: 2 << 30,
            threads: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(2),
            force: false,
            clean_stale: None,
            progress: false,
            max_leaf_points: 20_000,
            max_chunk_points: None,
            rescale: None,
            ignore_crs_mismatch: false,
            compression: true,
            paging: true,
            phase_memory: false,
        }
    }
}

/// What a conversion did, for the summary line and `bench convert`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ConvertReport {
    pub points: u64,
    pub nodes: u64,
    pub levels: u32,
    pub chunks: usize,
    pub max_chunk_points: u64,
    pub octree_bytes: u64,
    pub dataset_bytes: u64,
    /// The phases in pipeline order.
    pub phases: Vec<Phase>,
    /// Peak resident memory, bytes (Linux): with `phase_memory` the largest
    /// phase peak, else the process's own peak so far (what `time -v` shows).
    pub peak_rss_bytes: Option<u64>,
    /// Resident memory when the conversion began (what the process held before), bytes.
    pub start_rss_bytes: Option<u64>,
    pub seconds: f64,
    pub notes: Vec<String>,
    /// What is legal but suspicious (the same file twice, header counts that
    /// disagree, points moved by `--rescale`, …), one line each.
    pub warnings: Vec<String>,
}

/// One phase of a conversion: its wall time and the peak resident memory while it ran.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Phase {
    pub name: String,
    pub seconds: f64,
    /// Peak RSS from the phase's start to its end (Linux `VmHWM`, reset between
    /// phases), bytes; only with [`ConvertOptions::phase_memory`].
    pub peak_rss_bytes: Option<u64>,
}

/// Converts `inputs` (files or folders of LAS/LAZ) into a dataset at `out`.
pub fn convert(inputs: &[PathBuf], out: &Path, opts: &ConvertOptions) -> Result<ConvertReport, ConvertError> {
    let started = Instant::now();
    let mut phases = Vec::new();
    // Before the first phase and after each: hand freed heap back (what an
    // earlier conversion in the same process left too: `bench scale`), and
    // with `phase_memory` restart the peak, so each phase's peak is its own
    // and `bench convert` can say which phase memory comes from.
    let next_phase = || {
        crate::memory::release_free();
        if opts.phase_memory {
            crate::memory::reset_peak();
        }
    };
    next_phase();
    let start_rss_bytes = crate::memory::rss_bytes();
    let mut phase = |name: &str, t: Instant| {
        let peak_rss_bytes = opts.phase_memory.then(crate::memory::peak_rss_bytes).flatten();
        phases.push(Phase { name: name.to_string(), seconds: t.elapsed().as_secs_f64(), peak_rss_bytes });
        next_phase();
    };
    let progress = Progress::new(opts.progress);

    // 1. open
    let t = Instant::now();
    if opts.threads == 0 {
        let available = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
        return Err(ConvertError::NoThreads { available });
    }
    if let Some(&scale) = opts.rescale.iter().flatten().find(|s| !(s.is_finite() && **s > 0.0)) {
        return Err(ConvertError::Rescale { scale });
    }
    let staging = output::prepare(out, Replace { force: opts.force, clean_stale: opts.clean_stale })?;
    let paths = crate::input::expand_inputs(inputs)?;
    if paths.is_empty() {
        return Err(ConvertError::NoInput);
    }
    let mut warnings = repeated_files(&paths);
    let files = paths.iter().map(|p| InputFile::open(p)).collect::<Result<Vec<_>, _>>()?;
    warnings.extend(files.iter().flat_map(|f| f.warnings.iter().cloned()));
    let crs = crs::choose(&files, opts.ignore_crs_mismatch)?;
    warnings.extend(crs.warnings.iter().cloned());
    let schema = Schema::for_inputs(&files, opts.attributes.as_deref(), opts.rescale)?;
    let total: u64 = files.iter().map(|f| f.points()).sum();
    let mut grid = header_grid(&files, &schema)?;
    let budget = Budget::new(opts, schema.record_len, count::grid_level(&grid, total))?;
    phase("open", t);

    // 2. count
    let t = Instant::now();
    progress.phase("counting", total);
    let spills = files
        .iter()
        .enumerate()
        .map(|(i, f)| f.compressed.then(|| spill::Spill::create(f, staging.path(), i)).transpose())
        .collect::<Result<Vec<_>, _>>()?;
    let mut counts = count::count(&files, &spills, &schema, &grid, opts.threads, budget.batch_points, &progress)?;
    // From here on, LAZ tiles are read from their decoded spills.
    let decoded = files
        .iter()
        .zip(&spills)
        .map(|(f, s)| match s {
            Some(s) => s.reopen(),
            None => Ok(f.clone()),
        })
        .collect::<Result<Vec<_>, _>>()?;
    if counts.outside {
        // Some header bounds do not hold the points: grid the tight bounds and count again.
        let (lo, hi) = counts.tight.expect("points exist when one is outside");
        grid = checked_grid(&files[0].path, &schema, lo, hi)?;
        progress.phase("recounting", total);
        counts = count::count(&decoded, &[], &schema, &grid, opts.threads, budget.batch_points, &progress)?;
    }
    let mut notes = schema.notes.clone();
    warnings.extend(schema.warnings.iter().cloned());
    match opts.rescale {
        Some(scale) if counts.moved > 0.0 => warnings.push(format!(
            "--rescale: stored on scale {scale:?}; points moved by at most {:.3e} world units",
            counts.moved
        )),
        Some(scale) => notes.push(format!("--rescale: every point is on scale {scale:?} already; none moved")),
        None => {}
    }
    let plan = count::plan_chunks(&counts, budget.max_chunk_points);
    let buffer_bytes = budget.buffer_bytes(plan.chunks.len());
    phase("count", t);

    // 3. distribute
    let t = Instant::now();
    let chunk_dir = staging.path().join("chunks");
    std::fs::create_dir(&chunk_dir).map_err(|e| ConvertError::output(&chunk_dir, e))?;
    progress.phase("distributing", total);
    distribute::distribute(
        &decoded,
        &schema,
        &grid,
        &plan,
        &chunk_dir,
        opts.threads,
        budget.batch_points,
        buffer_bytes,
        &progress,
    )?;
    for s in spills.iter().flatten() {
        std::fs::remove_file(&s.path).map_err(|e| ConvertError::output(&s.path, e))?;
    }
    phase("distribute", t);

    // 4. index, 5. upper: the levels above the chunks, 6. finish: hierarchy and metadata.
    let t = Instant::now();
    progress.phase("indexing", total);
    let encoding = match opts.compression {
        true => BlockEncoding::Compressed(schema.stored.iter().map(|f| (f.kind.content(f.size), f.size)).collect()),
        false => BlockEncoding::Raw,
    };
    let writer = OctreeWriter::start(&staging.path().join(OCTREE_FILE), budget.writer_backlog, encoding)?;
    let indexed = (|| -> Result<Instant, ConvertError> {
        let store = upper::ResidueStore::create(&staging.path().join("residues.bin"), schema.record_len)?;
        let residues = index_chunks(&plan, &chunk_dir, &grid, &schema, opts, &writer, &store, &progress)?;
        std::fs::remove_dir_all(&chunk_dir).map_err(|e| ConvertError::output(&chunk_dir, e))?;
        phase("index", t);
        let t = Instant::now();
        upper::index_upper_levels(
            residues,
            &store,
            &grid,
            &schema.stored,
            opts,
            &writer,
            &budget.upper(schema.record_len),
        )?;
        store.remove()?;
        phase("upper", t);
        Ok(Instant::now())
    })();
    // The writer's own error (a full disk under octree.bin) wins over what the senders saw.
    let (t, (mut records, octree_bytes)) = writer.finish(indexed)?;
    if records.is_empty() {
        records.push(NodeRecord {
            key: NodeKey::ROOT,
            child_mask: 0,
            points: 0,
            blocks: vec![(0, 0); schema.stored.len()],
            checksums: vec![block_checksum(&[]); schema.stored.len()],
        });
    }
    records.sort_by_key(|r| (r.key.level, r.key.morton()));
    let version = match (opts.compression, opts.paging) {
        (false, _) => UNCOMPRESSED_FORMAT_VERSION,
        (true, false) => FLAT_FORMAT_VERSION,
        (true, true) => FORMAT_VERSION,
    };
    let (hierarchy, pages) = if version >= 4 {
        let (bytes, root, pages) = write_pages(&records);
        let paged = HierarchyPages { levels_per_page: PAGE_LEVELS, pages, bytes: bytes.len() as u64, root };
        (bytes, Some(paged))
    } else {
        let mut hierarchy = Vec::with_capacity(records.len() * NodeRecord::record_size(schema.stored.len(), true));
        for r in &records {
            r.write_to(&mut hierarchy);
        }
        (hierarchy, None)
    };
    let hier_path = staging.path().join(HIERARCHY_FILE);
    std::fs::write(&hier_path, &hierarchy).map_err(|e| ConvertError::output(&hier_path, e))?;
    let stored_points: u64 = records.iter().map(|r| u64::from(r.points)).sum();
    if stored_points != total {
        return Err(ConvertError::PointsLost { stored: stored_points, read: total });
    }
    let levels = records.iter().map(|r| u32::from(r.key.level)).max().unwrap_or(0) + 1;
    let metadata = build_metadata(
        &files,
        &schema,
        &crs,
        &grid,
        &counts,
        opts,
        &budget,
        records.len() as u64,
        levels,
        octree_bytes,
        version,
        pages,
    );
    let meta_path = staging.path().join(METADATA_FILE);
    let json = serde_json::to_string_pretty(&metadata)
        .map_err(|source| ConvertError::Metadata { path: meta_path.clone(), source })?;
    std::fs::write(&meta_path, json).map_err(|e| ConvertError::output(&meta_path, e))?;
    let dataset_bytes =
        octree_bytes + hierarchy.len() as u64 + std::fs::metadata(&meta_path).map(|m| m.len()).unwrap_or(0);
    staging.commit()?;
    phase("finish", t);
    progress.finish();

    let peak_rss_bytes = match opts.phase_memory {
        true => phases.iter().filter_map(|p| p.peak_rss_bytes).max(),
        false => crate::memory::peak_rss_bytes(),
    };
    Ok(ConvertReport {
        peak_rss_bytes,
        start_rss_bytes,
        points: total,
        nodes: records.len() as u64,
        levels,
        chunks: plan.chunks.len(),
        max_chunk_points: budget.max_chunk_points,
        octree_bytes,
        dataset_bytes,
        phases,
        seconds: started.elapsed().as_secs_f64(),
        notes,
        warnings,
    })
}

/// A warning for each input that is an earlier one again (same canonical path,
/// or the same device and inode through a link): its points would be stored twice.
fn repeated_files(paths: &[PathBuf]) -> Vec<String> {
    use std::os::unix::fs::MetadataExt;
    let mut seen: HashMap<(u64, u64), &PathBuf> = HashMap::new();
    let mut warnings = Vec::new();
    for p in paths {
        let Ok(m) = std::fs::metadata(p) else { continue };
        match seen.get(&(m.dev(), m.ino())) {
            Some(first) if *first == p => {
                warnings.push(format!("{} is given twice: its points are stored twice", p.display()))
            }
            Some(first) => warnings.push(format!(
                "{} is the same file as {}: its points are stored twice",
                p.display(),
                first.display()
            )),
            None => {
                seen.insert((m.dev(), m.ino()), p);
            }
        }
    }
    warnings
}

/// The grid from the inputs' header bounds (validated later by the count pass).
fn header_grid(files: &[InputFile], schema: &Schema) -> Result<Grid, ConvertError> {
    let mut lo = [i64::MAX; 3];
    let mut hi = [i64::MIN; 3];
    for f in files.iter().filter(|f| f.points() > 0) {
        let b = f.header.bounds();
        let (bmin, bmax) = ([b.min.x, b.min.y, b.min.z], [b.max.x, b.max.y, b.max.z]);
        for a in 0..3 {
            let to_units = |v: f64| (v - schema.offset[a]) / schema.scale[a];
            let (l, h) = (to_units(bmin[a]).floor(), to_units(bmax[a]).ceil());
            if !(l.is_finite() && h.is_finite()) || l > h || (h - l) > 4.0e9 {
                // Nonsense header bounds: start from a unit cube and let counting find the truth.
                lo = [0; 3];
                hi = [0; 3];
                return checked_grid(&f.path, schema, lo, hi);
            }
            lo[a] = lo[a].min(l as i64);
            hi[a] = hi[a].max(h as i64);
        }
    }
    if lo[0] > hi[0] {
        lo = [0; 3];
        hi = [0; 3];
    }
    match checked_grid(&files[0].path, schema, lo, hi) {
        // Header bounds are f64 and rounded outwards here: a scan spanning
        // all 2^32 steps can look a step or two wider. Counting finds the
        // tight bounds, which are checked again (and refused if truly too wide).
        Err(ConvertError::Extent { .. }) => checked_grid(&files[0].path, schema, [0; 3], [0; 3]),
        grid => grid,
    }
}

/// The grid of lattice box `lo..=hi`, if its points fit: at most 2^32 steps
/// per axis (a point is a u32 offset from the cube's corner), and a cube
/// (as wide in world units as the widest axis) of at most 2^43 steps per axis.
fn checked_grid(path: &Path, schema: &Schema, lo: [i64; 3], hi: [i64; 3]) -> Result<Grid, ConvertError> {
    for (a, axis) in ['x', 'y', 'z'].into_iter().enumerate() {
        let span = (i128::from(hi[a]) - i128::from(lo[a]) + 1).max(1) as u128;
        if span > 1 << 32 {
            return Err(ConvertError::Extent { path: path.to_path_buf(), axis, span, scale: schema.scale[a] });
        }
    }
    let grid = Grid::new(schema.scale, schema.offset, lo, hi);
    if let Some(a) = (0..3).find(|&a| grid.size_units[a] > MAX_CUBE_UNITS) {
        // In f64: the cube's width in steps of a fine axis can pass u64 (a scale of 1e300 on another axis).
        let width = (0..3).map(|b| (hi[b] - lo[b] + 1) as f64 * schema.scale[b]).fold(0.0, f64::max);
        return Err(ConvertError::CubeExtent {
            path: path.to_path_buf(),
            axis: ['x', 'y', 'z'][a],
            span: width / schema.scale[a],
            scale: schema.scale[a],
        });
    }
    Ok(grid)
}

/// Indexes every chunk on the worker threads, largest first; the chunk roots'
/// residues go to `store` as each chunk finishes, so they never pile up in memory.
#[allow(clippy::too_many_arguments)]
fn index_chunks(
    plan: &count::ChunkPlan,
    dir: &Path,
    grid: &Grid,
    schema: &Schema,
    opts: &ConvertOptions,
    writer: &OctreeWriter,
    store: &upper::ResidueStore,
    progress: &Progress,
) -> Result<Vec<upper::Pending>, ConvertError> {
    let mut order: Vec<usize> = (0..plan.chunks.len()).collect();
    order.sort_by_key(|&i| std::cmp::Reverse(plan.chunks[i].points));
    let (tx, rx) = unbounded();
    for i in order {
        tx.send(i).expect("receiver alive");
    }
    drop(tx);
    let residues = Mutex::new(Vec::with_capacity(plan.chunks.len()));
    let threads = opts.threads.max(1).min(plan.chunks.len().max(1));
    std::thread::scope(|scope| -> Result<(), ConvertError> {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                let rx = rx.clone();
                let sender = writer.sender();
                let residues = &residues;
                scope.spawn(move || -> Result<(), ConvertError> {
                    let mut sampler = Sampler::new(opts.sampling);
                    let mut work = Workspace::default();
                    let rule = chunk_rule(grid, opts.max_leaf_points);
                    for id in rx {
                        let chunk = &plan.chunks[id];
                        let path = distribute::chunk_path(dir, id);
                        let bytes = std::fs::read(&path).map_err(|e| ConvertError::output(&path, e))?;
                        let _ = std::fs::remove_file(&path);
                        let set = PointSet::from_records(bytes, schema.record_len);
                        let mut emit = |node| sender.send(node);
                        let mut indexer = Indexer {
                            grid,
                            stored: &schema.stored,
                            sampler: &mut sampler,
                            work: &mut work,
                            emit: &mut emit,
                        };
                        let residue = indexer.run(set, chunk.key, &rule)?;
                        let pending = store.put(residue)?;
                        residues.lock().map_err(|_| ConvertError::Poisoned { lock: "list of residues" })?.push(pending);
                        // Chunks differ in size, and the allocator's heaps fragment with them:
                        // without this the RSS creeps up with the number of chunks (~90 MiB
                        // over the 458 chunks of a 150M-point input), not with the plan.
                        crate::memory::release_free();
                        progress.inc(chunk.points);
                    }
                    Ok(())
                })
            })
            .collect();
        for w in workers {
            w.join().map_err(|_| ConvertError::Panicked { thread: "indexing" })??;
        }
        Ok(())
    })?;
    residues.into_inner().map_err(|_| ConvertError::Poisoned { lock: "list of residues" })
}

#[allow(clippy::too_many_arguments)]
fn build_metadata(
    files: &[InputFile],
    schema: &Schema,
    crs: &crs::Choice,
    grid: &Grid,
    counts: &count::Counts,
    opts: &ConvertOptions,
    budget: &Budget,
    nodes: u64,
    levels: u32,
    octree_bytes: u64,
    version: u32,
    hierarchy_pages: Option<HierarchyPages>,
) -> Metadata {
    let world = |u: [i64; 3]| -> [f64; 3] { std::array::from_fn(|a| u[a] as f64 * grid.scale[a] + grid.offset[a]) };
    let mut vlrs = Vec::new();
    let mut seen = std::collections::HashSet::new();
    // The extra-bytes VLR goes where the first tile's was.
    let mut eb_placed = false;
    for (i, f) in files.iter().enumerate() {
        for (v, extended) in f.descriptive_vlrs() {
            let is_eb = v.user_id == "LASF_Spec" && v.record_id == 4;
            // One CRS: the records of the file the dataset's CRS comes from;
            // one extra-bytes description: the union's, below.
            if is_eb {
                if let Some(data) = schema.extra_vlr.as_ref().filter(|_| !eb_placed) {
                    vlrs.push(StoredVlr {
                        user_id: v.user_id.clone(),
                        record_id: v.record_id,
                        description: v.description.clone(),
                        extended,
                        data_hex: hex(data),
                    });
                }
                eb_placed = true;
                continue;
            }
            if v.is_crs() && crs.source != Some(i) {
                continue;
            }
            if seen.insert((v.user_id.clone(), v.record_id, v.data.clone())) {
                vlrs.push(StoredVlr {
                    user_id: v.user_id.clone(),
                    record_id: v.record_id,
                    description: v.description.clone(),
                    extended,
                    data_hex: hex(&v.data),
                });
            }
        }
    }
    if let Some(data) = schema.extra_vlr.as_ref().filter(|_| !eb_placed) {
        vlrs.push(StoredVlr {
            user_id: "LASF_Spec".into(),
            record_id: 4,
            description: "Extra Bytes Record".into(),
            extended: false,
            data_hex: hex(data),
        });
    }
    Metadata {
        format: FORMAT_NAME.into(),
        version,
        points: files.iter().map(|f| f.points()).sum(),
        bounds: counts.tight.map(|(lo, hi)| Bounds { min: world(lo), max: world(hi) }),
        grid: *grid,
        root_spacing: grid.spacing(0),
        point_format: schema.format_id,
        las_version: format!("{}.{}", schema.las_version.0, schema.las_version.1),
        extra_bytes: schema.extra_bytes,
        attributes: schema.stored.iter().map(|&f| StoredAttribute::from(f)).collect(),
        nodes,
        levels,
        hierarchy_record_size: NodeRecord::record_size(schema.stored.len(), true),
        hierarchy_pages,
        octree_bytes,
        sources: files
            .iter()
            .map(|f| SourceFile {
                path: f.path.display().to_string(),
                points: f.points(),
                point_format: f.format_id,
                las_version: f.header.version().to_string(),
                compressed: f.compressed,
            })
            .collect(),
        crs: crs.crs.clone(),
        vlrs,
        header: HeaderFields::merge(files.iter().map(|f| &f.header)),
        settings: Settings {
            sampling: opts.sampling.name().into(),
            max_leaf_points: u32::try_from(opts.max_leaf_points).unwrap_or(u32::MAX),
            max_chunk_points: budget.max_chunk_points,
            memory_limit: opts.memory_limit,
            threads: opts.threads,
        },
    }
}

#[cfg(test)]
mod tests;
