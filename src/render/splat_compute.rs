//! The compute splat path: a software rasterizer of round, adaptive splats
//! and its resolve (shaders/splat_compute.wgsl, shaders/splat_resolve.wgsl).
//!
//! Why: the hardware pipeline spends most of its time on two triangles per
//! point; one thread per point with an atomic per covered pixel is many
//! times faster (Schütz et al. 2021). Each point covers the pixels of a
//! round splat sized as the quad path sizes them (spacing × point size,
//! projected with the point's own depth, clamped to `max_point_px`), but
//! with the spacing of the deepest level drawn *at the point's place*: the
//! point walks the frame's tree of drawn nodes ([`LodNode`]) from its node
//! down through the drawn children that contain it (Potree's per-point
//! adaptive size). So where a node's neighbour or a part of it is drawn at a
//! finer level, its points there shrink to that level's spacing and
//! elsewhere keep their own, and neighbouring nodes of different levels
//! meet without holes or blobs (the quads size a whole node by the deepest
//! level drawn anywhere below it). wgpu has
//! no portable 64-bit atomics, so depth and colour cannot be packed in one
//! word; instead
//! 1. `depth_main`: per point, `atomicMax` of the depth's bits (reverse-Z:
//!    positive, larger is closer, and ordered like u32) over its footprint
//!    into `depth_bits[w × h]`;
//! 2. `color_main`: per point again, the same projection and footprint; at
//!    each pixel whose nearest depth it reaches it adds r, g, b and 1 to
//!    `sums[2 × w × h]` (blend on: every point within 1% of the nearest
//!    distance, the high-quality shading of Schütz et al.; two words a pixel,
//!    r | g << 16 and count | b << 16, so two atomics a covered pixel, not
//!    four; see splat_compute.wgsl for why no sum overflows), or takes the
//!    `atomicMax` of its colour into `colors[w × h]` (blend off: the nearest,
//!    ties to the largest colour, so frames do not flicker). It binds
//!    `depth_bits` read-only. Projecting twice costs a second read of the
//!    points; it replaced a 12-byte hint per point, which cannot say which
//!    of a footprint's pixels a point won;
//! 3. resolve: a full-screen triangle writes colour (sums / count, or the
//!    nearest colour), linear depth (near / depth) and `frag_depth` into the
//!    G-buffer, exactly the targets the quad path writes.
//!
//! The per-pixel buffers (16 bytes a pixel) are allocated the first time this
//! path draws at a size; a frame clears the depth and the one colour buffer
//! its blend setting uses.
//!
//! The cost of a frame does not depend on the number of nodes: the points
//! live in the renderer's pool (a few large buffers, see [`super::node`]),
//! and each pass is one dispatch per pool buffer over all the drawn points
//! in it. Per frame the CPU uploads a node table (eye_from_node, end and LOD
//! node of every drawn range, [`NodeDraw`]), the LOD tree and a task list: every range
//! cut into workgroups of up to 1024 points, 4 a thread ([`SplatTask`]: first
//! point, table index), so each workgroup knows its node without a search; a
//! dispatch of more than 65535 tasks uses a 2-D grid of workgroups.

use super::fill;
use super::gbuffer::GBuffer;
use super::node::{NodeChunk, PoolState};
use super::shader_structs::{DispatchUniform, FrameUniform, LodNode, NodeDraw, SplatTask};
use super::wgpu_util::{compute_pipeline, dynamic_uniform_entry, storage_texture_entry, uniform_entry, view_entry};
use std::num::NonZeroU64;

pub(crate) const SHADER: &str = concat!(
    include_str!("../../shaders/frame.wgsl"),
    include_str!("../../shaders/splat_lod.wgsl"),
    include_str!("../../shaders/splat_compute.wgsl")
);
pub(crate) const RESOLVE_SHADER: &str = concat!(
    include_str!("../../shaders/frame.wgsl"),
    include_str!("../../shaders/splat_winners.wgsl"),
    include_str!("../../shaders/splat_resolve.wgsl")
);
pub(crate) const FILL_SHADER: &str = concat!(
    include_str!("../../shaders/frame.wgsl"),
    include_str!("../../shaders/splat_winners.wgsl"),
    include_str!("../../shaders/fill.wgsl"),
    include_str!("../../shaders/fill_splats.wgsl")
);

/// Threads per workgroup, `WORKGROUP` in splat_compute.wgsl.
pub(crate) const WORKGROUP: u32 = 256;

/// Points per task (workgroup): `TASK_STEPS × WORKGROUP` in splat_compute.wgsl,
/// so that the task's loads and the workgroup's start are shared by 4 points a thread.
pub(crate) const POINTS_PER_TASK: u32 = 4 * WORKGROUP;

/// The `(groups_x, groups_y)` grid that covers `groups` workgroups.
fn dispatch_grid(groups: u32, max_per_dimension: u32) -> (u32, u32) {
    let x = groups.min(max_per_dimension.max(1));
    (x, if x == 0 { 0 } else { groups.div_ceil(x) })
}

pub(crate) struct ComputeSplatPass {
    depth_pipeline: wgpu::ComputePipeline,
    color_pipeline: wgpu::ComputePipeline,
    resolve_pipeline: wgpu::RenderPipeline,
    fill_pipeline: wgpu::ComputePipeline,
    tables_layout: wgpu::BindGroupLayout,
    raster_layout: wgpu::BindGroupLayout,
    color_layout: wgpu::BindGroupLayout,
    resolve_layout: wgpu::BindGroupLayout,
    fill_layout: wgpu::BindGroupLayout,
    targets: Option<RasterTargets>,
    tables: Option<FrameTables>,
}

/// Bytes a pixel of the per-pixel buffers: depth bits, nearest colour, and
/// the blend's two packed sums.
const PIXEL_BYTES: u64 = 4 + 4 + 8;

/// The per-frame task list, node table and per-dispatch uniforms, grown as needed.
struct FrameTables {
    tasks: wgpu::Buffer,
    draws: wgpu::Buffer,
    dispatches: wgpu::Buffer,
    lods: wgpu::Buffer,
    /// A splat radius a task's point slot (`RADIUS_SLOTS_PER_TASK` a task),
    /// written by the depth pass, read by the colour pass.
    radii: wgpu::Buffer,
    /// Capacities in elements.
    task_capacity: usize,
    /// Tasks the radius cache has slots for (0: none, the colour pass walks).
    radius_capacity: usize,
    draw_capacity: usize,
    dispatch_capacity: usize,
    lod_capacity: usize,
    bind_group: wgpu::BindGroup,
}

/// What one frame dispatches: the tables' contents and, per pool buffer, its dispatch.
#[derive(Default)]
struct FramePlan {
    tasks: Vec<SplatTask>,
    draws: Vec<NodeDraw>,
    dispatches: Vec<PlannedDispatch>,
}

/// One dispatch per pass: all the drawn points of one pool buffer.
#[derive(Debug, Clone, Copy)]
struct PlannedDispatch {
    buffer: usize,
    uniform: DispatchUniform,
    /// The grid of both passes: one workgroup a task.
    grid: (u32, u32),
}

/// Cuts the ranges into workgroup tasks, grouped by pool buffer.
/// `ranges` holds (chunk, eye_from_node, index of its node in the LOD table).
fn plan(ranges: &[(NodeChunk, [f32; 3], u32)], max_groups_per_dimension: u32) -> FramePlan {
    let mut order: Vec<usize> = (0..ranges.len()).filter(|&i| ranges[i].0.points > 0).collect();
    // Stable: within a pool buffer, ranges keep the caller's (front-to-back) order.
    order.sort_by_key(|&i| ranges[i].0.buffer);
    let mut plan = FramePlan {
        tasks: Vec::with_capacity(ranges.iter().map(|r| r.0.points.div_ceil(POINTS_PER_TASK) as usize).sum()),
        draws: Vec::with_capacity(order.len()),
        dispatches: Vec::new(),
    };
    let mut at = 0;
    while at < order.len() {
        let buffer = ranges[order[at]].0.buffer;
        let task_base = plan.tasks.len();
        while at < order.len() && ranges[order[at]].0.buffer == buffer {
            let (chunk, eye_from_node, lod) = ranges[order[at]];
            let draw = plan.draws.len() as u32;
            let end = chunk.first + chunk.points;
            plan.draws.push(NodeDraw { eye_from_node, end, lod, _pad: [0; 3] });
            plan.tasks
                .extend((chunk.first..end).step_by(POINTS_PER_TASK as usize).map(|first| SplatTask { first, draw }));
            at += 1;
        }
        let task_count = u32::try_from(plan.tasks.len() - task_base).expect("fewer than 4G tasks");
        let grid = dispatch_grid(task_count, max_groups_per_dimension);
        let uniform = DispatchUniform { task_base: task_base as u32, task_count, groups_x: grid.0, cached: 0 };
        plan.dispatches.push(PlannedDispatch { buffer, uniform, grid });
    }
    plan
}

/// The per-pixel winners, for one target size.
struct RasterTargets {
    size: (u32, u32),
    depth_bits: wgpu::Buffer,
    colors: wgpu::Buffer,
    sums: wgpu::Buffer,
    raster_bind_group: wgpu::BindGroup,
    color_bind_group: wgpu::BindGroup,
    resolve_bind_group: wgpu::BindGroup,
    fill_bind_group: wgpu::BindGroup,
}

/// A storage buffer of any size.
fn storage_entry(binding: u32, visibility: wgpu::ShaderStages, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    super::wgpu_util::storage_entry(binding, visibility, read_only, None)
}

impl ComputeSplatPass {
    pub fn new(device: &wgpu::Device, points_layout: &wgpu::BindGroupLayout) -> ComputeSplatPass {
        let tables_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("splat compute frame tables"),
            entries: &[
                uniform_entry::<FrameUniform>(0, wgpu::ShaderStages::COMPUTE),
                dynamic_uniform_entry::<DispatchUniform>(1, wgpu::ShaderStages::COMPUTE),
                storage_entry(2, wgpu::ShaderStages::COMPUTE, true),
                storage_entry(3, wgpu::ShaderStages::COMPUTE, true),
                storage_entry(4, wgpu::ShaderStages::COMPUTE, true),
                storage_entry(5, wgpu::ShaderStages::COMPUTE, false),
            ],
        });
        let raster_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("splat compute depth"),
            entries: &[storage_entry(0, wgpu::ShaderStages::COMPUTE, false)],
        });
        // The colour pass only reads the depth winners: a plain load, not an atomic one.
        let color_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("splat compute colours"),
            entries: &[
                storage_entry(1, wgpu::ShaderStages::COMPUTE, false),
                storage_entry(2, wgpu::ShaderStages::COMPUTE, true),
                storage_entry(3, wgpu::ShaderStages::COMPUTE, false),
            ],
        });
        // splat_winners.wgsl's bindings, which the resolve and the fill read.
        let winners = |stage| {
            vec![
                uniform_entry::<FrameUniform>(0, stage),
                storage_entry(1, stage, true),
                storage_entry(2, stage, true),
                storage_entry(3, stage, true),
            ]
        };
        let resolve_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("splat resolve"),
            entries: &winners(wgpu::ShaderStages::FRAGMENT),
        });
        // The fill also writes the G-buffer's colour and depth bits.
        let outputs = [
            storage_texture_entry(4, GBuffer::COLOR_FORMAT),
            storage_texture_entry(5, GBuffer::LINEAR_DEPTH_BITS_FORMAT),
        ];
        let fill_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("splat fill"),
            entries: &[winners(wgpu::ShaderStages::COMPUTE), outputs.to_vec()].concat(),
        });
        let fill_pipeline = compute_pipeline(device, "fill_splats.wgsl", FILL_SHADER, "main", &[&fill_layout]);

        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("splat_compute.wgsl"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let layout = |winners: &wgpu::BindGroupLayout| {
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("splat compute"),
                bind_group_layouts: &[Some(&tables_layout), Some(points_layout), Some(winners)],
                immediate_size: 0,
            })
        };
        let compute = |label: &str, entry: &str, layout: &wgpu::PipelineLayout| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(label),
                layout: Some(layout),
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let depth_pipeline = compute("splat compute depth", "depth_main", &layout(&raster_layout));
        let color_pipeline = compute("splat compute colour", "color_main", &layout(&color_layout));

        let resolve_module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("splat_resolve.wgsl"),
            source: wgpu::ShaderSource::Wgsl(RESOLVE_SHADER.into()),
        });
        let resolve_pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("splat resolve"),
            bind_group_layouts: &[Some(&resolve_layout)],
            immediate_size: 0,
        });
        let resolve_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("splat resolve"),
            layout: Some(&resolve_pipeline_layout),
            vertex: wgpu::VertexState {
                module: &resolve_module,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: Some(wgpu::DepthStencilState {
                format: GBuffer::DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Always),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &resolve_module,
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &GBuffer::color_targets(),
            }),
            multiview_mask: None,
            cache: None,
        });
        ComputeSplatPass {
            depth_pipeline,
            color_pipeline,
            resolve_pipeline,
            fill_pipeline,
            tables_layout,
            raster_layout,
            color_layout,
            resolve_layout,
            fill_layout,
            targets: None,
            tables: None,
        }
    }

    /// Drops the per-pixel buffers (a new size allocates them on the next draw).
    pub fn resize(&mut self) {
        self.targets = None;
    }

    /// Makes sure the per-pixel buffers exist for the G-buffer's size (and
    /// the fill's bind group for its targets).
    fn ensure_targets(&mut self, device: &wgpu::Device, frame_buffer: &wgpu::Buffer, gbuffer: &GBuffer) {
        let (width, height) = (gbuffer.width, gbuffer.height);
        if self.targets.as_ref().is_some_and(|t| t.size == (width, height)) {
            return;
        }
        let pixels = u64::from(width) * u64::from(height);
        // The blend's sums are the largest binding: 8 bytes a pixel.
        let bytes = pixels * 8;
        let limit = device.limits().max_storage_buffer_binding_size;
        assert!(
            bytes <= limit,
            "the compute splat path needs {bytes} bytes of storage binding for {width}×{height} and this \
             device binds at most {limit}: use a smaller target or the quad path"
        );
        let buffer = |label, size| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let depth_bits = buffer("splat compute depth bits", pixels * 4);
        let colors = buffer("splat compute colours", pixels * 4);
        let sums = buffer("splat compute colour sums", pixels * 8);
        let raster_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("splat compute depth"),
            layout: &self.raster_layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: depth_bits.as_entire_binding() }],
        });
        let color_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("splat compute colours"),
            layout: &self.color_layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 1, resource: colors.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: depth_bits.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 3, resource: sums.as_entire_binding() },
            ],
        });
        let winners = [
            wgpu::BindGroupEntry { binding: 0, resource: frame_buffer.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 1, resource: depth_bits.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 2, resource: colors.as_entire_binding() },
            wgpu::BindGroupEntry { binding: 3, resource: sums.as_entire_binding() },
        ];
        let resolve_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("splat resolve"),
            layout: &self.resolve_layout,
            entries: &winners,
        });
        let outputs = [view_entry(4, &gbuffer.color_view), view_entry(5, &gbuffer.linear_depth_bits_view)];
        let fill_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("splat fill"),
            layout: &self.fill_layout,
            entries: &[&winners[..], &outputs[..]].concat(),
        });
        self.targets = Some(RasterTargets {
            size: (width, height),
            depth_bits,
            colors,
            sums,
            raster_bind_group,
            color_bind_group,
            resolve_bind_group,
            fill_bind_group,
        });
    }

    /// GPU bytes of the per-pixel buffers and the radius cache (0 until this path draws).
    pub fn target_bytes(&self) -> u64 {
        let pixels = self.targets.as_ref().map_or(0, |t| u64::from(t.size.0) * u64::from(t.size.1) * PIXEL_BYTES);
        pixels + self.tables.as_ref().map_or(0, |t| t.radii.size())
    }

    /// Makes sure the frame tables hold `plan`, and writes it into them.
    fn write_tables(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        frame_buffer: &wgpu::Buffer,
        plan: &FramePlan,
        lods: &[LodNode],
    ) {
        let stride = dispatch_stride(device);
        let fits = self.tables.as_ref().is_some_and(|t| {
            t.task_capacity >= plan.tasks.len()
                && t.draw_capacity >= plan.draws.len()
                && t.dispatch_capacity >= plan.dispatches.len()
                && t.lod_capacity >= lods.len()
        });
        if !fits {
            let old = self
                .tables
                .as_ref()
                .map_or((0, 0, 0, 0), |t| (t.task_capacity, t.draw_capacity, t.dispatch_capacity, t.lod_capacity));
            let capacity = |old: usize, need: usize, min: usize| old.max(need.next_power_of_two()).max(min);
            let task_capacity = capacity(old.0, plan.tasks.len(), 4096);
            let draw_capacity = capacity(old.1, plan.draws.len(), 256);
            let dispatch_capacity = capacity(old.2, plan.dispatches.len(), 4);
            let lod_capacity = capacity(old.3, lods.len(), 256);
            let buffer = |label, size: u64, usage| {
                device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size,
                    usage: usage | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                })
            };
            let storage = wgpu::BufferUsages::STORAGE;
            let tasks =
                buffer("splat compute tasks", (task_capacity * std::mem::size_of::<SplatTask>()) as u64, storage);
            let draws =
                buffer("splat compute nodes", (draw_capacity * std::mem::size_of::<NodeDraw>()) as u64, storage);
            let dispatches =
                buffer("splat compute dispatches", dispatch_capacity as u64 * stride, wgpu::BufferUsages::UNIFORM);
            let lod_table =
                buffer("splat compute LOD tree", (lod_capacity * std::mem::size_of::<LodNode>()) as u64, storage);
            // The cache only where it fits one binding; else the colour pass walks as the depth pass does.
            let slot_bytes = u64::from(POINTS_PER_TASK) * 4;
            let fits = task_capacity as u64 * slot_bytes <= device.limits().max_storage_buffer_binding_size;
            let radius_capacity = if fits { task_capacity } else { 0 };
            let radii = buffer("splat compute radius cache", (radius_capacity as u64 * slot_bytes).max(4), storage);
            let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("splat compute frame tables"),
                layout: &self.tables_layout,
                entries: &[
                    wgpu::BindGroupEntry { binding: 0, resource: frame_buffer.as_entire_binding() },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                            buffer: &dispatches,
                            offset: 0,
                            size: NonZeroU64::new(std::mem::size_of::<DispatchUniform>() as u64),
                        }),
                    },
                    wgpu::BindGroupEntry { binding: 2, resource: tasks.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 3, resource: draws.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 4, resource: lod_table.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 5, resource: radii.as_entire_binding() },
                ],
            });
            self.tables = Some(FrameTables {
                tasks,
                draws,
                dispatches,
                lods: lod_table,
                radii,
                task_capacity,
                radius_capacity,
                draw_capacity,
                dispatch_capacity,
                lod_capacity,
                bind_group,
            });
        }
        let tables = self.tables.as_ref().expect("just made");
        if !plan.tasks.is_empty() {
            queue.write_buffer(&tables.tasks, 0, bytemuck::cast_slice(&plan.tasks));
            queue.write_buffer(&tables.draws, 0, bytemuck::cast_slice(&plan.draws));
            queue.write_buffer(&tables.lods, 0, bytemuck::cast_slice(lods));
            let cached = u32::from(tables.radius_capacity >= plan.tasks.len());
            let mut bytes = vec![0u8; plan.dispatches.len() * stride as usize];
            for (i, d) in plan.dispatches.iter().enumerate() {
                let at = i * stride as usize;
                let uniform = DispatchUniform { cached, ..d.uniform };
                bytes[at..at + std::mem::size_of::<DispatchUniform>()].copy_from_slice(bytemuck::bytes_of(&uniform));
            }
            queue.write_buffer(&tables.dispatches, 0, &bytes);
        }
    }

    /// Clears the winners and rasterizes the ranges: one depth dispatch per
    /// pool buffer, then one colour dispatch per pool buffer (into the sums
    /// with `blend`, else into the nearest colours).
    /// `ranges` holds (chunk, eye_from_node, index into `lods`); `lods` is
    /// the frame's tree of drawn nodes.
    #[allow(clippy::too_many_arguments)]
    pub fn rasterize(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        frame_buffer: &wgpu::Buffer,
        gbuffer: &GBuffer,
        blend: bool,
        pool: &PoolState,
        ranges: &[(NodeChunk, [f32; 3], u32)],
        lods: &[LodNode],
        max_groups_per_dimension: u32,
        timestamp_writes: Option<wgpu::ComputePassTimestampWrites<'_>>,
    ) {
        self.ensure_targets(device, frame_buffer, gbuffer);
        let plan = plan(ranges, max_groups_per_dimension);
        self.write_tables(device, queue, frame_buffer, &plan, lods);
        let stride = dispatch_stride(device) as u32;
        let targets = self.targets.as_ref().expect("just made");
        let tables = self.tables.as_ref().expect("just made");
        encoder.clear_buffer(&targets.depth_bits, 0, None);
        encoder.clear_buffer(if blend { &targets.sums } else { &targets.colors }, 0, None);
        let mut pass =
            encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("splat compute"), timestamp_writes });
        for depth_pass in [true, false] {
            let (pipeline, winners) = if depth_pass {
                (&self.depth_pipeline, &targets.raster_bind_group)
            } else {
                (&self.color_pipeline, &targets.color_bind_group)
            };
            pass.set_pipeline(pipeline);
            pass.set_bind_group(2, winners, &[]);
            for (i, d) in plan.dispatches.iter().enumerate() {
                let Some(Some(points)) = pool.buffers.get(d.buffer) else {
                    continue;
                };
                pass.set_bind_group(0, &tables.bind_group, &[i as u32 * stride]);
                pass.set_bind_group(1, &points.bind_group, &[]);
                pass.dispatch_workgroups(d.grid.0, d.grid.1, 1);
            }
        }
    }

    /// Writes the winners into the G-buffer (in a pass that cleared it).
    pub fn resolve(&self, pass: &mut wgpu::RenderPass<'_>) {
        let targets = self.targets.as_ref().expect("rasterize runs before resolve");
        pass.set_pipeline(&self.resolve_pipeline);
        pass.set_bind_group(0, &targets.resolve_bind_group, &[]);
        pass.draw(0..3, 0..1);
    }

    /// Fills the G-buffer's enclosed holes after the resolve, reading the
    /// winners rather than the G-buffer (fill.wgsl's rule; see
    /// [`super::fill`]): nothing to copy first.
    pub fn fill(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        timestamp_writes: Option<wgpu::ComputePassTimestampWrites<'_>>,
    ) {
        let targets = self.targets.as_ref().expect("rasterize runs before the fill");
        let mut pass =
            encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("splat fill"), timestamp_writes });
        pass.set_pipeline(&self.fill_pipeline);
        pass.set_bind_group(0, &targets.fill_bind_group, &[]);
        let (width, height) = targets.size;
        pass.dispatch_workgroups(width.div_ceil(fill::TILE), height.div_ceil(fill::TILE), 1);
    }
}

/// Bytes between the per-dispatch uniforms: the dynamic offset alignment.
fn dispatch_stride(device: &wgpu::Device) -> u64 {
    let alignment = u64::from(device.limits().min_uniform_buffer_offset_alignment.max(1));
    (std::mem::size_of::<DispatchUniform>() as u64).div_ceil(alignment) * alignment
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plan_cuts_ranges_into_workgroups_per_pool_buffer() {
        let chunk = |buffer, first, points| NodeChunk { buffer, first, points };
        let ranges = [
            (chunk(1, 0, 1300), [1.0, 0.0, 0.0], 0),
            (chunk(0, 1000, 1024), [2.0, 0.0, 0.0], 1),
            (chunk(1, 500, 0), [3.0, 0.0, 0.0], 2),
            (chunk(1, 1400, 10), [4.0, 0.0, 0.0], 3),
        ];
        let plan = plan(&ranges, 65535);
        assert_eq!(plan.draws.len(), 3);
        assert_eq!(plan.dispatches.len(), 2);
        let d0 = plan.dispatches[0];
        assert_eq!((d0.buffer, d0.uniform.task_base, d0.uniform.task_count, d0.grid), (0, 0, 1, (1, 1)));
        let d1 = plan.dispatches[1];
        assert_eq!((d1.buffer, d1.uniform.task_base, d1.uniform.task_count, d1.grid), (1, 1, 3, (3, 1)));
        let firsts: Vec<u32> = plan.tasks.iter().map(|t| t.first).collect();
        assert_eq!(firsts, vec![1000, 0, 1024, 1400]);
        let ends: Vec<u32> = plan.tasks.iter().map(|t| plan.draws[t.draw as usize].end).collect();
        assert_eq!(ends, vec![2024, 1300, 1300, 1410]);
        let draw = plan.draws[plan.tasks[3].draw as usize];
        assert_eq!((draw.eye_from_node, draw.lod), ([4.0, 0.0, 0.0], 3));
        assert_eq!(plan.draws[plan.tasks[0].draw as usize].lod, 1);
    }

    #[test]
    fn dispatch_grid_covers_every_workgroup_within_the_dimension_limit() {
        assert_eq!(dispatch_grid(0, 65535), (0, 0));
        assert_eq!(dispatch_grid(1, 65535), (1, 1));
        assert_eq!(dispatch_grid(65535, 65535), (65535, 1));
        let (x, y) = dispatch_grid(65535 + 1, 65535);
        assert_eq!((x, y), (65535, 2));
        assert!(u64::from(x) * u64::from(y) > 65535);
    }
}
