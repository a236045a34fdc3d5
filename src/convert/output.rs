//! Where a conversion writes: a [`Staging`] folder that becomes the dataset,
//! and what `--force` may replace.
//!
//! `--force` replaces only a folder that is a pointao dataset (its
//! `metadata.json` parses and names the format) and holds nothing but the
//! three files a dataset consists of, so a folder of the user's (or a dataset
//! with the input LAS or notes put inside it) is never deleted.

use super::ConvertError;
use crate::dataset::{FORMAT_NAME, HIERARCHY_FILE, METADATA_FILE, OCTREE_FILE};
use crate::staging::{kind_name, Kind, Refusal, Replace, Staging};
use std::path::Path;

/// Prepares the staging folder for a dataset at `out`.
pub fn prepare(out: &Path, replace: Replace) -> Result<Staging, ConvertError> {
    Ok(Staging::prepare(out, Kind::Folder, replace, Box::new(replaceable_dataset))?)
}

/// Whether `path` is a dataset folder that `--force` may replace.
pub fn replaceable_dataset(path: &Path) -> Result<(), Refusal> {
    let meta = std::fs::symlink_metadata(path).map_err(|e| Refusal::NotADataset { why: e.to_string() })?;
    if !meta.is_dir() {
        return Err(Refusal::NotAFolder { kind: kind_name(meta.file_type()) });
    }
    let text = match std::fs::read(path.join(METADATA_FILE)) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(Refusal::NotADataset { why: format!("no {METADATA_FILE}") })
        }
        Err(e) => return Err(Refusal::NotADataset { why: format!("{METADATA_FILE}: {e}") }),
    };
    let format = serde_json::from_slice::<serde_json::Value>(&text)
        .map_err(|_| Refusal::NotADataset { why: format!("{METADATA_FILE} is not JSON") })?
        .get("format")
        .and_then(|f| f.as_str().map(str::to_string));
    if format.as_deref() != Some(FORMAT_NAME) {
        let why = match format {
            Some(f) => format!("{METADATA_FILE} names format {f:?}, not {FORMAT_NAME:?}"),
            None => format!("{METADATA_FILE} names no format"),
        };
        return Err(Refusal::NotADataset { why });
    }
    only_files(path, &[METADATA_FILE, HIERARCHY_FILE, OCTREE_FILE])
}

/// The `format` a JSON file of ours names (a dataset's metadata, a plan, a
/// part's manifest); `None` for bytes that are not JSON or name none.
pub fn format_of(bytes: &[u8]) -> Option<String> {
    let value = serde_json::from_slice::<serde_json::Value>(bytes).ok()?;
    value.get("format")?.as_str().map(str::to_string)
}

/// Whether the folder `path` holds only regular files named in `names`.
pub fn only_files(path: &Path, names: &[&str]) -> Result<(), Refusal> {
    let entries = std::fs::read_dir(path).map_err(|e| Refusal::NotADataset { why: e.to_string() })?;
    let mut foreign = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| Refusal::NotADataset { why: e.to_string() })?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let is_file = entry.file_type().is_ok_and(|t| t.is_file());
        if !is_file || !names.contains(&name.as_str()) {
            foreign.push(name);
        }
    }
    if foreign.is_empty() {
        Ok(())
    } else {
        foreign.sort();
        Err(Refusal::Foreign { names: foreign })
    }
}
