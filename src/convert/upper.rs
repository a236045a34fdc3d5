//! The levels above the chunks, out of core.
//!
//! Each chunk's root leaves a residue: the points its own subtree's sampling
//! left it, which the nodes above still choose from. At small memory limits
//! chunks are small and their roots hold a large share of the scan (half of
//! the 15M-point default scene at `--memory-limit 96M`), so holding every
//! residue in memory and indexing them as one tree would break the plan.
//!
//! Instead residues go to a spill file as chunks finish ([`ResidueStore`]),
//! and the levels above are built bottom up, one level a round: the residues
//! at the deepest level are grouped by parent, each group (at most eight
//! residues) is indexed on its own with those residues as leaves, and the
//! group's root becomes a residue of the next round. A node's points depend
//! only on its children's, which a group holds whole, so the result is the
//! one a single tree over all residues would give, whatever the grouping.

use super::index::{encode, Indexer, PointSet, Residue, Rule, Workspace};
use super::sampler::Sampler;
use super::writer::OctreeWriter;
use super::{ConvertError, ConvertOptions};
use crate::dataset::{FieldLayout, Grid, NodeKey};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::Write;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// A residue in the spill file: which node, its child mask, where its records are.
#[derive(Debug, Clone, Copy)]
pub struct Pending {
    pub key: NodeKey,
    pub child_mask: u8,
    offset: u64,
    pub points: u64,
}

/// An append-only file of residue records, read back by position.
pub struct ResidueStore {
    path: PathBuf,
    file: File,
    /// The end of the file, where the next residue goes.
    end: Mutex<u64>,
    record_len: usize,
}

impl ResidueStore {
    pub fn create(path: &Path, record_len: usize) -> Result<ResidueStore, ConvertError> {
        let file = File::options()
            .read(true)
            .write(true)
            .create_new(true)
            .open(path)
            .map_err(|e| ConvertError::output(path, e))?;
        Ok(ResidueStore { path: path.to_path_buf(), file, end: Mutex::new(0), record_len })
    }

    /// Appends a residue's records; its memory is freed when it returns.
    pub fn put(&self, r: Residue) -> Result<Pending, ConvertError> {
        self.put_records(r.key, r.child_mask, &r.points.records)
    }

    /// Appends records read elsewhere (a part's residues) as the residue of `key`.
    pub fn put_records(&self, key: NodeKey, child_mask: u8, records: &[u8]) -> Result<Pending, ConvertError> {
        let mut end = self.end.lock().map_err(|_| ConvertError::Poisoned { lock: "residue store" })?;
        (&self.file).write_all(records).map_err(|e| ConvertError::output(&self.path, e))?;
        let p = Pending { key, child_mask, offset: *end, points: (records.len() / self.record_len) as u64 };
        *end += records.len() as u64;
        Ok(p)
    }

    /// The records of residue `p`.
    pub fn records(&self, p: &Pending) -> Result<Vec<u8>, ConvertError> {
        let mut set = PointSet::new(self.record_len);
        self.get_into(p, &mut set)?;
        Ok(set.records)
    }

    fn get_into(&self, p: &Pending, set: &mut PointSet) -> Result<(), ConvertError> {
        let start = set.records.len();
        set.records.resize(start + p.points as usize * self.record_len, 0);
        self.file.read_exact_at(&mut set.records[start..], p.offset).map_err(|e| ConvertError::output(&self.path, e))
    }

    pub fn remove(self) -> Result<(), ConvertError> {
        drop(self.file);
        std::fs::remove_file(&self.path).map_err(|e| ConvertError::output(&self.path, e))
    }
}

/// What the upper levels may hold in memory.
pub struct UpperBudget {
    /// Points one worker may index at once (the chunk size of the plan).
    pub points_per_worker: u64,
    /// Bytes a point takes while indexed.
    pub bytes_per_point: u64,
    /// The memory limit and what the plan's fixed costs leave of it, for the message when a group does not fit.
    pub limit: u64,
}

/// Builds and writes the nodes above the chunk roots (the chunk roots
/// included) down to level `down_to`: every node below that level, and with
/// `down_to` 0 every node. Returns the residues left at or above `down_to`:
/// a subset stops at the page groups' level ([`crate::dataset::PAGE_LEVELS`])
/// and the merge goes on from their residues. A round joins residues of one
/// parent only, so the nodes are those of one run down to 0.
#[allow(clippy::too_many_arguments)]
pub fn index_upper_levels(
    mut pending: Vec<Pending>,
    store: &ResidueStore,
    grid: &Grid,
    stored: &[FieldLayout],
    opts: &ConvertOptions,
    writer: &OctreeWriter,
    budget: &UpperBudget,
    down_to: u8,
) -> Result<Vec<Pending>, ConvertError> {
    let threads = opts.threads.max(1);
    while let Some(deepest) = pending.iter().map(|p| p.key.level).max() {
        if deepest == 0 && down_to == 0 {
            // Only the root is left: nothing above samples from it, so all its points are its own.
            let root = pending[0];
            let mut set = PointSet::new(store.record_len);
            store.get_into(&root, &mut set)?;
            let all: Vec<u32> = (0..set.len() as u32).collect();
            let node = encode(grid, stored, root.key, root.child_mask, &set, &all);
            writer.sender().send(node)?;
            return Ok(Vec::new());
        }
        if deepest <= down_to {
            break;
        }
        // Group the deepest residues by parent; none of the others can lie inside those parents.
        let mut groups: BTreeMap<NodeKey, Vec<Pending>> = BTreeMap::new();
        let mut next = Vec::with_capacity(pending.len());
        for p in pending {
            if p.key.level == deepest {
                groups.entry(p.key.parent().expect("level > 0")).or_default().push(p);
            } else {
                next.push(p);
            }
        }
        let largest = groups.values().map(|g| g.iter().map(|p| p.points).sum::<u64>()).max().unwrap_or(0);
        // A group larger than one worker's share is indexed alone, with every worker's share.
        let workers = if largest <= budget.points_per_worker {
            threads
        } else if largest <= budget.points_per_worker * threads as u64 {
            1
        } else {
            let needed = budget.limit + (largest - budget.points_per_worker * threads as u64) * budget.bytes_per_point;
            return Err(ConvertError::MemoryLimit { limit: budget.limit, needed, threads });
        };
        let groups: Vec<(NodeKey, Vec<Pending>)> = groups.into_iter().collect();
        let results = Mutex::new(Vec::with_capacity(groups.len()));
        let queue = Mutex::new(groups.into_iter());
        std::thread::scope(|scope| -> Result<(), ConvertError> {
            let handles: Vec<_> = (0..workers)
                .map(|_| {
                    let sender = writer.sender();
                    let (queue, results) = (&queue, &results);
                    scope.spawn(move || -> Result<(), ConvertError> {
                        let mut sampler = Sampler::new(opts.sampling);
                        let mut work = Workspace::default();
                        loop {
                            let Some((parent, members)) = queue.lock().ok().and_then(|mut q| q.next()) else {
                                return Ok(());
                            };
                            let mut set = PointSet::new(store.record_len);
                            for m in &members {
                                store.get_into(m, &mut set)?;
                            }
                            let rule = |key: NodeKey, _: &PointSet, _: std::ops::Range<usize>| match members
                                .iter()
                                .find(|m| m.key == key)
                            {
                                Some(m) => Rule::Leaf { child_mask: m.child_mask },
                                None => Rule::Split,
                            };
                            let mut emit = |node| sender.send(node);
                            let mut indexer =
                                Indexer { grid, stored, sampler: &mut sampler, work: &mut work, emit: &mut emit };
                            let residue = indexer.run(set, parent, &rule)?;
                            let p = store.put(residue)?;
                            results.lock().map_err(|_| ConvertError::Poisoned { lock: "list of residues" })?.push(p);
                        }
                    })
                })
                .collect();
            for h in handles {
                h.join().map_err(|_| ConvertError::Panicked { thread: "indexing" })??;
            }
            Ok(())
        })?;
        next.extend(results.into_inner().map_err(|_| ConvertError::Poisoned { lock: "list of residues" })?);
        pending = next;
    }
    Ok(pending)
}
