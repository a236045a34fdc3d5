//! The on-disk octree dataset (format version 1): shared types and the reader.
//!
//! A dataset is a folder of three files:
//!
//! - `metadata.json` ([`Metadata`]): counts, bounds, the integer grid, attributes, CRS, settings;
//! - `hierarchy.bin` ([`NodeRecord`]): one fixed-size record per node, breadth first;
//! - `octree.bin`: node blocks, one block per stored attribute (structure of arrays).
//!
//! Positions never leave the integer domain of the input's scale: a point is
//! stored as three u32 offsets from its node's minimum corner, so a dataset at
//! UTM coordinates (or at 1e7 m) is exact on disk and never hands a large number
//! to the GPU. [`Grid`] owns that integer domain and its exact node arithmetic.

mod attributes;
mod export;
pub mod grid;
mod hierarchy;
mod metadata;
mod reader;

pub use attributes::{record_layout, record_len, AttributeKind, FieldLayout};
pub use export::{export, ExportError, ExportFilter, ExportSummary};
pub use grid::{Grid, NodeKey, MAX_LEVEL};
pub use hierarchy::{NodeRecord, RECORD_HEADER_SIZE};
pub use metadata::{
    type_name, Bounds, Crs, Metadata, Settings, SourceFile, StoredAttribute, StoredVlr, FORMAT_NAME, FORMAT_VERSION,
};
pub use reader::{Dataset, DatasetError, Node};

/// File names inside a dataset folder.
pub const METADATA_FILE: &str = "metadata.json";
pub const HIERARCHY_FILE: &str = "hierarchy.bin";
pub const OCTREE_FILE: &str = "octree.bin";
