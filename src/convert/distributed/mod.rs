//! The three commands of a distributed conversion (`docs/distributed.md`):
//! [`plan`] (open and count, assign page groups to subsets), [`convert_subset`]
//! (one subset's part) and [`merge`] (the parts into one dataset). They run
//! the phases [`super::convert`] runs in one process, with the plan and the
//! parts written in between.

mod counts;
mod merge;
mod part;

pub use counts::{count_share, CountShareReport};
pub use merge::merge;
pub use part::convert_subset;

use super::budget::Budget;
use super::count::{Chunk, ChunkPlan};
use super::place::Place;
use super::subset::{self, plan_hash, PlanInput, PlanSettings, Subset, SubsetPlan, PLAN_FORMAT};
use super::{
    check_options, count_points, open_inputs, output, rescale_notes, ConvertError, ConvertOptions, Counted, Opened,
    Phase, Sampling,
};
use crate::progress::Progress;
use crate::staging::{Kind, Refusal, Replace, Staging};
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
    /// Bytes sent to object storage (a part written to a URL; 0 for a folder).
    pub uploaded_bytes: u64,
    pub seconds: f64,
    pub peak_rss_bytes: Option<u64>,
    pub warnings: Vec<String>,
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
    /// Bytes of the parts' `octree.bin` files copied into the dataset.
    pub bytes_copied: u64,
    /// Of them, the bytes that passed through this process: those of a part
    /// in object storage, or all where the dataset is there. Between local
    /// files the kernel (or the file server) copies them (`copy_file_range`)
    /// and none do.
    pub bytes_streamed: u64,
    /// Bytes sent to object storage (the dataset written to a URL).
    pub bytes_uploaded: u64,
    pub phases: Vec<Phase>,
    pub seconds: f64,
    pub peak_rss_bytes: Option<u64>,
    pub warnings: Vec<String>,
}

/// Absolute paths of `inputs`: the subsets run elsewhere, from other working folders. URLs stay as they are.
fn absolute_inputs(inputs: &[PathBuf]) -> Result<Vec<PathBuf>, ConvertError> {
    inputs
        .iter()
        .map(|p| match crate::remote::is_url(p) {
            true => Ok(p.clone()),
            false => std::path::absolute(p).map_err(|source| ConvertError::input(p, source)),
        })
        .collect()
}

/// Writes the plan of converting `inputs` with `opts` in `subsets` subsets
/// to `out`, counting the points here, or adding the counts files `counts`
/// of a count split by input file (`pointao plan --count-share`).
pub fn plan(
    inputs: &[PathBuf],
    out: &Path,
    subsets: u32,
    opts: &ConvertOptions,
    counts: &[PathBuf],
) -> Result<PlanReport, ConvertError> {
    let started = Instant::now();
    check_options(opts)?;
    if subsets == 0 {
        return Err(ConvertError::Plan { path: out.to_path_buf(), problem: "--subsets 0: at least 1".into() });
    }
    let place = Place::for_output(out)?;
    let staging = match &place {
        Place::Local(_) => Some(Staging::prepare(
            out,
            Kind::File,
            Replace { force: opts.force, clean_stale: opts.clean_stale },
            Box::new(replaceable_plan),
        )?),
        Place::Remote { .. } => {
            check_remote_plan(&place, opts.force)?;
            None
        }
    };
    let progress = Progress::new(opts.progress);
    let inputs = absolute_inputs(inputs)?;
    let opened = open_inputs(&inputs, opts)?;
    let total = opened.points();
    let (header, level) = counts::header_level(&opened)?;
    let budget = Budget::new(opts, opened.schema.record_len, level)?;
    let (mut notes, mut warnings) = (opened.schema.notes.clone(), opened.warnings.clone());
    let counted = match counts {
        [] => count_points(&opened, header, None, opts, &budget, &progress)?,
        files => match counts::add_shares(files, &opened, &header, level)? {
            // A share found points outside the header bounds: the grid is the tight bounds', counted anew here.
            added if added.outside => {
                warnings.push("a share found points outside the header bounds: all counted again here".into());
                count_points(&opened, header, None, opts, &budget, &progress)?
            }
            added => {
                Counted { grid: header, counts: added, decoded: Vec::new(), spills: Vec::new(), headers_hold: true }
            }
        },
    };
    progress.finish();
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
        inputs: opened.files.iter().map(plan_input).collect(),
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
    match staging {
        Some(staging) => {
            std::fs::write(staging.path(), &json).map_err(|e| ConvertError::output(out, e))?;
            staging.commit()?;
        }
        // One object, written in one request: whole or not at all.
        None => place.write(json.clone())?,
    }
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

/// What a plan records of an input: its path or URL, points, size and header bounds.
fn plan_input(f: &crate::input::InputFile) -> PlanInput {
    let b = f.header.bounds();
    PlanInput {
        path: f.path.display().to_string(),
        points: f.points(),
        bytes: f.bytes,
        bounds: [[b.min.x, b.min.y, b.min.z], [b.max.x, b.max.y, b.max.z]],
    }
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
    let bytes = match Place::new(path)?.read() {
        Ok(Some(bytes)) => bytes,
        Ok(None) => return Err(problem("cannot read: no such file".into())),
        Err(ConvertError::Input(e)) => return Err(problem(format!("cannot read: {e}"))),
        Err(e) => return Err(e),
    };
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
            let got = plan_input(f);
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

impl Phase {
    /// A phase begun at `t` and ended now (peak RSS: the process's, in the report).
    fn since(name: &str, t: Instant) -> Phase {
        Phase { name: name.into(), seconds: t.elapsed().as_secs_f64(), peak_rss_bytes: None }
    }
}

/// Whether a plan may be written to the object at `place`: none is there,
/// or a plan and `--force` replaces it.
fn check_remote_plan(place: &Place, force: bool) -> Result<(), ConvertError> {
    let Some(bytes) = place.read()? else { return Ok(()) };
    let problem = |problem: &str| ConvertError::Plan { path: place.path(), problem: problem.into() };
    match output::format_of(&bytes) {
        Some(f) if f == PLAN_FORMAT && force => Ok(()),
        Some(f) if f == PLAN_FORMAT => Err(problem("exists; --force replaces it")),
        _ => Err(problem("exists and is not a plan; nothing is replaced")),
    }
}

/// Whether `path` is a plan file that `--force` may replace.
fn replaceable_plan(path: &Path) -> Result<(), Refusal> {
    let text = std::fs::read(path).map_err(|e| Refusal::NotADataset { why: e.to_string() })?;
    match output::format_of(&text) {
        Some(f) if f == PLAN_FORMAT => Ok(()),
        _ => Err(Refusal::NotADataset { why: format!("not a plan ({PLAN_FORMAT})") }),
    }
}
