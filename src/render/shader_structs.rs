//! The structs the CPU and the shaders share, byte for byte.
//!
//! Each is `#[repr(C)]` + bytemuck, with a size assertion and a comment naming
//! the WGSL struct it mirrors. `Frame` is written once, in shaders/frame.wgsl,
//! a prelude prepended to every shader that binds it (WGSL has no includes);
//! the others live in the one shader that uses them. `tests/suite/render.rs` checks
//! with naga that every WGSL struct has the size of its mirror and each field
//! its offset, so the two sides cannot drift apart.

use bytemuck::{Pod, Zeroable};

/// One point as the GPU reads it: position relative to the node's origin
/// (small f32 numbers) and colour as RGBA8 with red in the low byte.
///
/// Mirrors `PointVertex` in shaders/splat_compute.wgsl and the instance
/// attributes (`@location(0)`, `@location(1)`) of shaders/splat_quad.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable)]
pub struct PointVertex {
    pub position: [f32; 3],
    /// RGBA8, red in the low byte (`u32::from_le_bytes([r, g, b, a])`).
    pub color: u32,
}
const _: () = assert!(std::mem::size_of::<PointVertex>() == 16);

impl PointVertex {
    pub fn new(position: [f32; 3], rgba: [u8; 4]) -> PointVertex {
        PointVertex { position, color: u32::from_le_bytes(rgba) }
    }

    /// The colour as `[r, g, b, a]`.
    pub fn rgba(&self) -> [u8; 4] {
        self.color.to_le_bytes()
    }
}

/// Per-frame constants. Mirrors `Frame` in shaders/frame.wgsl, the prelude of
/// splat_quad.wgsl, splat_compute.wgsl, splat_resolve.wgsl and normals.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable)]
pub struct FrameUniform {
    /// `clip_from_view × view_from_world_rotation`, applied to `p − eye`.
    pub clip_from_eye_relative: [[f32; 4]; 4],
    /// Target size in pixels.
    pub viewport: [f32; 2],
    pub inv_viewport: [f32; 2],
    /// Pixels covered by one world unit at view distance 1: `height / (2 tan(fov_y / 2))`.
    pub proj_scale: f32,
    pub tan_half_fov: f32,
    /// width / height.
    pub aspect: f32,
    /// Near plane, metres.
    pub near: f32,
    pub point_size: f32,
    pub min_point_px: f32,
    pub max_point_px: f32,
    pub width: u32,
    pub height: u32,
    /// Compute path: 1 = average the colours of every point within
    /// `blend_epsilon` of a pixel's nearest depth, 0 = the nearest point's colour.
    pub blend: u32,
    /// Relative depth window of the blend (0.01: points up to 1% farther than the nearest).
    pub blend_epsilon: f32,
    pub _pad0: u32,
    /// Which points the splat passes draw ([`super::filter::FrameFilter`]): 0 draws all.
    pub filter_bits: u32,
    pub returns_rule: u32,
    pub _pad1: [u32; 2],
    /// The clip box, eye-relative (xyz).
    pub clip_min: [f32; 4],
    pub clip_max: [f32; 4],
    /// Class c is kept where bit c % 32 of word c / 32 is set.
    pub classes: [[u32; 4]; 2],
}
const _: () = assert!(std::mem::size_of::<FrameUniform>() == 208);

/// Per-draw constants (one node, or one buffer of a node split for the
/// storage binding limit) of the quad path, bound with a dynamic offset.
/// Mirrors `Draw` in shaders/splat_quad.wgsl (the compute path reads its
/// nodes from a table of [`NodeDraw`] instead).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable)]
pub struct DrawUniform {
    /// (node origin − eye), computed in f64 and cast.
    pub eye_from_node: [f32; 3],
    /// The node's entry in the frame's LOD table ([`LodNode`]), where each
    /// point's walk to the deepest drawn level at its place starts (as on
    /// the compute path); with [`LEAF_LOD`] set, a node without drawn
    /// children whose points take its own spacing without a walk.
    pub lod: u32,
}
const _: () = assert!(std::mem::size_of::<DrawUniform>() == 16);

/// Marks a draw's LOD entry as a node without drawn children
/// ([`DrawUniform::lod`], [`NodeDraw::lod`]; `LEAF_LOD` in shaders/splat_lod.wgsl).
pub const LEAF_LOD: u32 = 1 << 31;

/// One drawn node range of the compute path, in the frame's node table.
/// Mirrors `NodeDraw` in shaders/splat_compute.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable)]
pub struct NodeDraw {
    /// (node origin − eye), computed in f64 and cast.
    pub eye_from_node: [f32; 3],
    /// One past the range's last point, an index into its pool buffer.
    pub end: u32,
    /// The range's node in the frame's LOD table ([`LodNode`]), where a
    /// point's walk to the deepest drawn level at its place starts.
    pub lod: u32,
    pub _pad: [u32; 3],
}
const _: () = assert!(std::mem::size_of::<NodeDraw>() == 32);

/// One drawn node in the compute path's LOD table: a point walks from its
/// node down through the drawn children that contain it and takes the
/// spacing of the last (Potree's adaptive size, per point). Mirrors
/// `LodNode` in shaders/splat_compute.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable)]
pub struct LodNode {
    /// (node box centre − eye), computed in f64 and cast: a point's octant is
    /// the side of it its eye-relative position lies on, per axis.
    pub eye_from_centre: [f32; 3],
    /// The spacing of the node's own level, world units.
    pub spacing: f32,
    /// 1 / half the box's extent per axis (0 for an empty box): the walk
    /// takes a point's place in the box in these units once, then finds each
    /// deeper octant by doubling it, without reading the children's centres.
    pub inv_half_extent: [f32; 3],
    pub _pad: u32,
    /// Per octant (bit 2 = x, bit 1 = y, bit 0 = z), the drawn child's
    /// index in this table, or [`super::NO_CHILD`].
    pub children: [u32; 8],
}
const _: () = assert!(std::mem::size_of::<LodNode>() == 64);

/// One workgroup of the compute path: up to `POINTS_PER_TASK` points of one
/// node range. Mirrors `Task` in shaders/splat_compute.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable)]
pub struct SplatTask {
    /// The workgroup's first point, an index into the pool buffer.
    pub first: u32,
    /// Index of the range in the node table.
    pub draw: u32,
}
const _: () = assert!(std::mem::size_of::<SplatTask>() == 8);

/// One compute dispatch (all the tasks of one pool buffer), bound with a
/// dynamic offset. Mirrors `Dispatch` in shaders/splat_compute.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable)]
pub struct DispatchUniform {
    /// The dispatch's first task in the frame's task list.
    pub task_base: u32,
    pub task_count: u32,
    /// Width of the 2-D grid of workgroups (both passes).
    pub groups_x: u32,
    /// 1 when the frame's radius cache has a slot for every task's points:
    /// the depth pass stores each point's splat radius there and the colour
    /// pass reads it instead of walking the LOD tree again.
    pub cached: u32,
}
const _: () = assert!(std::mem::size_of::<DispatchUniform>() == 16);
