//! The on-disk octree dataset (format version 4): shared types and the reader.
//!
//! A dataset is a folder of three files:
//!
//! - `metadata.json` ([`Metadata`]): counts, bounds, the integer grid, attributes, CRS, LAS header fields, settings;
//! - `hierarchy.bin` ([`NodeRecord`]): one fixed-size record per node, with a CRC-32 per block, in
//!   pages of [`PAGE_LEVELS`] levels (version 4, [`Page`]) or one breadth-first run (1 to 3);
//! - `octree.bin`: node blocks, one block per stored attribute (structure of
//!   arrays), compressed losslessly in version 3 ([`codec`]), as they are in 1 and 2.
//!
//! Positions never leave the integer domain of the input's scale: a point is
//! stored as three u32 offsets from its node's minimum corner, so a dataset at
//! UTM coordinates (or at 1e7 m) is exact on disk and never hands a large number
//! to the GPU. [`Grid`] owns that integer domain and its exact node arithmetic.
//!
//! Versions 1 (no checksums, no header fields), 2 (uncompressed blocks, what
//! `convert --compression off` writes) and 3 (one flat hierarchy, `convert
//! --paging off`) still open. Opening and its cross-checks are in `open.rs`
//! ([`Dataset::open`], [`Dataset::open_paged`]), node reads in `reader.rs`,
//! pages loaded after open in `paging.rs` ([`Dataset::load_page`]).
//!
//! A COPC file opens as a dataset too ([`copc`]): the same nodes, read from
//! its LAZ chunks ([`Dataset::read_node`]), and `export -o OUT.copc.laz`
//! writes one.

mod attributes;
pub mod check;
pub mod codec;
pub mod copc;
mod export;
pub mod filter;
pub mod grid;
mod hierarchy;
mod las_write;
mod metadata;
mod open;
mod paging;
mod points;
mod reader;
pub mod source;

pub use attributes::{record_layout, record_len, AttributeKind, FieldLayout};
pub use check::Corruption;
pub use export::{export, replaceable_file};
pub use filter::{ClassSet, ClipBox, PointFilter, ReturnFilter};
pub use grid::{Grid, NodeKey, MAX_LEVEL};
pub use hierarchy::{
    block_checksum, read_page, write_pages, NodeRecord, Page, PageRef, PAGE_HEADER_SIZE, PAGE_LEVELS, PAGE_REF_SIZE,
    RECORD_HEADER_SIZE,
};
pub use las_write::{ExportError, ExportFilter, ExportSummary, Region};
pub use metadata::{
    hex, type_name, unhex, Bounds, CreationDate, Crs, HeaderFields, HierarchyPages, Metadata, Settings, SourceFile,
    StoredAttribute, StoredVlr, FLAT_FORMAT_VERSION, FORMAT_NAME, FORMAT_VERSION, GLOBAL_ENCODING_KEPT,
    OLDEST_FORMAT_VERSION, UNCOMPRESSED_FORMAT_VERSION,
};
pub use paging::{HierarchyLoaded, UnloadedPage};
pub use points::{for_each_node_points, for_each_node_points_in, read_point, NodePoints, SurveyPoint};
pub use reader::{Dataset, DatasetError, Node, NodeData};

/// File names inside a dataset folder.
pub const METADATA_FILE: &str = "metadata.json";
pub const HIERARCHY_FILE: &str = "hierarchy.bin";
pub const OCTREE_FILE: &str = "octree.bin";
