//! The on-disk octree dataset (format version 3): shared types and the reader.
//!
//! A dataset is a folder of three files:
//!
//! - `metadata.json` ([`Metadata`]): counts, bounds, the integer grid, attributes, CRS, LAS header fields, settings;
//! - `hierarchy.bin` ([`NodeRecord`]): one fixed-size record per node, breadth first, with a CRC-32 per block;
//! - `octree.bin`: node blocks, one block per stored attribute (structure of
//!   arrays), compressed losslessly in version 3 ([`codec`]), as they are in 1 and 2.
//!
//! Positions never leave the integer domain of the input's scale: a point is
//! stored as three u32 offsets from its node's minimum corner, so a dataset at
//! UTM coordinates (or at 1e7 m) is exact on disk and never hands a large number
//! to the GPU. [`Grid`] owns that integer domain and its exact node arithmetic.
//! Opening cross-checks the three files ([`check`]); version 1 datasets (no
//! checksums, no header fields) and version 2 (uncompressed blocks, what
//! `convert --compression off` writes) still open.

mod attributes;
pub mod check;
pub mod codec;
mod export;
pub mod grid;
mod hierarchy;
mod metadata;
mod reader;

pub use attributes::{record_layout, record_len, AttributeKind, FieldLayout};
pub use check::Corruption;
pub use export::{export, ExportError, ExportFilter, ExportSummary};
pub use grid::{Grid, NodeKey, MAX_LEVEL};
pub use hierarchy::{block_checksum, NodeRecord, RECORD_HEADER_SIZE};
pub use metadata::{
    hex, type_name, unhex, Bounds, CreationDate, Crs, HeaderFields, Metadata, Settings, SourceFile, StoredAttribute,
    StoredVlr, FORMAT_NAME, FORMAT_VERSION, GLOBAL_ENCODING_KEPT, OLDEST_FORMAT_VERSION, UNCOMPRESSED_FORMAT_VERSION,
};
pub use reader::{Dataset, DatasetError, Node};

/// File names inside a dataset folder.
pub const METADATA_FILE: &str = "metadata.json";
pub const HIERARCHY_FILE: &str = "hierarchy.bin";
pub const OCTREE_FILE: &str = "octree.bin";
