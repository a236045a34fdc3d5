//! pointao: an out-of-core LiDAR point cloud streaming renderer.
//!
//! Data flows one way through the stages, one module each:
//! [`input`] (reading LAS/LAZ) → [`convert`] (the preprocessor) → [`dataset`]
//! (the on-disk octree) → stream → render → shading. [`synth`] makes
//! deterministic test scenes; [`bench`] measures the stages; [`survey`]
//! measures a dataset, saves measurements as GeoJSON and cuts profiles.
//! [`splitmix`] and [`stats`] are the small helpers they all share.

pub mod bench;
pub mod camera;
pub mod convert;
pub mod dataset;
pub mod info;
pub mod input;
pub mod memory;
pub mod progress;
pub mod remote;
pub mod render;
pub mod serve;
pub mod shading;
pub mod splitmix;
pub mod staging;
pub mod stats;
pub mod stream;
pub mod survey;
pub mod synth;
#[cfg(feature = "viewer")]
pub mod view;
