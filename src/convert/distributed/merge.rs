//! `pointao merge`: the parts of a plan into one dataset. It checks the
//! parts, concatenates their blocks, samples the levels above the page
//! groups from their residues and writes the hierarchy and metadata.
//!
//! The dataset is built in a staging folder; where it goes to object
//! storage, that folder is on this machine and its files are uploaded with
//! `metadata.json` last (a dataset without it opens as nothing), the parts'
//! blocks streamed straight into the dataset's `octree.bin`.

use super::part::Part;
use super::{read_plan, MergeReport, ReadPlan};
use crate::convert::budget::Budget;
use crate::convert::place::{Place, PlaceWriter};
use crate::convert::subset::{PART_NODES, PART_RESIDUES};
use crate::convert::upper::{Pending, ResidueStore};
use crate::convert::writer::OctreeWriter;
use crate::convert::{
    check_options, encoding, merge_levels, output, write_dataset, ConvertError, ConvertOptions, DatasetInfo, Phase,
};
use crate::dataset::{NodeRecord, FORMAT_NAME, HIERARCHY_FILE, METADATA_FILE, OCTREE_FILE};
use crate::progress::Progress;
use crate::staging::{Replace, Staging};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Checks that `dirs` are exactly the plan's subsets, each once, of this plan.
fn check_parts(read: &ReadPlan, dirs: &[PathBuf]) -> Result<Vec<Part>, ConvertError> {
    let n = read.plan.subsets as usize;
    let mut by_index: Vec<Option<Part>> = (0..n).map(|_| None).collect();
    for dir in dirs {
        let part = Part::read(&Place::new(dir)?, &read.hash)?;
        let m = &part.manifest;
        let bad = |problem: String| ConvertError::Part { path: dir.clone(), problem };
        if m.subset.count != read.plan.subsets || m.subset.index >= read.plan.subsets {
            return Err(bad(format!("is subset {} of {}, the plan has {n}", m.subset.index, m.subset.count)));
        }
        if let Some(first) = &by_index[m.subset.index as usize] {
            return Err(bad(format!("is subset {} again (so is {})", m.subset.index, first.root.path().display())));
        }
        part.check_sizes()?;
        let want = read.subset_points(m.subset.index);
        let got = m.points + m.residues.iter().map(|r| r.points).sum::<u64>();
        if got != want {
            return Err(bad(format!("holds {got} points, the plan's subset {} has {want}", m.subset.index)));
        }
        let index = m.subset.index as usize;
        by_index[index] = Some(part);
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

/// Where the merged dataset goes: a staging folder that becomes it, or (for
/// object storage) a staging folder here whose files are uploaded.
enum Target {
    Local(Staging),
    Remote { place: Place, scratch: Staging, octree: PlaceWriter },
}

impl Target {
    fn dir(&self) -> &Path {
        match self {
            Target::Local(staging) => staging.path(),
            Target::Remote { scratch, .. } => scratch.path(),
        }
    }
}

/// Whether a dataset may be written at `place` in object storage: nothing
/// is there, or a dataset of pointao's (or the files of an unfinished one)
/// and `--force` replaces it. Anything else is refused, nothing of it touched.
fn check_remote_dataset(place: &Place, force: bool) -> Result<(), ConvertError> {
    let refuse = |problem: String| ConvertError::Output {
        path: place.path(),
        source: std::io::Error::new(std::io::ErrorKind::AlreadyExists, problem),
    };
    let names: Vec<String> = place.list_objects()?.unwrap_or_default().into_iter().map(|(n, _)| n).collect();
    let ours = [METADATA_FILE, HIERARCHY_FILE, OCTREE_FILE];
    let foreign: Vec<&str> = names.iter().map(String::as_str).filter(|n| !ours.contains(n)).collect();
    if !foreign.is_empty() {
        return Err(refuse(format!(
            "holds objects that are not a dataset's ({}); nothing is replaced",
            foreign.join(", ")
        )));
    }
    if names.is_empty() {
        return Ok(());
    }
    if !force {
        return Err(refuse(format!("holds a dataset ({}); --force replaces it", names.join(", "))));
    }
    if let Some(text) = place.join(METADATA_FILE).read()? {
        if output::format_of(&text).as_deref() != Some(FORMAT_NAME) {
            return Err(refuse(format!("its {METADATA_FILE} is not a pointao dataset's; nothing is replaced")));
        }
    }
    Ok(())
}

/// Uploads the dataset built in `dir` to `place`: the rest of `octree.bin`
/// (the sampled levels, after the `base` bytes of the parts' blocks already
/// sent through `octree`), then the hierarchy, then the metadata, which makes
/// it a dataset. An old dataset there (replaced with `--force`) loses its
/// metadata first, so that no reader opens its metadata with the new blocks.
/// The bytes uploaded.
fn upload_dataset(place: &Place, dir: &Path, base: u64, mut octree: PlaceWriter) -> Result<u64, ConvertError> {
    Place::Local(dir.join(OCTREE_FILE)).read_pieces_from(base, |piece| octree.write(piece))?;
    place.join(METADATA_FILE).delete_object()?;
    let mut bytes = octree.finish()?;
    bytes += place.join(HIERARCHY_FILE).upload(&dir.join(HIERARCHY_FILE))?;
    bytes += place.join(METADATA_FILE).upload(&dir.join(METADATA_FILE))?;
    Ok(bytes)
}

/// Merges the parts `dirs` of the plan at `plan_path` into the dataset `out`;
/// with `remove_parts`, removes each part once the dataset is complete.
pub fn merge(
    plan_path: &Path,
    dirs: &[PathBuf],
    out: &Path,
    run: &ConvertOptions,
    remove_parts: bool,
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
    let replace = Replace { force: opts.force, clean_stale: opts.clean_stale };
    let parts_bytes: u64 = parts.iter().map(|p| p.manifest.octree_bytes).sum();
    let mut target = match Place::for_output(out)? {
        Place::Local(_) => Target::Local(output::prepare(out, replace)?),
        place => {
            check_remote_dataset(&place, opts.force)?;
            let scratch_at = std::env::temp_dir().join(format!("pointao-merge-{}", std::process::id()));
            let scratch = output::prepare(&scratch_at, replace)?;
            // The residues' sampled levels add a few per cent to the parts' blocks: room for the part size.
            let octree = place.join(OCTREE_FILE).writer(parts_bytes + parts_bytes / 8)?;
            Target::Remote { place, scratch, octree }
        }
    };
    let dir = target.dir().to_path_buf();
    let mut bytes_read = read.bytes;
    phase("check", t);

    // The parts' blocks, one after the other; their records shifted by the parts before.
    let t = Instant::now();
    let octree = dir.join(OCTREE_FILE);
    let mut merged = std::fs::File::create(&octree).map_err(|e| ConvertError::output(&octree, e))?;
    let mut records = Vec::new();
    let attrs = schema.stored.len();
    let size = NodeRecord::record_size(attrs, true);
    let (mut base, mut bytes_streamed) = (0u64, 0u64);
    for p in &parts {
        bytes_read += p.manifest_bytes;
        let nodes = p.file(PART_NODES).read()?.ok_or_else(|| p.damaged(PART_NODES))?;
        bytes_read += nodes.len() as u64;
        if crc32fast::hash(&nodes) != p.manifest.nodes_crc || nodes.len() != p.manifest.nodes as usize * size {
            return Err(p.damaged(PART_NODES));
        }
        for r in nodes.chunks_exact(size) {
            let mut r = NodeRecord::read_from(r, attrs, true);
            for b in &mut r.blocks {
                b.0 += base;
            }
            records.push(r);
        }
        let copied = match (&mut target, p.file(OCTREE_FILE)) {
            (Target::Local(_), Place::Local(from)) => {
                let mut part = std::fs::File::open(&from).map_err(|e| ConvertError::input(&from, e))?;
                // std::io::copy between files is copy_file_range on Linux: the kernel (or the file server) moves the bytes.
                std::io::copy(&mut part, &mut merged).map_err(|e| ConvertError::output(&octree, e))?
            }
            (Target::Local(_), from) => {
                let (_, len) = from.read_pieces(|piece| {
                    std::io::Write::write_all(&mut merged, piece).map_err(|e| ConvertError::output(&octree, e))
                })?;
                bytes_streamed += len;
                len
            }
            (Target::Remote { octree: upload, .. }, from) => {
                let (_, len) = from.read_pieces(|piece| upload.write(piece))?;
                bytes_streamed += len;
                len
            }
        };
        if copied != p.manifest.octree_bytes {
            return Err(p.damaged(OCTREE_FILE));
        }
        base += copied;
    }
    if matches!(target, Target::Remote { .. }) {
        // The blocks are uploaded; the local file only holds the levels sampled next, after a hole as long as them.
        merged.set_len(base).map_err(|e| ConvertError::output(&octree, e))?;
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
            let m = &p.manifest;
            if m.record_len != schema.record_len {
                return Err(ConvertError::Part {
                    path: p.root.path(),
                    problem: format!("holds records of {} bytes, the plan's are {}", m.record_len, schema.record_len),
                });
            }
            // The residues in manifest order, each put in the store as soon as its bytes are in.
            let mut next = m.residues.iter();
            let mut current = next.next();
            let mut held = Vec::new();
            let (crc, len) = p.file(PART_RESIDUES).read_pieces(|bytes| {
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
            read_bytes += len;
            if crc != m.residues_crc || current.is_some() || !held.is_empty() {
                return Err(p.damaged(PART_RESIDUES));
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
    let written = write_dataset(&dir, records, octree_bytes, &info)?;
    let bytes_uploaded = match target {
        Target::Local(staging) => {
            staging.commit()?;
            0
        }
        // Dropped after the upload, the scratch staging folder goes with everything in it.
        Target::Remote { place, scratch, octree: upload } => upload_dataset(&place, scratch.path(), base, upload)?,
    };
    let mut warnings = opened.warnings.clone();
    if remove_parts {
        warnings.extend(parts.iter().filter_map(|p| p.remove().err()));
    }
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
        bytes_streamed,
        bytes_uploaded,
        phases,
        seconds: started.elapsed().as_secs_f64(),
        peak_rss_bytes: crate::memory::peak_rss_bytes(),
        warnings,
    })
}
