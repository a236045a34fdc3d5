//! The wgpu splat renderer: visible nodes in, a G-buffer out.
//!
//! How a frame is drawn ([`Renderer::render`]):
//! 1. **Splat** the draw items into the G-buffer (colour, linear depth,
//!    Depth32Float reverse-Z; see [`GBuffer`]) by one of two paths:
//!    - [`SplatMode::Quad`]: instanced screen-aligned quads, one per point,
//!      round, sized like Potree's adaptive points (node spacing × projection
//!      / distance, clamped in pixels), hardware depth test;
//!    - [`SplatMode::Compute`]: a compute-shader rasterizer (Schütz et al.
//!      2021) whose points cover round footprints sized as the quads' but by
//!      the deepest level drawn at each point's place (no LOD seams): a
//!      32-bit `atomicMax` of the depth per footprint pixel, a second dispatch
//!      that projects again and adds the colour of every point within 1% of
//!      the pixel's nearest depth (or keeps the nearest's: `blend` off), and
//!      a full-screen resolve writing the same G-buffer targets as the quads.
//! 2. **Fill** (`fill` on): a compute pass fills background pixels that
//!    covered pixels enclose, from the farthest surface around them, so no
//!    silhouette grows (see `fill`).
//! 3. **Normals**: a compute pass reconstructs view-space normals from the
//!    linear depth.
//!
//! Precision: positions reach the GPU only as f32 relative to their node's
//! origin, and each draw carries `eye_from_node = node_origin − eye`,
//! computed in f64 by the caller ([`DrawItem::new`]) and cast; shaders apply
//! `clip_from_eye_relative` to `eye_from_node + position`. No UTM-sized
//! number reaches the GPU. Depth is reverse-Z with an infinite far plane
//! (see [`crate::camera`]).
//!
//! Long-lived objects (pipelines, layouts, targets of one size) live in
//! [`Renderer`]; per-frame data is the [`FrameParams`] and the list of
//! [`DrawItem`]s; per-node GPU data is a [`GpuNode`]. One WGSL file per pass
//! lives in `shaders/`; the structs they share with the CPU are in [`shader_structs`].
//! The wgpu descriptor helpers and readbacks every pass uses, here and in
//! `shading`, are in `wgpu_util`, and GPU time in `timer`: no pass imports
//! from the renderer that sequences it.
//!
//! Coordinates: pixel (0, 0) is the top-left; view space looks down −Z with Y
//! up (so a surface facing the camera has normal (0, 0, 1)).

mod blit;
mod context;
mod fill;
pub mod filter;
mod gbuffer;
pub mod holes;
mod node;
mod normals;
mod renderer;
pub mod shader_structs;
mod splat_compute;
mod splat_quad;
pub(crate) mod timer;
pub(crate) mod wgpu_util;
pub use timer::GpuTimes;

pub use blit::BlitPass;
pub use context::RenderContext;
pub use gbuffer::GBuffer;
pub use node::{GpuNode, GPU_BYTES_PER_POINT};
pub(crate) use renderer::rgba_image;
pub use renderer::Renderer;
pub use shader_structs::PointVertex;

use crate::camera::Camera;
use glam::DVec3;

/// Every WGSL file of the renderer, (file name, source), for validation tests.
pub const SHADERS: &[(&str, &str)] = &[
    ("splat_quad.wgsl", splat_quad::SHADER),
    ("splat_compute.wgsl", splat_compute::SHADER),
    ("splat_resolve.wgsl", splat_compute::RESOLVE_SHADER),
    ("fill_gbuffer.wgsl", fill::SHADER),
    ("fill_splats.wgsl", splat_compute::FILL_SHADER),
    ("normals.wgsl", normals::SHADER),
    ("blit.wgsl", blit::SHADER),
];

/// Errors of the renderer: its setup, and reading results back from a GPU
/// that was lost or refused a mapping.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RenderError {
    #[error(
        "no wgpu adapter found{detail}: install a GPU driver, or Mesa's lavapipe \
         (Debian: apt-get install mesa-vulkan-drivers libvulkan1) or llvmpipe (libegl-mesa0)"
    )]
    NoAdapter { detail: String },
    #[error("adapter {adapter:?} refused to create a device: {source}")]
    RequestDevice {
        adapter: String,
        #[source]
        source: wgpu::RequestDeviceError,
    },
    #[error("the GPU failed while {what} (was the device lost?)")]
    Gpu {
        /// What was being done: "reading back the colour target", "drawing a frame", …
        what: &'static str,
        #[source]
        cause: GpuFailure,
    },
}

/// Which step of the GPU work failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GpuFailure {
    #[error("waiting for the GPU: {0}")]
    Poll(wgpu::PollError),
    #[error("mapping the readback buffer: {0}")]
    Map(wgpu::BufferAsyncError),
    #[error("the GPU never answered the mapping request")]
    NoCallback,
    #[error("{0}")]
    Range(wgpu::MapRangeError),
    /// What wgpu reported, on one line (on a lost device, the objects made
    /// from it are invalid).
    #[error("{0}")]
    Wgpu(String),
}

/// Which splat path draws the frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SplatMode {
    /// Instanced splats through the hardware rasterizer: one triangle a point, the compute path's footprint.
    Quad,
    /// Compute-shader rasterizer: the same round, adaptive footprints, depth by
    /// atomics, colours of the nearest surface blended. The default: on the
    /// bridge view of the 15M-point scene (1280×720, 1M points, lavapipe) it
    /// leaves 3.2 % holes against the quads' 5.7 % (no LOD seams: each point
    /// takes the spacing of the deepest level drawn where it is) and its splat
    /// work takes 162 ms against 518 ms.
    #[default]
    Compute,
}

/// No drawn child in that octant ([`DrawItem::children`]).
pub const NO_CHILD: u32 = u32::MAX;

/// One node to draw this frame.
#[derive(Clone, Copy)]
pub struct DrawItem<'a> {
    pub node: &'a GpuNode,
    /// (node origin − eye), computed in f64 and cast.
    pub eye_from_node: [f32; 3],
    /// (node box centre − eye), f64 and cast; with `half_extent`,
    /// `children` and `level_spacing` both splat paths size each point by
    /// the deepest level drawn at its place (shaders/splat_lod.wgsl), so
    /// neighbouring nodes of different levels meet without holes, blobs or seams.
    pub eye_from_centre: [f32; 3],
    /// Half the node box's extent per axis, world units.
    pub half_extent: [f32; 3],
    /// The spacing of the node's own level: what its points take where no drawn child contains them.
    pub level_spacing: f32,
    /// Per octant (bit 2 = x, bit 1 = y, bit 0 = z), the index in the frame's
    /// items of the drawn child there, or [`NO_CHILD`].
    pub children: [u32; 8],
}

impl<'a> DrawItem<'a> {
    /// Takes the f64 origin and eye and subtracts them before the cast. No
    /// children: every point takes `spacing`.
    pub fn new(node: &'a GpuNode, node_origin: DVec3, eye: DVec3, spacing: f64) -> DrawItem<'a> {
        let eye_from_node = (node_origin - eye).as_vec3().to_array();
        DrawItem {
            node,
            eye_from_node,
            eye_from_centre: eye_from_node,
            half_extent: [0.0; 3],
            level_spacing: spacing as f32,
            children: [NO_CHILD; 8],
        }
    }

    /// The node's place in the frame's tree of drawn nodes: its box (min,
    /// max), its own level's spacing and its drawn children (indices into the items).
    pub fn with_children(
        self,
        (min, max): (DVec3, DVec3),
        eye: DVec3,
        level_spacing: f64,
        children: [u32; 8],
    ) -> DrawItem<'a> {
        DrawItem {
            eye_from_centre: ((min + max) * 0.5 - eye).as_vec3().to_array(),
            half_extent: ((max - min) * 0.5).as_vec3().to_array(),
            level_spacing: level_spacing as f32,
            children,
            ..self
        }
    }
}

/// Splat diameter as a multiple of the node spacing, unless a user says
/// otherwise: poisson neighbours sit 1–1.5 spacings apart, so 1.5 closes most gaps.
pub const DEFAULT_POINT_SIZE: f32 = 1.5;

/// Whether the compute path blends the colours of the nearest surface unless a
/// user says otherwise: averaging every point near the nearest depth removes
/// the speckle of one arbitrary winner per pixel (Schütz et al. 2021).
pub const DEFAULT_BLEND: bool = true;

/// How much farther than a pixel's nearest depth (relative) a point may lie and
/// still add its colour: 1% is a metre at 100 m, thinner than a roof, thicker
/// than the noise of one surface.
pub const DEFAULT_BLEND_EPSILON: f32 = 0.01;

/// Whether the hole fill runs unless a user says otherwise: it closes the
/// gaps between splats that surface encloses, and leaves real gaps alone.
pub const DEFAULT_FILL: bool = true;

/// The per-frame settings of [`Renderer::render`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameParams {
    /// `clip_from_view × view_from_world_rotation` (reverse-Z, infinite), applied to `p − eye`.
    pub clip_from_eye_relative: glam::Mat4,
    /// Vertical field of view, radians.
    pub fov_y: f32,
    /// Near plane, metres: the one `clip_from_eye_relative` was built with (the
    /// compute path turns its depth back into distance with it; points nearer are culled).
    pub near: f32,
    pub splat: SplatMode,
    /// Splat diameter as a multiple of the node spacing (both paths).
    pub point_size: f32,
    /// Clamp of the projected splat diameter, pixels (both paths): the maximum
    /// bounds the pixels a close point costs the compute path.
    pub min_point_px: f32,
    pub max_point_px: f32,
    /// Compute path: average the colours of the points within `blend_epsilon`
    /// of each pixel's nearest depth; off keeps the nearest point's colour
    /// (exact ties: the largest packed RGBA, so frames do not flicker).
    pub blend: bool,
    /// Relative depth window of `blend`: a point adds its colour where its view
    /// distance is at most the nearest's × (1 + ε).
    pub blend_epsilon: f32,
    /// Fill background pixels that surface encloses, from the farthest
    /// surface around them (both paths; before the normals).
    pub fill: bool,
    /// Fit normals in the normal pass. Off, the pass only publishes the linear
    /// depth and every normal is 0: for shading that reads no normals
    /// ([`crate::shading::Shading::needs_normals`]: none and EDL), which then
    /// does not pay the fit (a fixed cost of every frame: 25 taps a pixel).
    pub normals: bool,
    /// Clear colour of the colour target (linear depth, normal, depth clear to 0).
    pub background: [f32; 4],
    /// Which points both splat paths draw (none set: all), for this frame's eye.
    pub filter: filter::FrameFilter,
}

/// The frame settings a user chooses, apart from the camera, the target size
/// and the splat path: `--point-size`, `--blend`, `--fill`, and whether the
/// chosen shading reads normals. What `render`, `demo` and the benches keep
/// from frame to frame (the viewer's own settings fill [`FrameParams`] directly).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameSettings {
    pub point_size: f32,
    pub blend: bool,
    pub fill: bool,
    pub normals: bool,
}

impl FrameSettings {
    /// The frame for `camera` at `width × height` on `splat`, with these settings.
    pub fn params(&self, camera: &Camera, (width, height): (u32, u32), splat: SplatMode) -> FrameParams {
        FrameParams {
            point_size: self.point_size,
            blend: self.blend,
            fill: self.fill,
            normals: self.normals,
            ..FrameParams::new(camera, width, height).with_splat(splat)
        }
    }
}

impl FrameParams {
    /// The camera's projection for a `width × height` target, with the default
    /// settings: quad splats, [`DEFAULT_POINT_SIZE`], 1–32 px, [`DEFAULT_BLEND`]
    /// within [`DEFAULT_BLEND_EPSILON`], [`DEFAULT_FILL`], black background.
    pub fn new(camera: &Camera, width: u32, height: u32) -> FrameParams {
        let aspect = f64::from(width.max(1)) / f64::from(height.max(1));
        FrameParams {
            clip_from_eye_relative: camera.clip_from_eye_relative(aspect),
            fov_y: camera.fov_y as f32,
            near: camera.near as f32,
            splat: SplatMode::default(),
            point_size: DEFAULT_POINT_SIZE,
            min_point_px: 1.0,
            max_point_px: 32.0,
            blend: DEFAULT_BLEND,
            blend_epsilon: DEFAULT_BLEND_EPSILON,
            fill: DEFAULT_FILL,
            normals: true,
            background: [0.0, 0.0, 0.0, 1.0],
            filter: filter::FrameFilter::default(),
        }
    }

    pub fn with_splat(self, splat: SplatMode) -> FrameParams {
        FrameParams { splat, ..self }
    }

    /// These settings drawing only what `filter` keeps, for a frame seen from `eye`.
    pub fn with_filter(self, filter: &crate::dataset::PointFilter, eye: glam::DVec3) -> FrameParams {
        FrameParams { filter: filter::FrameFilter::new(filter, eye), ..self }
    }
}
