//! A subset's part: built here through staging, kept in a folder or
//! uploaded to object storage, and read back (checked against its
//! manifest) by the merge.
//!
//! In object storage a part is `PART/part.json` and, beside it, the folder
//! of the attempt that wrote it (`PART/<attempt>/octree.bin`, `nodes.bin`,
//! `residues.bin`). An attempt uploads its files first and the manifest
//! last, naming its folder: until the manifest is there the part is absent,
//! and two attempts of one subset (an engine's retry beside a straggler)
//! never mix their files, the last manifest written naming a whole one.

use super::{read_plan, ReadPlan, SubsetReport};
use crate::convert::budget::Budget;
use crate::convert::place::Place;
use crate::convert::subset::{
    owned, PartManifest, PartResidue, Subset, PART_FORMAT, PART_MANIFEST, PART_NODES, PART_RESIDUES,
};
use crate::convert::upper::ResidueStore;
use crate::convert::writer::OctreeWriter;
use crate::convert::{check_options, encoding, output, ConvertError, ConvertOptions, Phase, Share};
use crate::dataset::{NodeRecord, OCTREE_FILE};
use crate::progress::Progress;
use crate::staging::{Kind, Refusal, Replace, Staging};
use std::io::Write;
use std::path::Path;
use std::time::Instant;

/// The files of a part beside its manifest.
const PART_FILES: [&str; 3] = [OCTREE_FILE, PART_NODES, PART_RESIDUES];
/// How the name of an attempt's folder in object storage begins.
const ATTEMPT: &str = "attempt-";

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
    let report =
        |kept, manifest: &PartManifest, inputs_read, phases, warnings, uploaded_bytes, started: Instant| SubsetReport {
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
            uploaded_bytes,
            seconds: started.elapsed().as_secs_f64(),
            peak_rss_bytes: crate::memory::peak_rss_bytes(),
            warnings,
        };
    let place = Place::for_output(out)?;
    if let Ok(part) = Part::read(&place, &read.hash).and_then(|p| p.check_sizes().map(|_| p)) {
        if part.manifest.subset == subset {
            return Ok(report(true, &part.manifest, 0, Vec::new(), Vec::new(), 0, started));
        }
    }
    let opts = read.options(run)?;
    check_options(&opts)?;
    let replace = Replace { force: opts.force, clean_stale: opts.clean_stale };
    match &place {
        Place::Local(_) => {
            let staging = Staging::prepare(out, Kind::Folder, replace, Box::new(replaceable_part))?;
            let (manifest, inputs_read) = build(&read, subset, staging.path(), &opts, &mut phases)?;
            staging.commit()?;
            Ok(report(false, &manifest, inputs_read, phases, Vec::new(), 0, started))
        }
        Place::Remote { .. } => {
            let (previous, warnings) = prepare_remote(&place, &read.hash, &opts)?;
            // Built whole here first, in a staging folder of this machine's temporary folder named
            // after the part (so that a killed run's is swept by the next run here), then uploaded;
            // the staging folder goes when dropped, never committed.
            let scratch = std::env::temp_dir().join(format!("pointao-part-{:016x}", scratch_hash(out)));
            let staging = Staging::prepare(&scratch, Kind::Folder, replace, Box::new(replaceable_part))?;
            let (manifest, inputs_read) = build(&read, subset, staging.path(), &opts, &mut phases)?;
            let t = Instant::now();
            let attempt = attempt_name();
            let bytes = upload(&place, staging.path(), &attempt, manifest.clone())?;
            phases.push(Phase::since("upload", t));
            // The attempt the manifest named before (a part of another plan replaced with --force,
            // or an earlier attempt of this one): its files are a part's, and no manifest names them now.
            if let Some(old) = previous.filter(|old| *old != attempt) {
                delete_attempt(&place, &old)?;
            }
            Ok(report(false, &manifest, inputs_read, phases, warnings, bytes, started))
        }
    }
}

/// A stable 64-bit hash of a part's URL (FNV-1a): its scratch folder's name here.
fn scratch_hash(url: &Path) -> u64 {
    url.as_os_str()
        .as_encoded_bytes()
        .iter()
        .fold(0xcbf2_9ce4_8422_2325, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3))
}

/// A name for one attempt at a part, unique across hosts and time.
fn attempt_name() -> String {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
    let host: String = crate::staging::host_name().chars().filter(|c| c.is_ascii_alphanumeric() || *c == '-').collect();
    format!("{ATTEMPT}{host}-{}-{nanos:x}", std::process::id())
}

/// Removes the files of the attempt `folder` at a remote part's `place` (they are a part's, named by us).
fn delete_attempt(place: &Place, folder: &str) -> Result<(), ConvertError> {
    PART_FILES.iter().try_for_each(|name| place.join(folder).join(name).delete_object())
}

/// Uploads the part built at `dir` into the folder `attempt` of `place`,
/// then its manifest (naming that folder): the part exists from then on.
/// The bytes uploaded.
fn upload(place: &Place, dir: &Path, attempt: &str, mut manifest: PartManifest) -> Result<u64, ConvertError> {
    let mut bytes = 0;
    for name in PART_FILES {
        bytes += place.join(attempt).join(name).upload(&dir.join(name))?;
    }
    manifest.files_at = Some(attempt.to_string());
    let json = serde_json::to_vec_pretty(&manifest)
        .map_err(|source| ConvertError::Metadata { path: place.join(PART_MANIFEST).path(), source })?;
    bytes += json.len() as u64;
    place.join(PART_MANIFEST).write(json)?;
    Ok(bytes)
}

/// What is at a remote part's place before a subset writes there: nothing,
/// a part (of another plan: replaced only with `--force`) or the files of
/// attempts that never finished. Anything else is refused, and nothing of it
/// touched. Returns the attempt the present manifest names, and a line for
/// each unfinished attempt left (removed if older than `--clean-stale`).
fn prepare_remote(
    place: &Place,
    hash: &str,
    opts: &ConvertOptions,
) -> Result<(Option<String>, Vec<String>), ConvertError> {
    let refuse = |problem: String| ConvertError::Part { path: place.path(), problem };
    let objects = place.list_objects()?.unwrap_or_default();
    let foreign: Vec<&str> = objects
        .iter()
        .map(|(name, _)| name.as_str())
        .filter(|name| match name.split_once('/') {
            None => *name != PART_MANIFEST,
            Some((folder, file)) => !folder.starts_with(ATTEMPT) || !PART_FILES.contains(&file),
        })
        .collect();
    if !foreign.is_empty() {
        return Err(refuse(format!(
            "holds objects that are not a part's ({}): nothing is replaced",
            foreign.join(", ")
        )));
    }
    let mut named = None;
    if objects.iter().any(|(name, _)| name == PART_MANIFEST) {
        let (m, _) = Part::manifest_at(place)?;
        if m.plan_hash != hash && !opts.force {
            return Err(refuse(format!(
                "is a part of another plan (hash {}, this plan's is {hash}); --force replaces it",
                m.plan_hash
            )));
        }
        named = m.files_at;
    }
    let mut warnings = Vec::new();
    let mut stale: Vec<(&str, std::time::SystemTime)> = Vec::new();
    for (name, modified) in &objects {
        if let Some((folder, _)) = name.split_once('/') {
            if Some(folder) != named.as_deref() {
                match stale.iter_mut().find(|(f, _)| *f == folder) {
                    Some((_, newest)) => *newest = (*newest).max(*modified),
                    None => stale.push((folder, *modified)),
                }
            }
        }
    }
    for (folder, newest) in stale {
        let age = newest.elapsed().unwrap_or_default();
        // Another host's attempt may still be uploading: only --clean-stale AGE removes one, and only that old.
        if opts.clean_stale.is_some_and(|limit| age >= limit) {
            delete_attempt(place, folder)?;
            warnings.push(format!(
                "{}: removed the unfinished attempt {folder} ({} old)",
                place.path().display(),
                crate::staging::human_age(age)
            ));
        } else {
            warnings.push(format!(
                "{}: left the files of attempt {folder}, unfinished or still running ({} old; --clean-stale AGE removes them)",
                place.path().display(),
                crate::staging::human_age(age)
            ));
        }
    }
    Ok((named, warnings))
}

/// Builds the part of `subset` in the (staging) folder `dir`; its manifest
/// and how many inputs it read.
fn build(
    read: &ReadPlan,
    subset: Subset,
    dir: &Path,
    opts: &ConvertOptions,
    phases: &mut Vec<Phase>,
) -> Result<(PartManifest, usize), ConvertError> {
    let t = Instant::now();
    let mut phase = |name: &str, t: Instant| phases.push(Phase::since(name, t));
    let (plan, index, points) = (&read.plan, subset.index, read.subset_points(subset.index));
    let opened = read.open(opts)?;
    let grid = plan.grid;
    let chunks = read.chunk_plan();
    let owned = owned(&plan.chunks, subset);
    let budget = Budget::new(opts, opened.schema.record_len, plan.count_level)?;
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
        opts,
    };
    let t = Instant::now();
    let chunk_dir = dir.join("chunks");
    share.distribute(&chunk_dir, &progress)?;
    phase("distribute", t);

    let t = Instant::now();
    progress.phase("indexing", share.points());
    let writer = OctreeWriter::start(&dir.join(OCTREE_FILE), budget.writer_backlog, encoding(&opened.schema, opts))?;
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
        files_at: None,
    };
    let stored = manifest.points + manifest.residues.iter().map(|r| r.points).sum::<u64>();
    if stored != points {
        return Err(ConvertError::PointsLost { stored, read: points });
    }
    let manifest_path = dir.join(PART_MANIFEST);
    let json = serde_json::to_vec_pretty(&manifest)
        .map_err(|source| ConvertError::Metadata { path: manifest_path.clone(), source })?;
    std::fs::write(&manifest_path, json).map_err(|e| ConvertError::output(&manifest_path, e))?;
    phase("index", t);
    Ok((manifest, tiles.len()))
}

/// A part checked against its plan's hash: where it is and its manifest.
pub(super) struct Part {
    pub root: Place,
    pub manifest: PartManifest,
    /// Bytes of `part.json` (what the merge counts as read of it).
    pub manifest_bytes: u64,
}

impl Part {
    /// The part at `root`, if it is one of the plan of `hash`.
    pub fn read(root: &Place, hash: &str) -> Result<Part, ConvertError> {
        let (manifest, manifest_bytes) = Part::manifest_at(root)?;
        if manifest.plan_hash != hash {
            return Err(ConvertError::Part {
                path: root.path(),
                problem: format!("was built from another plan (hash {}, this plan's is {hash})", manifest.plan_hash),
            });
        }
        Ok(Part { root: root.clone(), manifest, manifest_bytes })
    }

    /// The manifest at `root`, of whatever plan, and its length in bytes.
    fn manifest_at(root: &Place) -> Result<(PartManifest, u64), ConvertError> {
        let problem = |problem: String| ConvertError::Part { path: root.path(), problem };
        let text = root.join(PART_MANIFEST).read()?.ok_or_else(|| match root {
            Place::Local(dir) if !dir.exists() => problem("no such part".into()),
            Place::Local(_) => problem(format!("not a part (no {PART_MANIFEST})")),
            Place::Remote { .. } => problem(format!("no such part (no {PART_MANIFEST}: absent or unfinished)")),
        })?;
        let m: PartManifest =
            serde_json::from_slice(&text).map_err(|e| problem(format!("{PART_MANIFEST} is damaged ({e})")))?;
        if m.format != PART_FORMAT {
            return Err(problem(format!("{PART_MANIFEST} names format {:?}, not {PART_FORMAT:?}", m.format)));
        }
        if m.files_at.as_deref().is_some_and(|f| !f.starts_with(ATTEMPT) || f.contains(['/', '.'])) {
            return Err(problem(format!("{PART_MANIFEST} names a folder that is not an attempt's")));
        }
        Ok((m, text.len() as u64))
    }

    /// The part's file `name`: beside the manifest, or in the attempt's folder it names.
    pub fn file(&self, name: &str) -> Place {
        match &self.manifest.files_at {
            Some(folder) => self.root.join(folder).join(name),
            None => self.root.join(name),
        }
    }

    /// A part's `file` whose CRC-32 is not the one its manifest holds.
    pub fn damaged(&self, file: &str) -> ConvertError {
        ConvertError::Part {
            path: self.root.path(),
            problem: format!("{file} is damaged (its CRC-32 is not the one {PART_MANIFEST} holds)"),
        }
    }

    /// Removes the part once merged: a folder holding only a part's files,
    /// or in object storage the manifest and the files it names (the
    /// manifest first, so the part is absent from then on). What else is
    /// there stays; why a part was not removed is one line.
    pub fn remove(&self) -> Result<(), String> {
        match &self.root {
            Place::Local(dir) => {
                replaceable_part(dir).map_err(|why| format!("{}: not removed ({why})", dir.display()))?;
                std::fs::remove_dir_all(dir).map_err(|e| format!("{}: not removed ({e})", dir.display()))
            }
            Place::Remote { .. } => {
                let manifest = self.root.join(PART_MANIFEST);
                let files = PART_FILES.iter().map(|name| self.file(name));
                std::iter::once(manifest).chain(files).try_for_each(|f| f.delete_object()).map_err(|e| e.to_string())
            }
        }
    }

    /// Whether the part's files have the sizes its manifest says.
    pub fn check_sizes(&self) -> Result<(), ConvertError> {
        let m = &self.manifest;
        let record = |attrs: usize| NodeRecord::record_size(attrs, true) as u64;
        let residue_bytes: u64 = m.residues.iter().map(|r| r.points).sum::<u64>() * m.record_len as u64;
        for (name, want) in
            [(OCTREE_FILE, Some(m.octree_bytes)), (PART_NODES, None), (PART_RESIDUES, Some(residue_bytes))]
        {
            let problem = |problem: String| ConvertError::Part { path: self.root.path(), problem };
            let len = self.file(name).size()?.ok_or_else(|| problem(format!("{name} is missing")))?;
            let ok = match want {
                Some(w) => len == w,
                // Node records: some whole number of records of 1 or more attributes.
                None => m.nodes == 0 && len == 0 || (1..=32).any(|a| len == m.nodes * record(a)),
            };
            if !ok {
                return Err(problem(format!(
                    "{name} is {len} bytes, not what {PART_MANIFEST} says (damaged or cut short)"
                )));
            }
        }
        Ok(())
    }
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
