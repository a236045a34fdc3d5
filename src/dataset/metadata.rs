//! `metadata.json`: everything needed to interpret the binary files.

use super::{AttributeKind, Grid};
use serde::{Deserialize, Serialize};

pub const FORMAT_NAME: &str = "pointao-octree";
pub const FORMAT_VERSION: u32 = 1;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Bounds {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

/// One stored attribute: its kind, bytes per point in its block, and where it
/// sits in a record of the dataset's LAS point format (for export).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct StoredAttribute {
    pub name: AttributeKind,
    /// Bytes per point in the node block.
    pub size: usize,
    /// Element type, for readers: `u32x3`, `u16`, `u16x3`, `u8`, `i8`, `i16`, `f64`, `bytes`.
    pub r#type: String,
    /// Byte offset of the field in a LAS record of `point_format`.
    pub record_offset: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SourceFile {
    pub path: String,
    pub points: u64,
    pub point_format: u8,
    pub las_version: String,
    pub compressed: bool,
}

/// A VLR or EVLR carried from the input (CRS, extra-bytes description, …).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct StoredVlr {
    pub user_id: String,
    pub record_id: u16,
    pub description: String,
    pub extended: bool,
    pub data_hex: String,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Crs {
    pub wkt: Option<String>,
    pub epsg: Option<u32>,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Settings {
    pub sampling: String,
    pub max_leaf_points: u32,
    pub max_chunk_points: u64,
    pub memory_limit: u64,
    pub threads: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metadata {
    pub format: String,
    pub version: u32,
    pub points: u64,
    /// Tight bounds of the points themselves.
    pub bounds: Option<Bounds>,
    /// The octree cube and its integer lattice.
    pub grid: Grid,
    /// Minimum point distance at the root; halves per level.
    pub root_spacing: f64,
    /// LAS point format the stored fields follow (0–10).
    pub point_format: u8,
    /// LAS version of the input (major.minor), used again on export.
    pub las_version: String,
    /// Extra bytes per point in the LAS records (whether or not stored).
    pub extra_bytes: usize,
    pub attributes: Vec<StoredAttribute>,
    pub nodes: u64,
    /// Number of levels (deepest level + 1).
    pub levels: u32,
    pub hierarchy_record_size: usize,
    pub octree_bytes: u64,
    pub sources: Vec<SourceFile>,
    pub crs: Option<Crs>,
    pub vlrs: Vec<StoredVlr>,
    pub settings: Settings,
}

impl Metadata {
    /// Index of an attribute in the node records, if stored.
    pub fn attribute_index(&self, kind: AttributeKind) -> Option<usize> {
        self.attributes.iter().position(|a| a.name == kind)
    }
}

/// Element type name of an attribute of `size` bytes in `format`.
pub fn type_name(kind: AttributeKind, size: usize) -> &'static str {
    match (kind, size) {
        (AttributeKind::Position, _) => "u32x3",
        (AttributeKind::Rgb, _) => "u16x3",
        (AttributeKind::GpsTime, _) => "f64",
        (AttributeKind::ScanAngle, 1) => "i8",
        (AttributeKind::ScanAngle, _) => "i16",
        (AttributeKind::Intensity | AttributeKind::PointSourceId | AttributeKind::Nir, _) => "u16",
        (AttributeKind::Returns, 2) => "u8x2",
        (AttributeKind::Returns | AttributeKind::Classification | AttributeKind::UserData, _) => "u8",
        (AttributeKind::Waveform | AttributeKind::ExtraBytes, _) => "bytes",
    }
}
