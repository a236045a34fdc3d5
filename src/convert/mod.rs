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
pub mod distributed;
mod error;
pub mod extra;
pub mod index;
pub mod lattice;
mod output;
pub mod place;
pub mod sampler;
pub mod schema;
mod sort;
mod spill;
pub mod subset;
mod upper;
mod writer;

pub use distributed::{
    convert_subset, count_share, merge, plan, CountShareReport, MergeReport, PlanReport, SubsetReport,
};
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

/// Converts `inputs` (files or folders of LAS/LAZ) into a dataset at `out`:
/// the plan of one subset ([`subset::assign`] with one subset), that subset
/// run ([`run_share`]), and its merge ([`merge_levels`], [`write_dataset`]),
/// the path `plan`, `convert --plan --subset` and `merge` take across
/// machines, in one process and without writing a part in between.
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
    check_options(opts)?;
    let staging = output::prepare(out, Replace { force: opts.force, clean_stale: opts.clean_stale })?;
    let opened = open_inputs(inputs, opts)?;
    let total = opened.points();
    let header = header_grid(&opened.files, &opened.schema)?;
    let budget = Budget::new(opts, opened.schema.record_len, count::grid_level(&header, total))?;
    phase("open", t);

    // 2. count, and the plan: one subset owning every chunk.
    let t = Instant::now();
    let counted = count_points(&opened, header, Some(staging.path()), opts, &budget, &progress)?;
    let (mut notes, mut warnings) = (opened.schema.notes.clone(), opened.warnings.clone());
    rescale_notes(opts, &counted.counts, &mut notes, &mut warnings);
    let grid = counted.grid;
    let plan = count::plan_chunks(&counted.counts, budget.max_chunk_points);
    let owned = subset::owned(&subset::assign(&plan.chunks, 1), subset::Subset::ALL);
    phase("count", t);

    // 3. distribute, 4. index: subset 0 of 1, into the dataset's own staging folder.
    let share = Share {
        inputs: &counted.decoded,
        tiles: (0..counted.decoded.len()).collect(),
        schema: &opened.schema,
        grid: &grid,
        plan: &plan,
        owned: &owned,
        budget: &budget,
        opts,
    };
    let t = Instant::now();
    let chunk_dir = staging.path().join("chunks");
    share.distribute(&chunk_dir, &progress)?;
    for s in counted.spills.iter().flatten() {
        std::fs::remove_file(&s.path).map_err(|e| ConvertError::output(&s.path, e))?;
    }
    phase("distribute", t);

    let t = Instant::now();
    progress.phase("indexing", total);
    let writer =
        OctreeWriter::start(&staging.path().join(OCTREE_FILE), budget.writer_backlog, encoding(&opened.schema, opts))?;
    let indexed = (|| -> Result<Instant, ConvertError> {
        let store = upper::ResidueStore::create(&staging.path().join("residues.bin"), opened.schema.record_len)?;
        let groups = share.index(&chunk_dir, &writer, &store, &progress)?;
        phase("index", t);
        // 5. upper, the merge's work: the levels above the page groups.
        let t = Instant::now();
        merge_levels(groups, &store, &grid, &opened.schema, opts, &writer, &budget)?;
        store.remove()?;
        phase("upper", t);
        Ok(Instant::now())
    })();
    // The writer's own error (a full disk under octree.bin) wins over what the senders saw.
    let (t, (records, octree_bytes)) = writer.finish(indexed)?;

    // 6. finish: hierarchy and metadata.
    let info = DatasetInfo {
        files: &opened.files,
        schema: &opened.schema,
        crs: &opened.crs,
        grid: &grid,
        tight: counted.counts.tight,
        opts,
        max_chunk_points: budget.max_chunk_points,
    };
    let written = write_dataset(staging.path(), records, octree_bytes, &info)?;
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
        nodes: written.nodes,
        levels: written.levels,
        chunks: plan.chunks.len(),
        max_chunk_points: budget.max_chunk_points,
        octree_bytes,
        dataset_bytes: written.dataset_bytes,
        phases,
        seconds: started.elapsed().as_secs_f64(),
        notes,
        warnings,
    })
}

/// The options every run checks before it touches anything.
fn check_options(opts: &ConvertOptions) -> Result<(), ConvertError> {
    if opts.threads == 0 {
        let available = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
        return Err(ConvertError::NoThreads { available });
    }
    if let Some(&scale) = opts.rescale.iter().flatten().find(|s| !(s.is_finite() && **s > 0.0)) {
        return Err(ConvertError::Rescale { scale });
    }
    Ok(())
}

/// The inputs, opened and agreed on: one schema, one CRS.
struct Opened {
    files: Vec<InputFile>,
    crs: crs::Choice,
    schema: Schema,
    /// Repeated files, the inputs' own warnings, the CRS choice's and the schema's.
    warnings: Vec<String>,
}

impl Opened {
    fn points(&self) -> u64 {
        self.files.iter().map(|f| f.points()).sum()
    }
}

/// Phase 1, open: every input header, one schema, one CRS.
fn open_inputs(inputs: &[PathBuf], opts: &ConvertOptions) -> Result<Opened, ConvertError> {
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
    warnings.extend(schema.warnings.iter().cloned());
    Ok(Opened { files, crs, schema, warnings })
}

/// What the count pass found.
struct Counted {
    /// The header bounds' grid, or the tight bounds' where a point lay outside it.
    grid: Grid,
    counts: count::Counts,
    /// The inputs as the later passes read them: LAZ tiles from their decoded spills, if spilled.
    decoded: Vec<InputFile>,
    spills: Vec<Option<spill::Spill>>,
    /// Whether the header bounds held every point (no recount): then they say which tiles a subset must read.
    headers_hold: bool,
}

/// Phase 2, count; with `spill_dir`, LAZ tiles are also written there decoded, for the passes after.
fn count_points(
    opened: &Opened,
    header: Grid,
    spill_dir: Option<&Path>,
    opts: &ConvertOptions,
    budget: &Budget,
    progress: &Progress,
) -> Result<Counted, ConvertError> {
    let (files, schema) = (&opened.files, &opened.schema);
    let total = opened.points();
    progress.phase("counting", total);
    let spills = files
        .iter()
        .enumerate()
        .map(|(i, f)| match spill_dir {
            Some(dir) if f.compressed => spill::Spill::create(f, dir, i).map(Some),
            _ => Ok(None),
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mut grid = header;
    let all = count::Share::all(files, &grid);
    let mut counts = count::count(files, &all, &spills, schema, &grid, opts.threads, budget.batch_points, progress)?;
    // From here on, LAZ tiles are read from their decoded spills.
    let decoded = files
        .iter()
        .zip(&spills)
        .map(|(f, s)| match s {
            Some(s) => s.reopen(),
            None => Ok(f.clone()),
        })
        .collect::<Result<Vec<_>, _>>()?;
    let headers_hold = !counts.outside;
    if counts.outside {
        // Some header bounds do not hold the points: grid the tight bounds and count again.
        let (lo, hi) = counts.tight.expect("points exist when one is outside");
        grid = checked_grid(&files[0].path, schema, lo, hi)?;
        progress.phase("recounting", total);
        let all = count::Share::all(&decoded, &grid);
        counts = count::count(&decoded, &all, &[], schema, &grid, opts.threads, budget.batch_points, progress)?;
    }
    Ok(Counted { grid, counts, decoded, spills, headers_hold })
}

/// What `--rescale` did, as a note or a warning.
fn rescale_notes(opts: &ConvertOptions, counts: &count::Counts, notes: &mut Vec<String>, warnings: &mut Vec<String>) {
    match opts.rescale {
        Some(scale) if counts.moved > 0.0 => warnings.push(format!(
            "--rescale: stored on scale {scale:?}; points moved by at most {:.3e} world units",
            counts.moved
        )),
        Some(scale) => notes.push(format!("--rescale: every point is on scale {scale:?} already; none moved")),
        None => {}
    }
}

/// How the blocks are stored, from `--compression`.
fn encoding(schema: &Schema, opts: &ConvertOptions) -> BlockEncoding {
    match opts.compression {
        true => BlockEncoding::Compressed(schema.stored.iter().map(|f| (f.kind.content(f.size), f.size)).collect()),
        false => BlockEncoding::Raw,
    }
}

/// One subset's share of a conversion: the chunks it owns, and what reading
/// and indexing them needs. A single-machine conversion is the share owning
/// every chunk.
struct Share<'a> {
    /// The inputs this share reads (those whose bounds meet its chunks) ...
    inputs: &'a [InputFile],
    /// ... and each one's index among all inputs (the schema's tile).
    tiles: Vec<usize>,
    schema: &'a Schema,
    grid: &'a Grid,
    plan: &'a count::ChunkPlan,
    /// Per chunk of the plan: whether this share indexes it.
    owned: &'a [bool],
    budget: &'a Budget,
    opts: &'a ConvertOptions,
}

impl Share<'_> {
    fn points(&self) -> u64 {
        self.plan.chunks.iter().zip(self.owned).filter(|(_, &o)| o).map(|(c, _)| c.points).sum()
    }

    /// Phase 3, distribute: the share's points into one file a chunk under `dir`.
    fn distribute(&self, dir: &Path, progress: &Progress) -> Result<(), ConvertError> {
        std::fs::create_dir(dir).map_err(|e| ConvertError::output(dir, e))?;
        progress.phase("distributing", self.inputs.iter().map(|f| f.points()).sum());
        let owned_chunks = self.owned.iter().filter(|&&o| o).count();
        distribute::distribute(
            &distribute::Sources { inputs: self.inputs, tiles: &self.tiles, owned: self.owned },
            self.schema,
            self.grid,
            self.plan,
            dir,
            self.opts.threads,
            self.budget.batch_points,
            self.budget.buffer_bytes(owned_chunks),
            progress,
        )
    }

    /// Phase 4, index: every owned chunk, then the levels between the chunks
    /// and their page groups' roots (all of one share: a page group is never
    /// split). Returns the residues the page groups pass up.
    fn index(
        &self,
        dir: &Path,
        writer: &OctreeWriter,
        store: &upper::ResidueStore,
        progress: &Progress,
    ) -> Result<Vec<upper::Pending>, ConvertError> {
        let residues =
            index_chunks(self.plan, self.owned, dir, self.grid, self.schema, self.opts, writer, store, progress)?;
        std::fs::remove_dir_all(dir).map_err(|e| ConvertError::output(dir, e))?;
        let upper = self.budget.upper(self.schema.record_len);
        upper::index_upper_levels(
            residues,
            store,
            self.grid,
            &self.schema.stored,
            self.opts,
            writer,
            &upper,
            PAGE_LEVELS,
        )
    }
}

/// The merge's indexing: every level above the page groups, from their residues.
fn merge_levels(
    groups: Vec<upper::Pending>,
    store: &upper::ResidueStore,
    grid: &Grid,
    schema: &Schema,
    opts: &ConvertOptions,
    writer: &OctreeWriter,
    budget: &Budget,
) -> Result<(), ConvertError> {
    let left = upper::index_upper_levels(
        groups,
        store,
        grid,
        &schema.stored,
        opts,
        writer,
        &budget.upper(schema.record_len),
        0,
    )?;
    debug_assert!(left.is_empty());
    Ok(())
}

/// What the metadata is made of besides the nodes.
#[derive(Clone, Copy)]
struct DatasetInfo<'a> {
    files: &'a [InputFile],
    schema: &'a Schema,
    crs: &'a crs::Choice,
    grid: &'a Grid,
    tight: Option<([i64; 3], [i64; 3])>,
    opts: &'a ConvertOptions,
    max_chunk_points: u64,
}

/// What [`write_dataset`] wrote.
struct WrittenDataset {
    nodes: u64,
    levels: u32,
    dataset_bytes: u64,
}

/// Phase 6, finish: the hierarchy of `records` and the metadata, beside the
/// `octree.bin` of `octree_bytes` already in `dir`.
fn write_dataset(
    dir: &Path,
    mut records: Vec<NodeRecord>,
    octree_bytes: u64,
    info: &DatasetInfo,
) -> Result<WrittenDataset, ConvertError> {
    let (schema, opts) = (info.schema, info.opts);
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
    let hier_path = dir.join(HIERARCHY_FILE);
    std::fs::write(&hier_path, &hierarchy).map_err(|e| ConvertError::output(&hier_path, e))?;
    let total: u64 = info.files.iter().map(|f| f.points()).sum();
    let stored_points: u64 = records.iter().map(|r| u64::from(r.points)).sum();
    if stored_points != total {
        return Err(ConvertError::PointsLost { stored: stored_points, read: total });
    }
    let levels = records.iter().map(|r| u32::from(r.key.level)).max().unwrap_or(0) + 1;
    let metadata = build_metadata(info, records.len() as u64, levels, octree_bytes, version, pages);
    let meta_path = dir.join(METADATA_FILE);
    let json = serde_json::to_string_pretty(&metadata)
        .map_err(|source| ConvertError::Metadata { path: meta_path.clone(), source })?;
    std::fs::write(&meta_path, json).map_err(|e| ConvertError::output(&meta_path, e))?;
    let dataset_bytes =
        octree_bytes + hierarchy.len() as u64 + std::fs::metadata(&meta_path).map(|m| m.len()).unwrap_or(0);
    Ok(WrittenDataset { nodes: records.len() as u64, levels, dataset_bytes })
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

/// Indexes every `owned` chunk on the worker threads, largest first; the chunk roots'
/// residues go to `store` as each chunk finishes, so they never pile up in memory.
#[allow(clippy::too_many_arguments)]
fn index_chunks(
    plan: &count::ChunkPlan,
    owned: &[bool],
    dir: &Path,
    grid: &Grid,
    schema: &Schema,
    opts: &ConvertOptions,
    writer: &OctreeWriter,
    store: &upper::ResidueStore,
    progress: &Progress,
) -> Result<Vec<upper::Pending>, ConvertError> {
    let mut order: Vec<usize> = (0..plan.chunks.len()).filter(|&i| owned[i]).collect();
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

fn build_metadata(
    info: &DatasetInfo,
    nodes: u64,
    levels: u32,
    octree_bytes: u64,
    version: u32,
    hierarchy_pages: Option<HierarchyPages>,
) -> Metadata {
    let DatasetInfo { files, schema, crs, grid, tight, opts, max_chunk_points } = *info;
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
        bounds: tight.map(|(lo, hi)| Bounds { min: world(lo), max: world(hi) }),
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
            max_chunk_points,
            memory_limit: opts.memory_limit,
            threads: opts.threads,
        },
    }
}

#[cfg(test)]
mod tests;
