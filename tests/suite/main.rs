//! Every integration test, in one binary.
//!
//! Each file here was once its own test binary, and each of those linked the
//! whole stack (wgpu, egui, object_store, tokio ...): 24 links of it were most
//! of a cold CI build. As modules of one crate they link once. Run one file's
//! tests with `cargo test --release --test suite picture::`.

#[macro_use]
mod common;

mod analytic_ao;
mod ao_cost;
mod ao_defaults;
mod bad_input;
mod codec;
mod colour;
mod copc;
mod distributed;
mod fill;
mod measure;
mod octree;
mod paging;
mod picture;
mod picture2;
mod plots;
mod profile;
mod remote;
mod render;
mod roundtrip;
mod scale;
mod shading;
mod stream;
mod survey;
mod trust_cli;
mod trust_dataset;
mod trust_errors;
mod trust_input;
mod trust_output;
mod trust_serve;
mod view;
