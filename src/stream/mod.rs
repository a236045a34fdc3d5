//! Streaming: which nodes a view needs, loading them off the render thread,
//! and keeping a budgeted set resident.
//!
//! - [`selection`]: frustum culling, priority by projected size, point budget;
//! - [`decode`]: one node's positions and the one attribute its colour needs;
//! - [`loader`]: worker threads fed by crossbeam channels;
//! - [`cache`]: the LRU of resident nodes with a byte budget.
//!
//! The frame loop that ties these to the GPU lives in `crate::session`.

pub mod cache;
pub mod decode;
pub mod loader;
pub mod selection;

pub use cache::NodeCache;
pub use decode::{ColorMode, ColorScale, DecodedNode};
pub use loader::{Done, LoadFailure, Loaded, Loader, PageLoaded};
pub use selection::{select, select_with_pages, Hierarchy, Selected, SelectionParams};
