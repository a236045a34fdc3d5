//! The survey tools, headless: measurements ([`measure`]), saving them and
//! camera bookmarks as GeoJSON ([`geojson`]) and profiles ([`profile`]).
//!
//! Everything here is f64 world coordinates, exact at UTM-size offsets:
//! points come from [`crate::dataset`] as `units × scale + offset`, and no
//! value passes through the renderer's camera-relative f32.

pub mod geojson;
pub mod measure;
#[cfg(feature = "figures")]
pub mod overlay;
pub mod profile;
#[cfg(feature = "figures")]
mod profile_plot;

pub use geojson::{Bookmark, GeoJsonError, SurveyFile};
pub use measure::{Kind, LinearUnit, MeasureError, Measurement, Values};
pub use profile::{profile, PlotOptions, ProfileError, ProfilePoint, ProfileSummary, Strip};
