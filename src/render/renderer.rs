//! The long-lived renderer: layouts, pipelines and targets of one size, and
//! the frame: splat (quad or compute) → fill (when on) → normals.
//!
//! Per-draw constants (`DrawUniform`: eye_from_node, LOD table entry) go into
//! one uniform buffer per frame, one slot per draw at the device's dynamic
//! offset alignment, so a frame of thousands of nodes is one buffer write and
//! one bind group with a dynamic offset, not a bind group per node (quad
//! path). Node points live in the renderer's pool ([`super::node`]); the
//! compute path draws each pool buffer with one dispatch per pass, whatever
//! the number of nodes ([`super::splat_compute`]).

use super::blit::BlitPass;
use super::fill::FillPass;
use super::gbuffer::{self, GBuffer};
use super::node::{self, GpuNode, NodeChunk, PointPool};
use super::normals::NormalPass;
use super::shader_structs::{DrawUniform, FrameUniform, LodNode, PointVertex, LEAF_LOD};
use super::splat_compute::ComputeSplatPass;
use super::splat_quad::QuadSplatPass;
use super::timer::{GpuTimer, GpuTimes};
use super::wgpu_util::{dynamic_uniform_entry, read_texture, scoped, storage_entry, uniform_entry};
use super::{DrawItem, FrameParams, RenderContext, RenderError, SplatMode, NO_CHILD};
use std::num::NonZeroU64;

/// The frame's timestamps (see [`super::timer`]): start, end of the splat
/// work, end of the fill (without fill: the start of the normals), end.
const TIMESTAMPS: u32 = 4;
const START: Option<u32> = Some(0);
const SPLATS_END: Option<u32> = Some(1);
const FILL_END: Option<u32> = Some(2);
const FRAME_END: Option<u32> = Some(3);

/// Pipelines, layouts and the G-buffer for one target size.
pub struct Renderer {
    gbuffer: GBuffer,
    frame_buffer: wgpu::Buffer,
    frame_layout: wgpu::BindGroupLayout,
    points_layout: wgpu::BindGroupLayout,
    pool: PointPool,
    draws: DrawSlots,
    quad: QuadSplatPass,
    compute: ComputeSplatPass,
    fill: FillPass,
    normals: NormalPass,
    blit: BlitPass,
    timer: Option<GpuTimer>,
    timing: bool,
    max_points_per_buffer: u32,
    max_groups_per_dimension: u32,
}

/// The quad path's per-draw uniform buffer, its LOD table (the same
/// [`LodNode`]s as the compute path's) and the group-0 bind group of both.
struct DrawSlots {
    buffer: wgpu::Buffer,
    lods: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    capacity: u32,
    lod_capacity: u32,
    stride: u32,
}

impl DrawSlots {
    fn new(
        device: &wgpu::Device,
        layout: &wgpu::BindGroupLayout,
        frame: &wgpu::Buffer,
        capacity: u32,
        lod_capacity: u32,
    ) -> DrawSlots {
        let lod_capacity = lod_capacity.max(1);
        let lods = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("quad LOD table"),
            size: u64::from(lod_capacity) * size_of::<LodNode>() as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let alignment = device.limits().min_uniform_buffer_offset_alignment.max(1);
        let stride = (std::mem::size_of::<DrawUniform>() as u32).div_ceil(alignment) * alignment;
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("draw uniforms"),
            size: u64::from(stride) * u64::from(capacity),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("frame and draw uniforms"),
            layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: frame.as_entire_binding() },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer: &buffer,
                        offset: 0,
                        size: NonZeroU64::new(std::mem::size_of::<DrawUniform>() as u64),
                    }),
                },
                wgpu::BindGroupEntry { binding: 2, resource: lods.as_entire_binding() },
            ],
        });
        DrawSlots { buffer, lods, bind_group, capacity, lod_capacity, stride }
    }
}

/// Finite, non-negative, else 0.
fn sane(x: f32) -> f32 {
    if x.is_finite() && x > 0.0 {
        x
    } else {
        0.0
    }
}

fn frame_uniform(frame: &FrameParams, width: u32, height: u32) -> FrameUniform {
    let (w, h) = (width as f32, height as f32);
    let tan_half_fov = (0.5 * frame.fov_y).tan();
    let min_point_px = sane(frame.min_point_px);
    FrameUniform {
        clip_from_eye_relative: frame.clip_from_eye_relative.to_cols_array_2d(),
        viewport: [w, h],
        inv_viewport: [1.0 / w, 1.0 / h],
        proj_scale: sane(h / (2.0 * tan_half_fov)),
        tan_half_fov,
        aspect: w / h,
        near: frame.near,
        point_size: sane(frame.point_size),
        min_point_px,
        max_point_px: sane(frame.max_point_px).max(min_point_px),
        width,
        height,
        blend: u32::from(frame.blend),
        blend_epsilon: sane(frame.blend_epsilon),
        _pad0: 0,
        filter_bits: frame.filter.filter,
        returns_rule: frame.filter.returns_rule,
        _pad1: [0; 2],
        clip_min: frame.filter.clip_min,
        clip_max: frame.filter.clip_max,
        classes: frame.filter.classes,
    }
}

impl Renderer {
    pub fn new(ctx: &RenderContext, width: u32, height: u32) -> Renderer {
        let device = &ctx.device;
        let (width, height) = (width.max(1), height.max(1));
        let frame_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("frame uniform"),
            size: std::mem::size_of::<FrameUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let stages = wgpu::ShaderStages::VERTEX_FRAGMENT | wgpu::ShaderStages::COMPUTE;
        let frame_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("frame and draw uniforms"),
            entries: &[
                uniform_entry::<FrameUniform>(0, stages),
                dynamic_uniform_entry::<DrawUniform>(1, stages),
                storage_entry(2, wgpu::ShaderStages::VERTEX, true, NonZeroU64::new(size_of::<LodNode>() as u64)),
            ],
        });
        let points_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("node points"),
            entries: &[
                storage_entry(0, wgpu::ShaderStages::COMPUTE, true, NonZeroU64::new(size_of::<PointVertex>() as u64)),
                storage_entry(1, wgpu::ShaderStages::COMPUTE, true, NonZeroU64::new(4)),
            ],
        });
        let gbuffer = GBuffer::new(device, width, height);
        let limits = device.limits();
        Renderer {
            draws: DrawSlots::new(device, &frame_layout, &frame_buffer, 64, 64),
            quad: QuadSplatPass::new(device, &frame_layout),
            compute: ComputeSplatPass::new(device, &points_layout),
            fill: FillPass::new(device, &frame_buffer, &gbuffer),
            normals: NormalPass::new(device, &frame_buffer, &gbuffer),
            blit: BlitPass::new(device, &gbuffer.color_view),
            timer: GpuTimer::new(ctx, "reading back the frame's timestamps", TIMESTAMPS),
            timing: true,
            pool: PointPool::new(node::max_points_per_buffer(&limits)),
            max_points_per_buffer: node::max_points_per_buffer(&limits),
            max_groups_per_dimension: limits.max_compute_workgroups_per_dimension,
            gbuffer,
            frame_buffer,
            frame_layout,
            points_layout,
        }
    }

    /// New targets for a new size (a size of 0 is taken as 1).
    pub fn resize(&mut self, ctx: &RenderContext, width: u32, height: u32) {
        let (width, height) = (width.max(1), height.max(1));
        if (width, height) == (self.gbuffer.width, self.gbuffer.height) {
            return;
        }
        self.gbuffer = GBuffer::new(&ctx.device, width, height);
        self.compute.resize();
        self.fill.resize(&ctx.device, &self.frame_buffer, &self.gbuffer);
        self.normals.resize(&ctx.device, &self.frame_buffer, &self.gbuffer);
        self.blit.set_source(&ctx.device, &self.gbuffer.color_view);
    }

    pub fn width(&self) -> u32 {
        self.gbuffer.width
    }

    pub fn height(&self) -> u32 {
        self.gbuffer.height
    }

    /// The most points one GPU buffer holds on this device; bigger nodes are split.
    pub fn max_points_per_buffer(&self) -> u32 {
        self.max_points_per_buffer
    }

    /// Whether [`Renderer::render`] measures GPU time (when the device can; on by
    /// default). Measuring waits for each frame to finish, unless deferred.
    pub fn set_gpu_timing(&mut self, on: bool) {
        self.timing = on;
    }

    /// With `true` (the viewer), [`Renderer::render`] never waits for its
    /// timestamps: it returns the figures of an earlier frame once they have
    /// arrived ([`GpuTimes::frame`] says which), else `None` (see [`super::timer`]).
    pub fn set_gpu_timing_deferred(&mut self, deferred: bool) {
        if let Some(timer) = self.timer.as_mut() {
            timer.set_deferred(deferred);
        }
    }

    /// Copies the points to the GPU, into the renderer's point pool, split into
    /// ranges of at most [`Renderer::max_points_per_buffer`] points (the storage
    /// binding limit). Dropping the node gives its ranges back. A node is drawn
    /// only by the renderer that uploaded it (others skip it).
    ///
    /// # Panics
    /// With more than `u32::MAX` points.
    pub fn upload(&self, ctx: &RenderContext, points: &[PointVertex]) -> GpuNode {
        self.upload_tagged(ctx, points, &[])
    }

    /// [`Renderer::upload`] with each point's tag word ([`super::filter::PointTag`]),
    /// which the frame's class and return filters read; `tags` empty: none known.
    ///
    /// # Panics
    /// When `tags` is neither empty nor one a point.
    pub fn upload_tagged(&self, ctx: &RenderContext, points: &[PointVertex], tags: &[u32]) -> GpuNode {
        self.pool.upload(&ctx.device, &ctx.queue, &self.points_layout, points, tags)
    }

    /// Draws the items into the G-buffer, fills its holes (`frame.fill`) and
    /// reconstructs normals. Returns the
    /// GPU times when timestamp queries exist (and timing is on); an error
    /// naming the step when the GPU fails meanwhile (a lost device).
    ///
    /// Items with a non-finite `eye_from_node` are skipped; a non-finite or
    /// negative spacing counts as 0 (the splat gets `min_point_px`).
    ///
    /// # Panics
    /// In [`SplatMode::Compute`], when `width × height × 16` bytes (the blend
    /// sums) exceed the device's storage binding limit (128 MiB on lavapipe:
    /// about 8M pixels, more than 4K UHD).
    pub fn render(
        &mut self,
        ctx: &RenderContext,
        frame: &FrameParams,
        items: &[DrawItem],
    ) -> Result<Option<GpuTimes>, RenderError> {
        scoped(ctx, "drawing a frame", || self.draw(ctx, frame, items))
    }

    fn draw(
        &mut self,
        ctx: &RenderContext,
        frame: &FrameParams,
        items: &[DrawItem],
    ) -> Result<Option<GpuTimes>, RenderError> {
        let (width, height) = (self.gbuffer.width, self.gbuffer.height);
        let device = &ctx.device;
        ctx.queue.write_buffer(&self.frame_buffer, 0, bytemuck::bytes_of(&frame_uniform(frame, width, height)));

        // Every range of every visible node of this renderer's pool.
        let pool = self.pool.lock();
        // (chunk, index of its item, item)
        let mut ranges: Vec<(NodeChunk, u32, &DrawItem)> = Vec::new();
        let mut drawn = vec![false; items.len()];
        for (i, item) in items.iter().enumerate().filter(|(_, i)| i.eye_from_node.iter().all(|v| v.is_finite())) {
            debug_assert!(item.node.points() == 0 || item.node.is_in(&self.pool), "a node of another renderer");
            if item.node.is_in(&self.pool) {
                drawn[i] = true;
                ranges.extend(item.node.chunks.iter().filter(|c| c.points > 0).map(|c| (*c, i as u32, item)));
            }
        }

        // The tree of drawn nodes, one entry an item, where both paths look
        // up each point's size (shaders/splat_lod.wgsl); a child that is
        // not drawn (or out of range) is no child.
        let lods: Vec<LodNode> = items
            .iter()
            .map(|i| LodNode {
                eye_from_centre: i.eye_from_centre,
                spacing: sane(i.level_spacing),
                inv_half_extent: i.half_extent.map(|h| if h > 0.0 && h.is_finite() { 1.0 / h } else { 0.0 }),
                _pad: 0,
                children: i.children.map(|c| if drawn.get(c as usize) == Some(&true) { c } else { NO_CHILD }),
            })
            .collect();
        // An item's reference into `lods` as both paths' draws carry it: its
        // index, flagged when it has no drawn child (no walk needed).
        let lod_ref = |i: u32| {
            let leaf = lods.get(i as usize).is_some_and(|l| l.children.iter().all(|c| *c == NO_CHILD));
            if leaf {
                i | LEAF_LOD
            } else {
                i
            }
        };
        let timer = self.timer.as_ref().filter(|_| self.timing);
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frame") });
        match frame.splat {
            SplatMode::Quad => {
                // One draw slot per range, one LOD entry per item.
                let slots = u32::try_from(ranges.len()).expect("fewer than 4G draws");
                let lod_count = u32::try_from(lods.len()).expect("fewer than 4G items");
                if slots > self.draws.capacity || lod_count > self.draws.lod_capacity {
                    self.draws = DrawSlots::new(
                        device,
                        &self.frame_layout,
                        &self.frame_buffer,
                        slots.max(self.draws.capacity).next_power_of_two(),
                        lod_count.max(self.draws.lod_capacity).next_power_of_two(),
                    );
                }
                if !lods.is_empty() {
                    ctx.queue.write_buffer(&self.draws.lods, 0, bytemuck::cast_slice(&lods));
                }
                let stride = self.draws.stride as usize;
                if !ranges.is_empty() {
                    let mut bytes = vec![0u8; ranges.len() * stride];
                    for (i, (_, item_index, item)) in ranges.iter().enumerate() {
                        let uniform = DrawUniform { eye_from_node: item.eye_from_node, lod: lod_ref(*item_index) };
                        let at = i * stride;
                        bytes[at..at + std::mem::size_of::<DrawUniform>()]
                            .copy_from_slice(bytemuck::bytes_of(&uniform));
                    }
                    ctx.queue.write_buffer(&self.draws.buffer, 0, &bytes);
                }
                let draws: Vec<(u32, &wgpu::Buffer, &wgpu::Buffer, NodeChunk)> = ranges
                    .iter()
                    .enumerate()
                    .filter_map(|(i, (chunk, _, _))| {
                        let buffer = pool.buffers.get(chunk.buffer)?.as_ref()?;
                        Some(((i * stride) as u32, &buffer.buffer, &buffer.tags, *chunk))
                    })
                    .collect();
                let mut pass = begin_gbuffer_pass(
                    &mut encoder,
                    &self.gbuffer,
                    "splat quad",
                    frame.background,
                    timer.map(|t| t.render_pass(START, SPLATS_END)),
                );
                self.quad.draw(&mut pass, &self.draws.bind_group, &draws, frame.filter.filter != 0);
            }
            SplatMode::Compute => {
                let ranges: Vec<(NodeChunk, [f32; 3], u32)> =
                    ranges.iter().map(|(c, i, item)| (*c, item.eye_from_node, lod_ref(*i))).collect();
                self.compute.rasterize(
                    device,
                    &ctx.queue,
                    &mut encoder,
                    &self.frame_buffer,
                    &self.gbuffer,
                    frame.blend,
                    &pool,
                    &ranges,
                    &lods,
                    self.max_groups_per_dimension,
                    timer.map(|t| t.compute_pass(START, None)),
                );
                let mut pass = begin_gbuffer_pass(
                    &mut encoder,
                    &self.gbuffer,
                    "splat resolve",
                    frame.background,
                    timer.map(|t| t.render_pass(None, SPLATS_END)),
                );
                self.compute.resolve(&mut pass);
            }
        }
        drop(pool);
        if frame.fill {
            let timestamps = timer.map(|t| t.compute_pass(None, FILL_END));
            match frame.splat {
                SplatMode::Quad => self.fill.encode(&mut encoder, &self.gbuffer, timestamps),
                // From the rasterizer's winners, without copies.
                SplatMode::Compute => self.compute.fill(&mut encoder, timestamps),
            }
        }
        let normals_start = if frame.fill { None } else { FILL_END };
        self.normals.encode(&mut encoder, frame.normals, timer.map(|t| t.compute_pass(normals_start, FRAME_END)));
        if let Some(timer) = timer {
            timer.resolve(&mut encoder);
        }
        ctx.queue.submit([encoder.finish()]);
        let Some(timer) = timer else { return Ok(None) };
        Ok(timer.read_ms(ctx)?.map(|t| GpuTimes {
            splat_ms: t.ms[0],
            fill_ms: t.ms[1] - t.ms[0],
            frame_ms: t.ms[2],
            frame: t.frame,
        }))
    }

    /// GPU bytes of the compute path's per-pixel buffers (depth, nearest
    /// colour, blend sums: 16 bytes a pixel, kept between frames; 0 until that
    /// path draws). Not part of the node budget.
    pub fn compute_bytes(&self) -> u64 {
        self.compute.target_bytes()
    }

    pub fn gbuffer(&self) -> &GBuffer {
        &self.gbuffer
    }

    /// The colour target (RGBA8, as stored).
    pub fn read_color(&self, ctx: &RenderContext) -> Result<image::RgbaImage, RenderError> {
        let bytes = read_texture(ctx, &self.gbuffer.color, 4, "reading back the colour target")?;
        Ok(rgba_image(self.gbuffer.width, self.gbuffer.height, bytes))
    }

    /// Linear depth (view distance, metres; 0 = no point), row-major, top row first.
    pub fn read_linear_depth(&self, ctx: &RenderContext) -> Result<Vec<f32>, RenderError> {
        let bytes = read_texture(ctx, &self.gbuffer.linear_depth, 4, "reading back the linear depth")?;
        Ok(bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect())
    }

    /// The view distance each pixel's splat wrote (0 = no point), before the
    /// normals pass replaces it with the fitted surface's: what the splat
    /// paths themselves produced, to compare them.
    pub fn read_splat_depth(&self, ctx: &RenderContext) -> Result<Vec<f32>, RenderError> {
        let bytes = read_texture(ctx, &self.gbuffer.linear_depth_bits, 4, "reading back the splat depth")?;
        Ok(bytes.chunks_exact(4).map(|b| f32::from_bits(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))).collect())
    }

    /// View-space normals (0 where none), row-major, top row first.
    pub fn read_normals(&self, ctx: &RenderContext) -> Result<Vec<[f32; 3]>, RenderError> {
        let bytes = read_texture(ctx, &self.gbuffer.normal, 8, "reading back the normals")?;
        Ok(gbuffer::decode_normals(&bytes))
    }

    /// Copies the colour target to a surface texture (scaled if the sizes differ).
    pub fn blit_to(&self, ctx: &RenderContext, target: &wgpu::TextureView, format: wgpu::TextureFormat) {
        self.blit.blit(ctx, target, format);
    }
}

/// A render pass on the G-buffer that clears it: colour to `background`,
/// linear depth bits and depth to 0 (reverse-Z: 0 is infinitely far).
fn begin_gbuffer_pass<'e>(
    encoder: &'e mut wgpu::CommandEncoder,
    gbuffer: &GBuffer,
    label: &str,
    background: [f32; 4],
    timestamp_writes: Option<wgpu::RenderPassTimestampWrites<'_>>,
) -> wgpu::RenderPass<'e> {
    let [r, g, b, a] = background.map(f64::from);
    let attachment = |view, clear| {
        Some(wgpu::RenderPassColorAttachment {
            view,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations { load: wgpu::LoadOp::Clear(clear), store: wgpu::StoreOp::Store },
        })
    };
    encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: &[
            attachment(&gbuffer.color_view, wgpu::Color { r, g, b, a }),
            attachment(&gbuffer.linear_depth_bits_view, wgpu::Color::TRANSPARENT),
        ],
        depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
            view: &gbuffer.depth_view,
            depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(0.0), store: wgpu::StoreOp::Store }),
            stencil_ops: None,
        }),
        timestamp_writes,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}

/// RGBA8 bytes of a `width × height` target read back whole as an image.
pub(crate) fn rgba_image(width: u32, height: u32, bytes: Vec<u8>) -> image::RgbaImage {
    image::RgbaImage::from_raw(width, height, bytes).expect("read_texture returns 4 bytes a pixel of an RGBA8 target")
}
