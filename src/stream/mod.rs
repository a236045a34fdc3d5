//! Streaming: which nodes a view needs, loading them off the render thread,
//! and keeping a budgeted set resident.
//!
//! - [`selection`]: frustum culling, priority by projected size, point budget;
//! - [`decode`]: one node's positions and the one attribute its colour needs;
//! - [`colour`]: colour modes, ramps, ranges and legends; [`colour_density`] the density estimate;
//! - [`loader`]: worker threads fed by crossbeam channels;
//! - [`cache`]: the LRU of resident nodes with a byte budget.
//!
//! [`session`] is the frame loop that ties these to the GPU; [`output`] turns a drawn frame into an image.

pub mod cache;
pub mod colour;
pub mod colour_density;
#[cfg(feature = "figures")]
pub mod colour_legend;
pub mod decode;
pub mod loader;
pub mod output;
pub mod pick;
pub mod selection;
pub mod session;

pub use cache::NodeCache;
pub use colour::{ColorMode, ColorRange, ColorSpec, Legend, Ramp};
pub use decode::{ColorScale, DecodedNode};
pub use loader::{Done, LoadFailure, Loaded, Loader, PageLoaded};
pub use output::{aov_image, output_image, output_image_timed, Aov};
pub use pick::{pick, Picked};
pub use selection::{select, select_with_pages, Hierarchy, Selected, SelectionParams};
pub use session::{check_view, FailedNode, FrameStats, Session, SessionOptions};
