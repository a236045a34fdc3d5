//! Writing a dataset's points back to LAS/LAZ.
//!
//! Each point's LAS record is reassembled from the stored attribute blocks
//! (attributes not stored are written as zero) at the dataset's point format,
//! scale and offset, so with no filter the file holds exactly the points that
//! went in. The file is written in a staging folder beside the target and
//! moved into place at the end ([`crate::staging`]); `--force` replaces only a
//! regular file that is not one of the source dataset's own files.

use super::{Dataset, NodeKey};
use crate::convert::unhex;
use crate::staging::{kind_name, Kind, Refusal, Staging, StagingError};
use las::{point::Format, Builder, PointDataBuilder, Transform, Vector, Version, Vlr, Writer};
use std::collections::VecDeque;
use std::fs::File;
use std::io::BufWriter;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ExportError {
    #[error("cannot write {}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("cannot write {}: {source}", path.display())]
    Las { path: PathBuf, source: las::Error },
    #[error(transparent)]
    Staging(#[from] StagingError),
}

/// Which points to export.
#[derive(Debug, Clone, Default)]
pub struct ExportFilter {
    /// World-space box, inclusive: (min, max).
    pub bbox: Option<([f64; 3], [f64; 3])>,
    /// Deepest level to include.
    pub max_level: Option<u8>,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct ExportSummary {
    pub points: u64,
    pub nodes: u64,
}

/// What `export --force` may replace: a regular file that is none of the
/// source dataset's files (compared by device and inode, so no path spelling
/// or link gets around it).
fn replaceable_file(ds: &Dataset) -> impl Fn(&Path) -> Result<(), Refusal> + Send + Sync + 'static {
    let dataset = ds.path.clone();
    let sources: Vec<(&'static str, (u64, u64))> = [super::METADATA_FILE, super::HIERARCHY_FILE, super::OCTREE_FILE]
        .into_iter()
        .filter_map(|f| std::fs::metadata(dataset.join(f)).ok().map(|m| (f, (m.dev(), m.ino()))))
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

pub fn export(ds: &Dataset, out: &Path, filter: &ExportFilter, force: bool) -> Result<ExportSummary, ExportError> {
    let staging = Staging::prepare(out, Kind::File, force, Box::new(replaceable_file(ds)))?;
    let m = &ds.metadata;
    let g = &m.grid;
    let las_err = |source| ExportError::Las { path: out.to_path_buf(), source };

    // Keep the dataset's offset when every point fits an i32 there; else centre the points.
    let tight = m.bounds.map(|b| {
        let u =
            |v: [f64; 3]| -> [i64; 3] { std::array::from_fn(|a| ((v[a] - g.offset[a]) / g.scale[a]).round() as i64) };
        (u(b.min), u(b.max))
    });
    let shift: [i64; 3] = std::array::from_fn(|a| match tight {
        Some((lo, hi)) if lo[a] < i64::from(i32::MIN) || hi[a] > i64::from(i32::MAX) => lo[a] / 2 + hi[a] / 2,
        _ => 0,
    });
    let transforms = Vector {
        x: Transform { scale: g.scale[0], offset: g.offset[0] + shift[0] as f64 * g.scale[0] },
        y: Transform { scale: g.scale[1], offset: g.offset[1] + shift[1] as f64 * g.scale[1] },
        z: Transform { scale: g.scale[2], offset: g.offset[2] + shift[2] as f64 * g.scale[2] },
    };

    let (mut major, mut minor) =
        m.las_version.split_once('.').and_then(|(a, b)| Some((a.parse().ok()?, b.parse().ok()?))).unwrap_or((1, 4));
    // LAS before 1.4 counts returns 1–5 only in its header; files that hold
    // higher return numbers (3 bits allow 7) are written as LAS 1.4.
    if (major, minor) < (1, 4) && max_legacy_return(ds) > 5 {
        (major, minor) = (1, 4);
    }
    let mut builder = Builder::from(Version::new(major, minor));
    let mut format = Format::new(m.point_format).map_err(las_err)?;
    format.extra_bytes = m.extra_bytes as u16;
    format.is_compressed = crate::las::is_laz_path(out);
    builder.point_format = format;
    builder.transforms = transforms;
    builder.generating_software = "pointao export".into();
    builder.system_identifier = "pointao".into();
    for v in &m.vlrs {
        let vlr = Vlr {
            user_id: v.user_id.clone(),
            record_id: v.record_id,
            description: v.description.clone(),
            data: unhex(&v.data_hex).unwrap_or_default(),
        };
        if v.extended && (major, minor) >= (1, 4) {
            builder.evlrs.push(vlr);
        } else {
            builder.vlrs.push(vlr);
        }
    }
    let header = builder.into_header().map_err(las_err)?;

    let file = File::create(staging.path()).map_err(|source| ExportError::Io { path: out.to_path_buf(), source })?;
    let mut writer = Writer::new(BufWriter::with_capacity(1 << 20, file), header).map_err(las_err)?;
    let written = write_points(ds, filter, shift, &mut writer).and_then(|s| writer.close().map(|()| s));
    let summary = match written {
        Ok(s) => s,
        Err(e) => {
            // las's Writer closes again on drop and panics if that fails too (a full disk): skip its drop.
            std::mem::forget(writer);
            return Err(las_err(e));
        }
    };
    drop(writer);
    staging.commit()?;
    Ok(summary)
}

/// Reassembles the records of every node that passes `filter` and writes them.
fn write_points<W: std::io::Write + std::io::Seek + Send + Sync + 'static>(
    ds: &Dataset,
    filter: &ExportFilter,
    shift: [i64; 3],
    writer: &mut Writer<W>,
) -> Result<ExportSummary, las::Error> {
    let m = &ds.metadata;
    let g = &m.grid;
    let record_len = usize::from(writer.header().point_format().len());
    let mut summary = ExportSummary { points: 0, nodes: 0 };
    let mut queue: VecDeque<NodeKey> = ds.root().map(|r| r.key).into_iter().collect();
    let mut bytes = Vec::new();
    while let Some(key) = queue.pop_front() {
        let Some(node) = ds.node(key) else { continue };
        if filter.max_level.is_some_and(|l| key.level > l) {
            continue;
        }
        if let Some((bmin, bmax)) = filter.bbox {
            let (nmin, nmax) = g.node_bounds(key);
            let tol: [f64; 3] = g.scale;
            if (0..3).any(|a| nmax[a] + tol[a] < bmin[a] || nmin[a] - tol[a] > bmax[a]) {
                continue;
            }
        }
        queue.extend(Dataset::children(node));
        summary.nodes += 1;
        let units = ds.units(node);
        let blocks: Vec<&[u8]> = (0..m.attributes.len()).map(|i| ds.block(node, i)).collect();
        bytes.clear();
        for (i, u) in units.iter().enumerate() {
            if let Some((bmin, bmax)) = filter.bbox {
                let w: [f64; 3] = std::array::from_fn(|a| u[a] as f64 * g.scale[a] + g.offset[a]);
                if (0..3).any(|a| w[a] < bmin[a] || w[a] > bmax[a]) {
                    continue;
                }
            }
            let start = bytes.len();
            bytes.resize(start + record_len, 0);
            let rec = &mut bytes[start..];
            for a in 0..3 {
                rec[a * 4..a * 4 + 4].copy_from_slice(&((u[a] - shift[a]) as i32).to_le_bytes());
            }
            for (attr, block) in m.attributes.iter().zip(&blocks).skip(1) {
                let src = &block[i * attr.size..(i + 1) * attr.size];
                rec[attr.record_offset..attr.record_offset + attr.size].copy_from_slice(src);
            }
            summary.points += 1;
        }
        if !bytes.is_empty() {
            let data =
                PointDataBuilder::new().for_header(writer.header()).build_from_bytes(std::mem::take(&mut bytes))?;
            writer.write_points(&data)?;
        }
    }
    Ok(summary)
}

/// Highest return number in a legacy-format dataset (0 if returns are not stored).
fn max_legacy_return(ds: &Dataset) -> u8 {
    let Some(i) = ds.metadata.attribute_index(super::AttributeKind::Returns) else { return 0 };
    if ds.metadata.point_format >= 6 {
        return 0;
    }
    ds.nodes.iter().flat_map(|n| ds.block(n, i).iter().map(|b| b & 7)).max().unwrap_or(0)
}
