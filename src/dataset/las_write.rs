//! What the LAS/LAZ export ([`super::export`]) and the COPC writer
//! ([`super::copc::write`]) share: the export's filter, summary and error,
//! the header built from the dataset, its stored (E)VLRs, and each point's
//! LAS record reassembled from the stored attribute blocks (attributes not
//! stored are written as zero) at the dataset's scale and offset.

use super::check::Corruption;
use super::filter::{class_of, returns_of, PointFilter};
use super::{AttributeKind, Dataset, DatasetError, Metadata, NodeData, NodeKey, StoredAttribute, METADATA_FILE};
use crate::staging::StagingError;
use las::feature::{FileSourceId, GpsStandardTime, SyntheticReturnNumbers};
use las::{Builder, GpsTimeType, Transform, Vector, Version, Vlr};
use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::Arc;

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ExportError {
    #[error("cannot write {}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("cannot write {}: {source}", path.display())]
    Las { path: PathBuf, source: las::Error },
    #[error(transparent)]
    Staging(#[from] StagingError),
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error(
        "{}: the export reached {exported} points, but {METADATA_FILE} counts {expected}; {} was not written",
        dataset.display(), out.display()
    )]
    Total { dataset: PathBuf, out: PathBuf, exported: u64, expected: u64 },
    #[error(
        "a point's {} coordinate ({units} lattice steps) lies outside the range {METADATA_FILE}'s bounds give, \
         which a LAS file's 32-bit coordinates are chosen to hold: the dataset's bounds are wrong",
        ["x", "y", "z"][*axis]
    )]
    OutOfRange { axis: usize, units: i64 },
}

/// Which points to export.
#[derive(Debug, Clone, Default)]
pub struct ExportFilter {
    /// The points kept: clip box, classes, returns ([`PointFilter`]).
    pub points: PointFilter,
    /// Deepest level to include (a coarser cloud).
    pub max_level: Option<u8>,
    /// A region the points must also lie in (a profile's strip), for shapes a clip box cannot say.
    pub region: Option<Arc<dyn Region>>,
}

/// A region of world space a walk keeps points of, besides a [`PointFilter`]:
/// a shape the stages below the survey tools need not know (a profile's
/// strip, a measured box). Tests are in f64 world coordinates.
pub trait Region: std::fmt::Debug + Send + Sync {
    /// Whether a node with world bounds `min`..`max` may hold a point inside;
    /// never false for a node that does (the walks pass bounds already
    /// widened by a lattice step).
    fn may_meet(&self, min: [f64; 3], max: [f64; 3]) -> bool;
    /// Whether a point at `p` is inside.
    fn contains(&self, p: [f64; 3]) -> bool;
}

/// Whether a node with bounds `min`..`max` may hold a point in `region`, the node widened by `slack` (COPC writers
/// may put a point a few lattice steps outside its node's box).
pub(super) fn region_may_meet(region: Option<&dyn Region>, min: [f64; 3], max: [f64; 3], slack: [f64; 3]) -> bool {
    region.is_none_or(|r| {
        r.may_meet(std::array::from_fn(|a| min[a] - slack[a]), std::array::from_fn(|a| max[a] + slack[a]))
    })
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct ExportSummary {
    pub points: u64,
    pub nodes: u64,
    /// What the output could not keep as the dataset had it, one line each.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
}

/// A header builder for `ds` at `version`: the dataset's scale, with its
/// offset where every point fits an i32 there (else the points centred, by
/// the returned shift in lattice units), and the sources' header fields.
pub(super) fn header_builder(ds: &Dataset, version: Version) -> Result<(Builder, [i64; 3]), ExportError> {
    let m = &ds.metadata;
    let g = &m.grid;
    let tight = m.bounds.map(|b| {
        let u =
            |v: [f64; 3]| -> [i64; 3] { std::array::from_fn(|a| ((v[a] - g.offset[a]) / g.scale[a]).round() as i64) };
        (u(b.min), u(b.max))
    });
    // Centred: hi - shift = ⌊(hi - lo) / 2⌋ and lo - shift = -⌈(hi - lo) / 2⌉
    // fit an i32 for any span of at most 2³² - 1 steps, the most a dataset has.
    let shift: [i64; 3] = std::array::from_fn(|a| match tight {
        Some((lo, hi)) if lo[a] < i64::from(i32::MIN) || hi[a] > i64::from(i32::MAX) => {
            (lo[a] + hi[a] + 1).div_euclid(2)
        }
        _ => 0,
    });
    let mut builder = Builder::from(version);
    builder.transforms = Vector {
        x: Transform { scale: g.scale[0], offset: g.offset[0] + shift[0] as f64 * g.scale[0] },
        y: Transform { scale: g.scale[1], offset: g.offset[1] + shift[1] as f64 * g.scale[1] },
        z: Transform { scale: g.scale[2], offset: g.offset[2] + shift[2] as f64 * g.scale[2] },
    };
    builder.generating_software = concat!("pointao ", env!("CARGO_PKG_VERSION")).into();
    builder.system_identifier = "pointao".into();
    if let Some(h) = &m.header {
        // Only what the written LAS version can say (a 1.0 header has no file source ID).
        if h.global_encoding & 1 != 0 && version.supports::<GpsStandardTime>() {
            builder.gps_time_type = GpsTimeType::Standard;
        }
        builder.has_synthetic_return_numbers =
            h.global_encoding & 8 != 0 && version.supports::<SyntheticReturnNumbers>();
        builder.has_wkt_crs = h.global_encoding & 16 != 0 && (version.major, version.minor) >= (1, 4);
        if version.supports::<FileSourceId>() {
            builder.file_source_id = h.file_source_id;
        }
        builder.guid = h.guid().unwrap_or_default();
        builder.system_identifier = las_text(&h.system_identifier);
    }
    builder.date = m.header.as_ref().and_then(|h| h.date()).or_else(|| Some(chrono::Utc::now().date_naive()));
    Ok((builder, shift))
}

/// The dataset's (E)VLRs as LAS records, each with whether it was extended.
pub(super) fn stored_vlrs(ds: &Dataset) -> Result<Vec<(Vlr, bool)>, ExportError> {
    let m = &ds.metadata;
    m.vlrs
        .iter()
        .map(|v| {
            let data = v.data().ok_or_else(|| DatasetError::Corrupt {
                path: ds.path.join(METADATA_FILE),
                problem: Corruption::VlrData { user_id: v.user_id.clone(), record_id: v.record_id },
            })?;
            let vlr =
                Vlr { user_id: v.user_id.clone(), record_id: v.record_id, description: v.description.clone(), data };
            Ok((vlr, v.extended))
        })
        .collect()
}

/// A LAS header string: at most 32 bytes, cut at a character boundary.
fn las_text(s: &str) -> String {
    let mut end = s.len().min(32);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    s[..end].to_string()
}

/// How one stored attribute is written into an output record: copied, or
/// turned from its LAS 1.0–1.3 form (point formats 0–5) into the LAS 1.4
/// one (formats 6–10), as LAS 1.4 writers do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Conversion {
    Copy,
    /// Return number and number of returns (3 bits each) to 4 bits each;
    /// scan direction and edge of flight line move to the flags byte.
    LegacyReturns,
    /// Class (5 bits) to a byte; synthetic, key-point, withheld to the flags
    /// byte; class 12 (overlap) to the overlap flag and class 1, as LAS 1.4 asks.
    LegacyClassification,
    /// Scan angle rank (i8, whole degrees) to i16 steps of 0.006° (rank / 0.006, rounded).
    LegacyScanAngle,
}

/// Where one stored attribute goes in an output record: the attribute's
/// index in the metadata, the output field's offset, and how it gets there.
#[derive(Debug, Clone, Copy)]
pub(super) struct Placement {
    pub attribute: usize,
    pub offset: usize,
    pub conversion: Conversion,
}

impl Placement {
    /// Every stored attribute, copied to where it sits in the dataset's own point format.
    pub(super) fn same_format(m: &Metadata) -> Vec<Placement> {
        let copy = |(attribute, a): (usize, &StoredAttribute)| Placement {
            attribute,
            offset: a.record_offset,
            conversion: Conversion::Copy,
        };
        m.attributes.iter().enumerate().skip(1).map(copy).collect()
    }

    /// Writes `src` (one point's value of the attribute) into `rec`.
    fn apply(&self, src: &[u8], rec: &mut [u8]) {
        let o = self.offset;
        match self.conversion {
            Conversion::Copy => rec[o..o + src.len()].copy_from_slice(src),
            Conversion::LegacyReturns => {
                let b = src[0];
                rec[o] = (b & 7) | ((b >> 3) & 7) << 4;
                rec[o + 1] |= b & 0xc0;
            }
            Conversion::LegacyClassification => {
                // The class byte sits one past the flags byte in formats 6–10.
                let (class, overlap) = match src[0] & 0x1f {
                    12 => (1, 8),
                    c => (c, 0),
                };
                rec[o] = class;
                rec[o - 1] |= (src[0] >> 5 & 7) | overlap;
            }
            Conversion::LegacyScanAngle => {
                let scaled = (f64::from(src[0] as i8) / 0.006).round() as i16;
                rec[o..o + 2].copy_from_slice(&scaled.to_le_bytes());
            }
        }
    }
}

/// Reassembles the records (`record_len` bytes each, attributes placed by
/// `placements`, attributes not placed zero) of every node that passes
/// `filter`, breadth first, and hands each node's records to `write`, empty
/// where the box leaves none; each node is read once ([`Dataset::read_node`]).
pub(super) fn for_each_node(
    ds: &Dataset,
    filter: &ExportFilter,
    shift: [i64; 3],
    placements: &[Placement],
    record_len: usize,
    mut write: impl FnMut(NodeKey, &[u8]) -> Result<(), ExportError>,
) -> Result<ExportSummary, ExportError> {
    let m = &ds.metadata;
    let g = &m.grid;
    let mut summary = ExportSummary { points: 0, nodes: 0, warnings: Vec::new() };
    let mut queue: VecDeque<NodeKey> = ds.root().map(|r| r.key).into_iter().collect();
    let mut bytes = Vec::new();
    let mut attributes: Vec<usize> = placements.iter().map(|p| p.attribute).collect();
    // The fields the filter tests, read as well where no placement writes them.
    let mut tested = |kind| {
        let i = m.attribute_index(kind)?;
        Some(attributes.iter().position(|&a| a == i).unwrap_or_else(|| {
            attributes.push(i);
            attributes.len() - 1
        }))
    };
    let class_block = filter.points.classes.and_then(|_| tested(AttributeKind::Classification));
    let returns_block = filter.points.returns.and_then(|_| tested(AttributeKind::Returns));
    let mut node_data = NodeData::default();
    while let Some(key) = queue.pop_front() {
        let Some(node) = ds.node(key) else { continue };
        if filter.max_level.is_some_and(|l| key.level > l) {
            continue;
        }
        let (nmin, nmax) = g.node_bounds(key);
        if !filter.points.node_may_pass(nmin, nmax, g.scale)
            || !region_may_meet(filter.region.as_deref(), nmin, nmax, g.scale)
        {
            continue;
        }
        queue.extend(Dataset::children(node));
        summary.nodes += 1;
        ds.read_node(node, &attributes, &mut node_data)?;
        let base: [i64; 3] = std::array::from_fn(|a| g.min_units[a] + node_data.base[a]);
        bytes.clear();
        for (i, p) in node_data.positions.chunks_exact(12).enumerate() {
            let u: [i64; 3] = std::array::from_fn(|a| {
                base[a] + i64::from(u32::from_le_bytes(p[a * 4..a * 4 + 4].try_into().unwrap()))
            });
            if !filter.points.is_empty() || filter.region.is_some() {
                let w: [f64; 3] = std::array::from_fn(|a| u[a] as f64 * g.scale[a] + g.offset[a]);
                if filter.region.as_ref().is_some_and(|r| !r.contains(w)) {
                    continue;
                }
                let byte =
                    |block: Option<usize>| block.map(|b| node_data.blocks[b][i * m.attributes[attributes[b]].size]);
                let class = byte(class_block).map(|c| class_of(m.point_format, c));
                let returns = byte(returns_block).map(|r| returns_of(m.point_format, r));
                if !filter.points.keeps(w, class, returns) {
                    continue;
                }
            }
            let start = bytes.len();
            bytes.resize(start + record_len, 0);
            let rec = &mut bytes[start..];
            for a in 0..3 {
                let raw =
                    i32::try_from(u[a] - shift[a]).map_err(|_| ExportError::OutOfRange { axis: a, units: u[a] })?;
                rec[a * 4..a * 4 + 4].copy_from_slice(&raw.to_le_bytes());
            }
            for (place, block) in placements.iter().zip(&node_data.blocks) {
                let size = m.attributes[place.attribute].size;
                place.apply(&block[i * size..(i + 1) * size], rec);
            }
            summary.points += 1;
        }
        write(key, &bytes)?;
    }
    Ok(summary)
}
