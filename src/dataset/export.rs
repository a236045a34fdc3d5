//! Writing a dataset's points back to LAS/LAZ (COPC: [`super::copc`]; the
//! header and the record assembly both use are [`super::las_write`]).
//!
//! With no filter the file holds exactly the points that went in, at the
//! dataset's point format, scale and offset; a full export checks that it
//! wrote every point the metadata counts. The header carries the sources'
//! global encoding, file source ID, GUID, system identifier and creation date
//! (or today's, when they have none). The file is written in a staging folder
//! beside the target and moved into place at the end ([`crate::staging`]);
//! `--force` replaces only a regular file that is not one of the source
//! dataset's own files.

use super::las_write::{
    for_each_node, header_builder, stored_vlrs, ExportError, ExportFilter, ExportSummary, Placement,
};
use super::{Dataset, DatasetError};
use crate::staging::{kind_name, Kind, Refusal, Replace, Staging};
use las::{point::Format, PointDataBuilder, Version, Writer};
use std::fs::File;
use std::io::BufWriter;
use std::os::unix::fs::MetadataExt;
use std::path::Path;

/// What `export --force` may replace: a regular file that is none of the
/// source dataset's files (compared by device and inode, so no path spelling
/// or link gets around it).
pub fn replaceable_file(ds: &Dataset) -> impl Fn(&Path) -> Result<(), Refusal> + Send + Sync + 'static {
    let dataset = ds.path.clone();
    let sources: Vec<(&'static str, (u64, u64))> = ds
        .files()
        .into_iter()
        .filter_map(|(name, f)| std::fs::metadata(f).ok().map(|m| (name, (m.dev(), m.ino()))))
        .collect();
    move |path: &Path| {
        let meta = std::fs::symlink_metadata(path).map_err(|_| Refusal::NotAFile { kind: "missing file" })?;
        if !meta.is_file() {
            return Err(Refusal::NotAFile { kind: kind_name(meta.file_type()) });
        }
        match sources.iter().find(|(_, id)| *id == (meta.dev(), meta.ino())) {
            Some((file, _)) => Err(Refusal::Source { dataset: dataset.clone(), file }),
            None => Ok(()),
        }
    }
}

/// Exports the points of `ds` that pass `filter` to `out`: LAS or LAZ by its
/// suffix, COPC for `.copc.laz` ([`super::copc::write`]).
pub fn export(
    ds: &Dataset,
    out: &Path,
    filter: &ExportFilter,
    replace: impl Into<Replace>,
) -> Result<ExportSummary, ExportError> {
    let staging = Staging::prepare(out, Kind::File, replace.into(), Box::new(replaceable_file(ds)))?;
    let summary = if super::copc::is_copc_path(out) {
        super::copc::write(ds, out, staging.path(), filter)?
    } else {
        write_las(ds, out, staging.path(), filter)?
    };
    let summary = full_total(ds, filter, out, summary)?;
    staging.commit()?;
    Ok(summary)
}

/// The LAS/LAZ export: the dataset's LAS version (1.4 where returns need it) and point format.
fn write_las(ds: &Dataset, out: &Path, staged: &Path, filter: &ExportFilter) -> Result<ExportSummary, ExportError> {
    let m = &ds.metadata;
    let las_err = |source| ExportError::Las { path: out.to_path_buf(), source };
    let (mut major, mut minor) =
        m.las_version.split_once('.').and_then(|(a, b)| Some((a.parse().ok()?, b.parse().ok()?))).unwrap_or((1, 4));
    // LAS before 1.4 counts returns 1–5 only in its header; files that hold
    // higher return numbers (3 bits allow 7) are written as LAS 1.4.
    if (major, minor) < (1, 4) && max_legacy_return(ds)? > 5 {
        (major, minor) = (1, 4);
    }
    let (mut builder, shift) = header_builder(ds, Version::new(major, minor))?;
    let mut format = Format::new(m.point_format).map_err(las_err)?;
    format.extra_bytes = m.extra_bytes as u16;
    format.is_compressed = crate::input::is_laz_path(out);
    builder.point_format = format;
    for vlr in stored_vlrs(ds)? {
        if vlr.1 && (major, minor) >= (1, 4) {
            builder.evlrs.push(vlr.0);
        } else {
            builder.vlrs.push(vlr.0);
        }
    }
    let header = builder.into_header().map_err(las_err)?;

    let file = File::create(staged).map_err(|source| ExportError::Io { path: out.to_path_buf(), source })?;
    let mut writer = Writer::new(BufWriter::with_capacity(1 << 20, file), header).map_err(las_err)?;
    let placements = Placement::same_format(m);
    let record_len = usize::from(writer.header().point_format().len());
    let written = for_each_node(ds, filter, shift, &placements, record_len, |_, bytes| {
        if !bytes.is_empty() {
            let data = PointDataBuilder::new()
                .for_header(writer.header())
                .build_from_bytes(bytes.to_vec())
                .map_err(las_err)?;
            writer.write_points(&data).map_err(las_err)?;
        }
        Ok(())
    })
    .and_then(|s| writer.close().map(|()| s).map_err(las_err));
    match written {
        Ok(s) => Ok(s),
        Err(e) => {
            // las's Writer closes again on drop and panics if that fails too (a full disk): skip its drop.
            std::mem::forget(writer);
            Err(e)
        }
    }
}

/// `summary`, if the export is filtered or holds every point the metadata counts.
fn full_total(
    ds: &Dataset,
    filter: &ExportFilter,
    out: &Path,
    summary: ExportSummary,
) -> Result<ExportSummary, ExportError> {
    let expected = ds.metadata.points;
    if filter.points.is_empty() && filter.max_level.is_none() && filter.region.is_none() && summary.points != expected {
        let (dataset, out) = (ds.path.clone(), out.to_path_buf());
        return Err(ExportError::Total { dataset, out, exported: summary.points, expected });
    }
    Ok(summary)
}

/// Highest return number in a legacy-format dataset (0 if returns are not stored).
fn max_legacy_return(ds: &Dataset) -> Result<u8, DatasetError> {
    let Some(i) = ds.metadata.attribute_index(super::AttributeKind::Returns) else { return Ok(0) };
    if ds.metadata.point_format >= 6 {
        return Ok(0);
    }
    let mut block = Vec::new();
    let mut max = 0;
    for n in &ds.nodes {
        ds.read_block_into(n, i, &mut block)?;
        max = block.iter().map(|b| b & 7).fold(max, u8::max);
    }
    Ok(max)
}
