//! The three commands of a distributed conversion (`docs/distributed.md`):
//! [`plan`] (open and count, assign page groups to subsets), [`convert_subset`]
//! (one subset's part) and [`merge`] (the parts into one dataset). They run
//! the phases [`super::convert`] runs in one process, with the plan and the
//! parts written in between.

use super::budget::Budget;
use super::count::{Chunk, ChunkPlan};
use super::subset::{
    self, owned, plan_hash, PartManifest, PartResidue, PlanInput, PlanSettings, Subset, SubsetPlan, PART_FORMAT,
    PART_MANIFEST, PART_NODES, PART_RESIDUES, PLAN_FORMAT,
};
use super::upper::{Pending, ResidueStore};
use super::writer::OctreeWriter;
use super::{
    check_options, count_points, encoding, header_grid, merge_levels, open_inputs, output, rescale_notes,
    write_dataset, ConvertError, ConvertOptions, DatasetInfo, Opened, Phase, Sampling, Share,
};
use crate::dataset::{NodeRecord, OCTREE_FILE};
use crate::progress::Progress;
use crate::staging::{Kind, Refusal, Replace, Staging};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The plan file's layout version.
const PLAN_VERSION: u32 = 1;

/// What `pointao plan` did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PlanReport {
    pub plan_hash: String,
    pub points: u64,
    pub inputs: usize,
    pub chunks: usize,
    pub page_groups: usize,
    pub subsets: u32,
    /// Points each subset indexes.
    pub subset_points: Vec<u64>,
    pub seconds: f64,
    pub peak_rss_bytes: Option<u64>,
    pub notes: Vec<String>,
    pub warnings: Vec<String>,
}

/// What `pointao convert --plan --subset` did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SubsetReport {
    pub subset: Subset,
    pub plan_hash: String,
    /// The part was already complete for this plan and was kept (a retry).
    pub kept: bool,
    /// Points of the subset's chunks.
    pub points: u64,
    /// Of them, stored in the part's nodes; the rest are its page groups' residues.
    pub stored_points: u64,
    pub residue_points: u64,
    pub nodes: u64,
    pub page_groups: usize,
    /// Inputs read (those whose bounds meet the subset's chunks) of all the plan's.
    pub inputs_read: usize,
    pub inputs: usize,
    pub octree_bytes: u64,
    pub phases: Vec<Phase>,
    pub seconds: f64,
    pub peak_rss_bytes: Option<u64>,
}

/// What `pointao merge` did.
#[derive(Debug, Clone, serde::Serialize)]
pub struct MergeReport {
    pub plan_hash: String,
    pub parts: usize,
    pub points: u64,
    pub nodes: u64,
    /// Nodes the merge sampled (those above the page groups).
    pub merged_nodes: u64,
    pub levels: u32,
    pub octree_bytes: u64,
    pub dataset_bytes: u64,
    /// Bytes the merge read of the parts and the plan: manifests, node records, residues.
    pub bytes_read: u64,
    /// Bytes of the parts' `octree.bin` files copied into the dataset, unread
    /// by the merge (the kernel copies them: `copy_file_range`).
    pub bytes_copied: u64,
    pub phases: Vec<Phase>,
    pub seconds: f64,
    pub peak_rss_bytes: Option<u64>,
    pub warnings: Vec<String>,
}

/// Writes the plan of converting `inputs` with `opts` in `subsets` subsets to `out`.
pub fn plan(inputs: &[PathBuf], out: &Path, subsets: u32, opts: &ConvertOptions) -> Result<PlanReport, ConvertError> {
    let started = Instant::now();
    check_options(opts)?;
    if subsets == 0 {
        return Err(ConvertError::Plan { path: out.to_path_buf(), problem: "--subsets 0: at least 1".into() });
    }
    let staging = Staging::prepare(
        out,
        Kind::File,
        Replace { force: opts.force, clean_stale: opts.clean_stale },
        Box::new(replaceable_plan),
    )?;
    let progress = Progress::new(opts.progress);
    // Absolute paths: the subsets run elsewhere, from other working folders.
    let inputs = inputs
        .iter()
        .map(|p| std::path::absolute(p).map_err(|source| input_error(p, source)))
        .collect::<Result<Vec<_>, _>>()?;
    let opened = open_inputs(&inputs, opts)?;
    let total = opened.points();
    let header = header_grid(&opened.files, &opened.schema)?;
    let budget = Budget::new(opts, opened.schema.record_len, super::count::grid_level(&header, total))?;
    let counted = count_points(&opened, header, None, opts, &budget, &progress)?;
    progress.finish();
    let (mut notes, mut warnings) = (opened.schema.notes.clone(), opened.warnings.clone());
    rescale_notes(opts, &counted.counts, &mut notes, &mut warnings);
    let chunks = super::count::plan_chunks(&counted.counts, budget.max_chunk_points);
    let planned = subset::assign(&chunks.chunks, subsets);
    let mut subset_points = vec![0u64; subsets as usize];
    for c in &planned {
        subset_points[c.subset as usize] += c.points;
    }
    let groups: std::collections::BTreeSet<_> = planned.iter().map(|c| subset::page_group(c.key)).collect();
    let plan = SubsetPlan {
        format: PLAN_FORMAT.into(),
        version: PLAN_VERSION,
        grid: counted.grid,
        tight: counted.counts.tight,
        count_level: chunks.level,
        headers_hold: counted.headers_hold,
        inputs: opened.files.iter().map(plan_input).collect::<Result<_, _>>()?,
        settings: PlanSettings {
            attributes: opts.attributes.clone(),
            sampling: opts.sampling.name().into(),
            memory_limit: opts.memory_limit,
            max_leaf_points: opts.max_leaf_points,
            max_chunk_points: budget.max_chunk_points,
            rescale: opts.rescale,
            ignore_crs_mismatch: opts.ignore_crs_mismatch,
            compression: opts.compression,
            paging: opts.paging,
        },
        subsets,
        chunks: planned,
    };
    let json = serde_json::to_vec_pretty(&plan)
        .map_err(|source| ConvertError::Metadata { path: out.to_path_buf(), source })?;
    std::fs::write(staging.path(), &json).map_err(|e| ConvertError::output(out, e))?;
    staging.commit()?;
    Ok(PlanReport {
        plan_hash: plan_hash(&json),
        points: total,
        inputs: plan.inputs.len(),
        chunks: plan.chunks.len(),
        page_groups: groups.len(),
        subsets,
        subset_points,
        seconds: started.elapsed().as_secs_f64(),
        peak_rss_bytes: crate::memory::peak_rss_bytes(),
        notes,
        warnings,
    })
}

fn plan_input(f: &crate::input::InputFile) -> Result<PlanInput, ConvertError> {
    let bytes = std::fs::metadata(&f.path).map_err(|source| input_error(&f.path, source))?.len();
    let b = f.header.bounds();
    Ok(PlanInput {
        path: f.path.display().to_string(),
        points: f.points(),
        bytes,
        bounds: [[b.min.x, b.min.y, b.min.z], [b.max.x, b.max.y, b.max.z]],
    })
}

fn input_error(path: &Path, source: std::io::Error) -> ConvertError {
    ConvertError::Input(crate::input::InputError::Open { path: path.to_path_buf(), source })
}

/// A plan file read back, with the hash of its bytes.
struct ReadPlan {
    path: PathBuf,
    plan: SubsetPlan,
    hash: String,
    bytes: u64,
}

fn read_plan(path: &Path) -> Result<ReadPlan, ConvertError> {
    let problem = |problem: String| ConvertError::Plan { path: path.to_path_buf(), problem };
    let bytes = std::fs::read(path).map_err(|e| problem(format!("cannot read: {e}")))?;
    let plan: SubsetPlan =
        serde_json::from_slice(&bytes).map_err(|e| problem(format!("not a plan of `pointao plan` ({e})")))?;
    if plan.format != PLAN_FORMAT || plan.version != PLAN_VERSION {
        return Err(problem(format!(
            "format {:?} version {}, not {PLAN_FORMAT:?} version {PLAN_VERSION}",
            plan.format, plan.version
        )));
    }
    if plan.subsets == 0 || plan.chunks.iter().any(|c| c.subset >= plan.subsets) {
        return Err(problem("assigns a chunk to no subset of the plan".into()));
    }
    Ok(ReadPlan { path: path.to_path_buf(), hash: plan_hash(&bytes), plan, bytes: bytes.len() as u64 })
}

impl ReadPlan {
    /// The conversion options the plan fixes, with the run's own threads, output and progress.
    fn options(&self, run: &ConvertOptions) -> Result<ConvertOptions, ConvertError> {
        let s = &self.plan.settings;
        let sampling = match s.sampling.as_str() {
            "poisson" => Sampling::Poisson,
            "random" => Sampling::Random,
            other => {
                return Err(ConvertError::Plan {
                    path: self.path.clone(),
                    problem: format!("unknown sampling {other:?}"),
                })
            }
        };
        Ok(ConvertOptions {
            attributes: s.attributes.clone(),
            sampling,
            memory_limit: s.memory_limit,
            max_leaf_points: s.max_leaf_points,
            max_chunk_points: Some(s.max_chunk_points),
            rescale: s.rescale,
            ignore_crs_mismatch: s.ignore_crs_mismatch,
            compression: s.compression,
            paging: s.paging,
            ..run.clone()
        })
    }

    /// Opens every input of the plan, refusing one that changed since.
    fn open(&self, opts: &ConvertOptions) -> Result<Opened, ConvertError> {
        let paths: Vec<PathBuf> = self.plan.inputs.iter().map(|i| PathBuf::from(&i.path)).collect();
        let opened = open_inputs(&paths, opts)?;
        if opened.files.len() != self.plan.inputs.len() {
            return Err(ConvertError::Plan {
                path: self.path.clone(),
                problem: format!("names {} inputs, {} found", self.plan.inputs.len(), opened.files.len()),
            });
        }
        for (f, want) in opened.files.iter().zip(&self.plan.inputs) {
            let got = plan_input(f)?;
            if (got.points, got.bytes) != (want.points, want.bytes) {
                return Err(ConvertError::Plan {
                    path: f.path.clone(),
                    problem: format!(
                        "changed since the plan {} ({} points, {} bytes; the plan has {} points, {} bytes)",
                        self.path.display(),
                        got.points,
                        got.bytes,
                        want.points,
                        want.bytes
                    ),
                });
            }
        }
        Ok(opened)
    }

    fn chunk_plan(&self) -> ChunkPlan {
        let chunks: Vec<Chunk> = self.plan.chunks.iter().map(|c| Chunk { key: c.key, points: c.points }).collect();
        ChunkPlan::from_chunks(self.plan.count_level, chunks)
    }

    fn subset_points(&self, index: u32) -> u64 {
        self.plan.chunks.iter().filter(|c| c.subset == index).map(|c| c.points).sum()
    }
}

/// Builds part `subset` of the plan at `plan_path` into the folder `out`
/// (through staging: complete or absent). A part already complete for the
/// same plan and subset is kept.
pub fn convert_subset(
    plan_path: &Path,
    index: u32,
    out: &Path,
    run: &ConvertOptions,
) -> Result<SubsetReport, ConvertError> {
    let started = Instant::now();
    let mut phases = Vec::new();
    let mut phase = |name: &str, t: Instant| phases.push(Phase::since(name, t));
    let t = Instant::now();
    let read = read_plan(plan_path)?;
    let plan = &read.plan;
    if index >= plan.subsets {
        return Err(ConvertError::Plan {
            path: plan_path.to_path_buf(),
            problem: format!("--subset {index}: the plan has subsets 0 to {}", plan.subsets - 1),
        });
    }
    let subset = Subset { index, count: plan.subsets };
    let points = read.subset_points(index);
    let report = |kept, manifest: &PartManifest, inputs_read, phases, started: Instant| SubsetReport {
        subset,
        plan_hash: read.hash.clone(),
        kept,
        points,
        stored_points: manifest.points,
        residue_points: manifest.residues.iter().map(|r| r.points).sum(),
        nodes: manifest.nodes,
        page_groups: manifest.residues.len(),
        inputs_read,
        inputs: plan.inputs.len(),
        octree_bytes: manifest.octree_bytes,
        phases,
        seconds: started.elapsed().as_secs_f64(),
        peak_rss_bytes: crate::memory::peak_rss_bytes(),
    };
    if let Ok(m) = read_part(out, &read.hash).and_then(|m| check_sizes(out, &m).map(|_| m)) {
        if m.subset == subset {
            return Ok(report(true, &m, 0, Vec::new(), started));
        }
    }
    let opts = read.options(run)?;
    check_options(&opts)?;
    let staging = Staging::prepare(
        out,
        Kind::Folder,
        Replace { force: opts.force, clean_stale: opts.clean_stale },
        Box::new(replaceable_part),
    )?;
    let opened = read.open(&opts)?;
    let grid = plan.grid;
    let chunks = read.chunk_plan();
    let owned = owned(&plan.chunks, subset);
    let budget = Budget::new(&opts, opened.schema.record_len, plan.count_level)?;
    // The inputs whose header bounds meet one of the subset's chunks (all of
    // them where a header did not hold its points).
    let cubes: Vec<([f64; 3], [f64; 3])> =
        plan.chunks.iter().filter(|c| c.subset == index).map(|c| grid.node_bounds(c.key)).collect();
    let meets = |b: &[[f64; 3]; 2]| {
        cubes
            .iter()
            .any(|(lo, hi)| (0..3).all(|a| b[0][a] <= hi[a] + grid.scale[a] && b[1][a] >= lo[a] - grid.scale[a]))
    };
    let tiles: Vec<usize> =
        (0..plan.inputs.len()).filter(|&i| !plan.headers_hold || meets(&plan.inputs[i].bounds)).collect();
    let inputs: Vec<_> = tiles.iter().map(|&i| opened.files[i].clone()).collect();
    phase("open", t);

    let progress = Progress::new(opts.progress);
    let share = Share {
        inputs: &inputs,
        tiles: tiles.clone(),
        schema: &opened.schema,
        grid: &grid,
        plan: &chunks,
        owned: &owned,
        budget: &budget,
        opts: &opts,
    };
    let t = Instant::now();
    let dir = staging.path();
    let chunk_dir = dir.join("chunks");
    share.distribute(&chunk_dir, &progress)?;
    phase("distribute", t);

    let t = Instant::now();
    progress.phase("indexing", share.points());
    let writer = OctreeWriter::start(&dir.join(OCTREE_FILE), budget.writer_backlog, encoding(&opened.schema, &opts))?;
    let indexed = (|| -> Result<(Vec<PartResidue>, u32), ConvertError> {
        let store = ResidueStore::create(&dir.join("pending.bin"), opened.schema.record_len)?;
        let mut groups = share.index(&chunk_dir, &writer, &store, &progress)?;
        groups.sort_by_key(|p| p.key);
        let path = dir.join(PART_RESIDUES);
        let mut file =
            std::io::BufWriter::new(std::fs::File::create(&path).map_err(|e| ConvertError::output(&path, e))?);
        let mut crc = crc32fast::Hasher::new();
        for g in &groups {
            let records = store.records(g)?;
            crc.update(&records);
            file.write_all(&records).map_err(|e| ConvertError::output(&path, e))?;
        }
        file.flush().map_err(|e| ConvertError::output(&path, e))?;
        store.remove()?;
        let residues =
            groups.iter().map(|g| PartResidue { key: g.key, child_mask: g.child_mask, points: g.points }).collect();
        Ok((residues, crc.finalize()))
    })();
    let ((residues, residues_crc), (records, octree_bytes)) = writer.finish(indexed)?;
    progress.finish();
    let mut nodes = Vec::with_capacity(records.len() * NodeRecord::record_size(opened.schema.stored.len(), true));
    for r in &records {
        r.write_to(&mut nodes);
    }
    let nodes_path = dir.join(PART_NODES);
    std::fs::write(&nodes_path, &nodes).map_err(|e| ConvertError::output(&nodes_path, e))?;
    let manifest = PartManifest {
        format: PART_FORMAT.into(),
        plan_hash: read.hash.clone(),
        subset,
        points: records.iter().map(|r| u64::from(r.points)).sum(),
        nodes: records.len() as u64,
        octree_bytes,
        nodes_crc: crc32fast::hash(&nodes),
        residues_crc,
        record_len: opened.schema.record_len,
        residues,
    };
    let stored = manifest.points + manifest.residues.iter().map(|r| r.points).sum::<u64>();
    if stored != points {
        return Err(ConvertError::PointsLost { stored, read: points });
    }
    let manifest_path = dir.join(PART_MANIFEST);
    let json = serde_json::to_vec_pretty(&manifest)
        .map_err(|source| ConvertError::Metadata { path: manifest_path.clone(), source })?;
    std::fs::write(&manifest_path, json).map_err(|e| ConvertError::output(&manifest_path, e))?;
    staging.commit()?;
    phase("index", t);
    Ok(report(false, &manifest, tiles.len(), phases, started))
}

/// The manifest of the part at `dir`, if it is one of the plan of `hash`.
fn read_part(dir: &Path, hash: &str) -> Result<PartManifest, ConvertError> {
    let problem = |problem: String| ConvertError::Part { path: dir.to_path_buf(), problem };
    let path = dir.join(PART_MANIFEST);
    let text = std::fs::read(&path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound if !dir.exists() => problem("no such part".into()),
        std::io::ErrorKind::NotFound => problem(format!("not a part (no {PART_MANIFEST})")),
        _ => problem(format!("cannot read {PART_MANIFEST}: {e}")),
    })?;
    let m: PartManifest =
        serde_json::from_slice(&text).map_err(|e| problem(format!("{PART_MANIFEST} is damaged ({e})")))?;
    if m.format != PART_FORMAT {
        return Err(problem(format!("{PART_MANIFEST} names format {:?}, not {PART_FORMAT:?}", m.format)));
    }
    if m.plan_hash != hash {
        return Err(problem(format!("was built from another plan (hash {}, this plan's is {hash})", m.plan_hash)));
    }
    Ok(m)
}

impl Phase {
    /// A phase begun at `t` and ended now (peak RSS: the process's, in the report).
    fn since(name: &str, t: Instant) -> Phase {
        Phase { name: name.into(), seconds: t.elapsed().as_secs_f64(), peak_rss_bytes: None }
    }
}

/// A part's `file` whose CRC-32 is not the one its manifest holds.
fn damaged(dir: &Path, file: &str) -> ConvertError {
    ConvertError::Part {
        path: dir.to_path_buf(),
        problem: format!("{file} is damaged (its CRC-32 is not the one {PART_MANIFEST} holds)"),
    }
}

/// Whether the part's files have the sizes its manifest says.
fn check_sizes(dir: &Path, m: &PartManifest) -> Result<(), ConvertError> {
    let record = |attrs: usize| NodeRecord::record_size(attrs, true) as u64;
    let residue_bytes: u64 = m.residues.iter().map(|r| r.points).sum::<u64>() * m.record_len as u64;
    for (name, want) in [(OCTREE_FILE, Some(m.octree_bytes)), (PART_NODES, None), (PART_RESIDUES, Some(residue_bytes))]
    {
        let path = dir.join(name);
        let len = std::fs::metadata(&path)
            .map_err(|e| ConvertError::Part { path: dir.to_path_buf(), problem: format!("{name}: {e}") })?
            .len();
        let ok = match want {
            Some(w) => len == w,
            // Node records: some whole number of records of 1 or more attributes.
            None => m.nodes == 0 && len == 0 || (1..=32).any(|a| len == m.nodes * record(a)),
        };
        if !ok {
            return Err(ConvertError::Part {
                path: dir.to_path_buf(),
                problem: format!("{name} is {len} bytes, not what {PART_MANIFEST} says (damaged or cut short)"),
            });
        }
    }
    Ok(())
}

/// Whether `path` is a part folder that `--force` may replace: a `part.json` and only a part's files.
fn replaceable_part(path: &Path) -> Result<(), Refusal> {
    let why = |why: String| Refusal::NotADataset { why };
    let text = std::fs::read(path.join(PART_MANIFEST)).map_err(|e| why(format!("{PART_MANIFEST}: {e}")))?;
    let value: serde_json::Value =
        serde_json::from_slice(&text).map_err(|_| why(format!("{PART_MANIFEST} is not JSON")))?;
    if value.get("format").and_then(|f| f.as_str()) != Some(PART_FORMAT) {
        return Err(why(format!("{PART_MANIFEST} does not name format {PART_FORMAT:?}")));
    }
    output::only_files(path, &[PART_MANIFEST, PART_NODES, PART_RESIDUES, OCTREE_FILE])
}

/// Whether `path` is a plan file that `--force` may replace.
fn replaceable_plan(path: &Path) -> Result<(), Refusal> {
    let text = std::fs::read(path).map_err(|e| Refusal::NotADataset { why: e.to_string() })?;
    match serde_json::from_slice::<serde_json::Value>(&text).ok().and_then(|v| v.get("format").cloned()) {
        Some(serde_json::Value::String(f)) if f == PLAN_FORMAT => Ok(()),
        _ => Err(Refusal::NotADataset { why: format!("not a plan ({PLAN_FORMAT})") }),
    }
}

/// A part checked against the plan: where it is and its manifest.
struct Part {
    dir: PathBuf,
    manifest: PartManifest,
}

/// Checks that `dirs` are exactly the plan's subsets, each once, of this plan.
fn check_parts(read: &ReadPlan, dirs: &[PathBuf]) -> Result<Vec<Part>, ConvertError> {
    let n = read.plan.subsets as usize;
    let mut by_index: Vec<Option<Part>> = (0..n).map(|_| None).collect();
    for dir in dirs {
        let m = read_part(dir, &read.hash)?;
        let bad = |problem: String| ConvertError::Part { path: dir.clone(), problem };
        if m.subset.count != read.plan.subsets || m.subset.index >= read.plan.subsets {
            return Err(bad(format!("is subset {} of {}, the plan has {n}", m.subset.index, m.subset.count)));
        }
        let slot = &mut by_index[m.subset.index as usize];
        if let Some(first) = slot {
            return Err(bad(format!("is subset {} again (so is {})", m.subset.index, first.dir.display())));
        }
        check_sizes(dir, &m)?;
        let want = read.subset_points(m.subset.index);
        let got = m.points + m.residues.iter().map(|r| r.points).sum::<u64>();
        if got != want {
            return Err(bad(format!("holds {got} points, the plan's subset {} has {want}", m.subset.index)));
        }
        *slot = Some(Part { dir: dir.clone(), manifest: m });
    }
    by_index
        .into_iter()
        .enumerate()
        .map(|(i, p)| {
            p.ok_or_else(|| ConvertError::Plan {
                path: read.path.clone(),
                problem: format!("subset {i} of {n}: no part given"),
            })
        })
        .collect()
}

/// Reads `path` whole in pieces, handing each to `each`; returns the CRC-32 of it all.
fn read_pieces(path: &Path, mut each: impl FnMut(&[u8]) -> Result<(), ConvertError>) -> Result<u32, ConvertError> {
    let mut file = std::fs::File::open(path).map_err(|e| input_error(path, e))?;
    let mut crc = crc32fast::Hasher::new();
    let mut buf = vec![0u8; 4 << 20];
    loop {
        let n = file.read(&mut buf).map_err(|e| input_error(path, e))?;
        if n == 0 {
            return Ok(crc.finalize());
        }
        crc.update(&buf[..n]);
        each(&buf[..n])?;
    }
}

/// Merges the parts `dirs` of the plan at `plan_path` into the dataset `out`.
pub fn merge(
    plan_path: &Path,
    dirs: &[PathBuf],
    out: &Path,
    run: &ConvertOptions,
) -> Result<MergeReport, ConvertError> {
    let started = Instant::now();
    let mut phases = Vec::new();
    let mut phase = |name: &str, t: Instant| phases.push(Phase::since(name, t));
    let t = Instant::now();
    let read = read_plan(plan_path)?;
    let opts = read.options(run)?;
    check_options(&opts)?;
    let parts = check_parts(&read, dirs)?;
    let opened = read.open(&opts)?;
    let (schema, grid) = (&opened.schema, read.plan.grid);
    let budget = Budget::new(&opts, schema.record_len, read.plan.count_level)?;
    let staging = output::prepare(out, Replace { force: opts.force, clean_stale: opts.clean_stale })?;
    let dir = staging.path();
    let mut bytes_read = read.bytes;
    phase("check", t);

    // The parts' blocks, one after the other; their records shifted by the parts before.
    let t = Instant::now();
    let octree = dir.join(OCTREE_FILE);
    let mut merged = std::fs::File::create(&octree).map_err(|e| ConvertError::output(&octree, e))?;
    let mut records = Vec::new();
    let attrs = schema.stored.len();
    let size = NodeRecord::record_size(attrs, true);
    let mut base = 0u64;
    for p in &parts {
        bytes_read += std::fs::metadata(p.dir.join(PART_MANIFEST)).map(|m| m.len()).unwrap_or(0);
        let nodes_path = p.dir.join(PART_NODES);
        let nodes = std::fs::read(&nodes_path).map_err(|e| input_error(&nodes_path, e))?;
        bytes_read += nodes.len() as u64;
        if crc32fast::hash(&nodes) != p.manifest.nodes_crc || nodes.len() != p.manifest.nodes as usize * size {
            return Err(damaged(&p.dir, PART_NODES));
        }
        for r in nodes.chunks_exact(size) {
            let mut r = NodeRecord::read_from(r, attrs, true);
            for b in &mut r.blocks {
                b.0 += base;
            }
            records.push(r);
        }
        let from = p.dir.join(OCTREE_FILE);
        let mut part = std::fs::File::open(&from).map_err(|e| input_error(&from, e))?;
        // std::io::copy between files is copy_file_range on Linux: the kernel (or the file server) moves the bytes.
        let copied = std::io::copy(&mut part, &mut merged).map_err(|e| ConvertError::output(&octree, e))?;
        if copied != p.manifest.octree_bytes {
            return Err(damaged(&p.dir, OCTREE_FILE));
        }
        base += copied;
    }
    merged.sync_data().map_err(|e| ConvertError::output(&octree, e))?;
    drop(merged);
    let bytes_copied = base;
    phase("concatenate", t);

    // The levels above the page groups, sampled from the parts' residues.
    let t = Instant::now();
    let progress = Progress::new(opts.progress);
    let residue_points: u64 = parts.iter().flat_map(|p| &p.manifest.residues).map(|r| r.points).sum();
    progress.phase("merging", residue_points);
    let writer = OctreeWriter::append(&octree, budget.writer_backlog, encoding(schema, &opts))?;
    let sampled = (|| -> Result<u64, ConvertError> {
        let store = ResidueStore::create(&dir.join("residues.bin"), schema.record_len)?;
        let mut groups: Vec<Pending> = Vec::new();
        let mut read_bytes = 0u64;
        for p in &parts {
            let path = p.dir.join(PART_RESIDUES);
            let m = &p.manifest;
            if m.record_len != schema.record_len {
                return Err(ConvertError::Part {
                    path: p.dir.clone(),
                    problem: format!("holds records of {} bytes, the plan's are {}", m.record_len, schema.record_len),
                });
            }
            // The residues in manifest order, each put in the store as soon as its bytes are in.
            let mut next = m.residues.iter();
            let mut current = next.next();
            let mut held = Vec::new();
            let crc = read_pieces(&path, |bytes| {
                held.extend_from_slice(bytes);
                let mut used = 0;
                while let Some(r) = current {
                    let len = r.points as usize * m.record_len;
                    if held.len() - used < len {
                        break;
                    }
                    groups.push(store.put_records(r.key, r.child_mask, &held[used..used + len])?);
                    used += len;
                    current = next.next();
                }
                held.drain(..used);
                Ok(())
            })?;
            read_bytes += std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
            if crc != m.residues_crc || current.is_some() || !held.is_empty() {
                return Err(damaged(&p.dir, PART_RESIDUES));
            }
        }
        merge_levels(groups, &store, &grid, schema, &opts, &writer, &budget)?;
        store.remove()?;
        Ok(read_bytes)
    })();
    let (residue_bytes, (upper, octree_bytes)) = writer.finish(sampled)?;
    bytes_read += residue_bytes;
    progress.finish();
    let merged_nodes = upper.len() as u64;
    records.extend(upper);
    phase("upper", t);

    let t = Instant::now();
    let info = DatasetInfo {
        files: &opened.files,
        schema,
        crs: &opened.crs,
        grid: &grid,
        tight: read.plan.tight,
        opts: &opts,
        max_chunk_points: read.plan.settings.max_chunk_points,
    };
    let written = write_dataset(dir, records, octree_bytes, &info)?;
    staging.commit()?;
    phase("finish", t);
    Ok(MergeReport {
        plan_hash: read.hash.clone(),
        parts: parts.len(),
        points: opened.points(),
        nodes: written.nodes,
        merged_nodes,
        levels: written.levels,
        octree_bytes,
        dataset_bytes: written.dataset_bytes,
        bytes_read,
        bytes_copied,
        phases,
        seconds: started.elapsed().as_secs_f64(),
        peak_rss_bytes: crate::memory::peak_rss_bytes(),
        warnings: opened.warnings.clone(),
    })
}
