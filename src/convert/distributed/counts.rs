//! The count pass split by input file: the one part of planning that reads
//! every point. `pointao plan --count-share K/M` counts the K-th of M shares
//! of the inputs (each machine opens every header, to fix the same grid, and
//! reads only its share's points) into a counts file; `pointao plan --counts
//! FILE...` adds the shares' counts and writes the plan, the same plan, byte
//! for byte, as one count of all the inputs.
//!
//! A share is a run of whole inputs holding about 1/M of the points (inputs
//! in their order, cut where the running point count passes each M-th). The
//! counts depend on the inputs (paths, points, sizes), the header grid and
//! the grid level, which all shares compute alike from the headers; each
//! counts file carries a hash of them, and the plan refuses one of other
//! inputs or settings, a share missing or given twice.

use super::{plan_input, ConvertError, ConvertOptions, Phase};
use crate::convert::count::{self, Counts, Share};
use crate::convert::place::Place;
use crate::convert::{header_grid, open_inputs, Opened};
use crate::dataset::Grid;
use crate::progress::Progress;
use serde::{Deserialize, Serialize};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The counts file's format name.
const COUNTS_FORMAT: &str = "pointao-counts";

/// What one share's count found (the counts file).
#[derive(Debug, Serialize, Deserialize)]
struct CountsFile {
    format: String,
    /// Hash of what fixes the counts: the inputs, the header grid, the level.
    key: String,
    /// This share, K of M.
    share: [u32; 2],
    /// The inputs it counted (indices into the plan's inputs).
    files: [usize; 2],
    level: u8,
    /// The cells holding points: (Morton index at `level`, points).
    cells: Vec<(u64, u64)>,
    tight: Option<([i64; 3], [i64; 3])>,
    outside: bool,
    moved: f64,
}

/// What `pointao plan --count-share` did.
#[derive(Debug, Clone, Serialize)]
pub struct CountShareReport {
    pub share: [u32; 2],
    /// Inputs counted of all the plan's, and their points.
    pub inputs: usize,
    pub points: u64,
    /// Whether a point lay outside the header bounds (the plan then counts everything again itself).
    pub outside: bool,
    pub phases: Vec<Phase>,
    pub seconds: f64,
    pub peak_rss_bytes: Option<u64>,
}

/// The inputs of share `k` of `m`: whole inputs, about 1/m of the points.
fn share_files(points: &[u64], k: u32, m: u32) -> Range<usize> {
    let total: u128 = points.iter().map(|&p| u128::from(p)).sum();
    let mut before = 0u128;
    let of = |before: u128| (before * u128::from(m)).checked_div(total).unwrap_or(0) as u32;
    let shares: Vec<u32> = points
        .iter()
        .map(|&p| {
            let s = of(before).min(m - 1);
            before += u128::from(p);
            s
        })
        .collect();
    let start = shares.iter().position(|&s| s >= k).unwrap_or(points.len());
    let end = shares.iter().position(|&s| s > k).unwrap_or(points.len());
    start..end.max(start)
}

/// The hash that ties a counts file to the inputs, grid and level it was counted for.
fn counts_key(opened: &Opened, grid: &Grid, level: u8) -> String {
    let inputs: Vec<_> = opened.files.iter().map(plan_input).collect();
    let bytes = serde_json::to_vec(&(inputs, grid, level)).expect("plain data serializes");
    crate::convert::subset::plan_hash(&bytes)
}

/// The header grid and its count level: what every share and the plan compute alike.
pub(super) fn header_level(opened: &Opened) -> Result<(Grid, u8), ConvertError> {
    let header = header_grid(&opened.files, &opened.schema)?;
    Ok((header, count::grid_level(&header, opened.points())))
}

/// Counts share `k` of `m` of `inputs` into the counts file `out`.
pub fn count_share(
    inputs: &[PathBuf],
    out: &Path,
    (k, m): (u32, u32),
    opts: &ConvertOptions,
) -> Result<CountShareReport, ConvertError> {
    let started = Instant::now();
    let bad = |problem: String| ConvertError::Plan { path: out.to_path_buf(), problem };
    if m == 0 || k >= m {
        return Err(bad(format!("--count-share {k}/{m}: K counts from 0 to M-1")));
    }
    let place = Place::for_output(out)?;
    if place.size()?.is_some() && !opts.force {
        return Err(bad("exists; --force replaces it".into()));
    }
    let t = Instant::now();
    let inputs = super::absolute_inputs(inputs)?;
    let opened = open_inputs(&inputs, opts)?;
    let (grid, level) = header_level(&opened)?;
    let points: Vec<u64> = opened.files.iter().map(|f| f.points()).collect();
    let files = share_files(&points, k, m);
    let opened_phase = Phase::since("open", t);
    let t = Instant::now();
    let budget = crate::convert::budget::Budget::new(opts, opened.schema.record_len, level)?;
    let progress = Progress::new(opts.progress);
    let share = Share { files: files.clone(), level };
    let counts =
        count::count(&opened.files, &share, &[], &opened.schema, &grid, opts.threads, budget.batch_points, &progress)?;
    progress.finish();
    let cells = counts.cells.iter().enumerate().filter(|(_, &c)| c > 0).map(|(i, &c)| (i as u64, c)).collect();
    let file = CountsFile {
        format: COUNTS_FORMAT.into(),
        key: counts_key(&opened, &grid, level),
        share: [k, m],
        files: [files.start, files.end],
        level,
        cells,
        tight: counts.tight,
        outside: counts.outside,
        moved: counts.moved,
    };
    let json =
        serde_json::to_vec(&file).map_err(|source| ConvertError::Metadata { path: out.to_path_buf(), source })?;
    place.write(json)?;
    Ok(CountShareReport {
        share: [k, m],
        inputs: files.len(),
        points: points[files].iter().sum(),
        outside: counts.outside,
        phases: vec![opened_phase, Phase::since("count", t)],
        seconds: started.elapsed().as_secs_f64(),
        peak_rss_bytes: crate::memory::peak_rss_bytes(),
    })
}

/// The counts of all the inputs, added from the counts files `paths`, which
/// must be every share of one split (K of M for each K once) counted for
/// these inputs, this grid and level.
pub(super) fn add_shares(paths: &[PathBuf], opened: &Opened, grid: &Grid, level: u8) -> Result<Counts, ConvertError> {
    let key = counts_key(opened, grid, level);
    let n_cells = 1usize << (3 * level);
    let mut sum = Counts { level, cells: vec![0; n_cells], tight: None, outside: false, moved: 0.0 };
    let mut seen: Vec<Option<&Path>> = Vec::new();
    for path in paths {
        let bad = |problem: String| ConvertError::Plan { path: path.clone(), problem };
        let bytes = Place::new(path)?.read()?.ok_or_else(|| bad("cannot read: no such file".into()))?;
        let file: CountsFile = serde_json::from_slice(&bytes)
            .map_err(|e| bad(format!("not a counts file of `pointao plan --count-share` ({e})")))?;
        if file.format != COUNTS_FORMAT {
            return Err(bad(format!("format {:?}, not {COUNTS_FORMAT:?}", file.format)));
        }
        if file.key != key || file.level != level {
            return Err(bad(format!(
                "counted other inputs or another grid (hash {}, these inputs' is {key})",
                file.key
            )));
        }
        let [k, m] = file.share;
        if seen.is_empty() {
            seen = vec![None; m as usize];
        }
        if m as usize != seen.len() || k >= m {
            return Err(bad(format!("is share {k} of {m}, the others are of {}", seen.len())));
        }
        if let Some(first) = seen[k as usize] {
            return Err(bad(format!("is share {k} of {m} again (so is {})", first.display())));
        }
        seen[k as usize] = Some(path);
        let mut cells = vec![0; n_cells];
        for &(i, c) in &file.cells {
            *cells.get_mut(i as usize).ok_or_else(|| bad(format!("cell {i} lies outside level {level}")))? = c;
        }
        let counted: u64 = cells.iter().sum();
        let inputs: u64 =
            opened.files.get(file.files[0]..file.files[1]).map_or(0, |f| f.iter().map(|f| f.points()).sum());
        if !file.outside && counted != inputs {
            return Err(bad(format!("holds {counted} points, its inputs {inputs}: damaged")));
        }
        sum.add(&Counts { level, cells, tight: file.tight, outside: file.outside, moved: file.moved });
    }
    if let Some(k) = seen.iter().position(Option::is_none) {
        return Err(ConvertError::Plan {
            path: paths[0].clone(),
            problem: format!("share {k} of {}: no counts file given", seen.len()),
        });
    }
    Ok(sum)
}

#[cfg(test)]
mod tests {
    use super::share_files;

    #[test]
    fn shares_are_runs_of_whole_inputs_that_cover_them_once() {
        let points = [10, 0, 40, 25, 25, 0, 100];
        for m in 1..=9 {
            let shares: Vec<_> = (0..m).map(|k| share_files(&points, k, m)).collect();
            let mut next = 0;
            for s in &shares {
                assert_eq!(s.start, next, "{m}: {shares:?}");
                next = s.end;
            }
            assert_eq!(next, points.len(), "{m}: {shares:?}");
        }
        assert_eq!(share_files(&points, 0, 2), 0..5, "the second half begins where 100 of the 200 points lie before");
        assert_eq!(share_files(&[0, 0], 1, 3), 2..2, "no points: all in share 0");
    }
}
