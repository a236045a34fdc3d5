//! The compute splat path: a software point rasterizer and its resolve
//! (shaders/splat_compute.wgsl, shaders/splat_resolve.wgsl).
//!
//! Why: for points of about a pixel, the hardware pipeline spends most of its
//! time on two triangles per point; one thread per point with an atomic per
//! pixel is many times faster (Schütz et al. 2021). wgpu has no portable
//! 64-bit atomics, so depth and colour cannot be packed in one word; instead
//! 1. `depth_main`: `atomicMax` of the depth's bits (reverse-Z: positive,
//!    larger is closer, and ordered like u32) into `depth_bits[w × h]`;
//! 2. `color_main`: the same projection again, and the point whose depth
//!    equals the stored winner writes its colour (`atomicMax`, so ties are
//!    deterministic) into `colors[w × h]`;
//! 3. resolve: a full-screen triangle writes colour, linear depth (near /
//!    depth) and `frag_depth` into the G-buffer, exactly the targets the quad
//!    path writes.
//!
//! The two buffers (4 bytes a pixel each) are allocated the first time this
//! path draws at a size. Nodes with more than 256 × 65535 points dispatch a
//! 2-D grid of workgroups.

use super::gbuffer::GBuffer;
use super::node::NodeChunk;

pub(crate) const SHADER: &str = include_str!("../../shaders/splat_compute.wgsl");
pub(crate) const RESOLVE_SHADER: &str = include_str!("../../shaders/splat_resolve.wgsl");

/// Threads per workgroup, `WORKGROUP` in splat_compute.wgsl.
pub(crate) const WORKGROUP: u32 = 256;

/// The `(groups_x, groups_y)` grid that covers `points` threads.
pub(crate) fn dispatch_grid(points: u32, max_per_dimension: u32) -> (u32, u32) {
    let groups = points.div_ceil(WORKGROUP);
    let x = groups.min(max_per_dimension.max(1));
    (x, if x == 0 { 0 } else { groups.div_ceil(x) })
}

pub(crate) struct ComputeSplatPass {
    depth_pipeline: wgpu::ComputePipeline,
    color_pipeline: wgpu::ComputePipeline,
    resolve_pipeline: wgpu::RenderPipeline,
    raster_layout: wgpu::BindGroupLayout,
    resolve_layout: wgpu::BindGroupLayout,
    targets: Option<RasterTargets>,
}

/// The per-pixel winners, for one target size.
struct RasterTargets {
    size: (u32, u32),
    depth_bits: wgpu::Buffer,
    colors: wgpu::Buffer,
    raster_bind_group: wgpu::BindGroup,
    resolve_bind_group: wgpu::BindGroup,
}

fn storage_entry(binding: u32, visibility: wgpu::ShaderStages, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

impl ComputeSplatPass {
    pub fn new(
        device: &wgpu::Device,
        frame_layout: &wgpu::BindGroupLayout,
        points_layout: &wgpu::BindGroupLayout,
    ) -> ComputeSplatPass {
        let raster_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("splat compute winners"),
            entries: &[
                storage_entry(0, wgpu::ShaderStages::COMPUTE, false),
                storage_entry(1, wgpu::ShaderStages::COMPUTE, false),
            ],
        });
        let resolve_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("splat resolve"),
            entries: &[
                super::renderer::uniform_entry(0, wgpu::ShaderStages::FRAGMENT),
                storage_entry(1, wgpu::ShaderStages::FRAGMENT, true),
                storage_entry(2, wgpu::ShaderStages::FRAGMENT, true),
            ],
        });

        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("splat_compute.wgsl"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("splat compute"),
            bind_group_layouts: &[Some(frame_layout), Some(points_layout), Some(&raster_layout)],
            immediate_size: 0,
        });
        let compute = |label: &str, entry: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(label),
                layout: Some(&layout),
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let depth_pipeline = compute("splat compute depth", "depth_main");
        let color_pipeline = compute("splat compute colour", "color_main");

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
                targets: &super::renderer::gbuffer_color_targets(),
            }),
            multiview_mask: None,
            cache: None,
        });
        ComputeSplatPass {
            depth_pipeline,
            color_pipeline,
            resolve_pipeline,
            raster_layout,
            resolve_layout,
            targets: None,
        }
    }

    /// Drops the per-pixel buffers (a new size allocates them on the next draw).
    pub fn resize(&mut self) {
        self.targets = None;
    }

    /// Makes sure the per-pixel buffers exist for this size.
    fn ensure_targets(&mut self, device: &wgpu::Device, frame_buffer: &wgpu::Buffer, width: u32, height: u32) {
        if self.targets.as_ref().is_some_and(|t| t.size == (width, height)) {
            return;
        }
        let bytes = u64::from(width) * u64::from(height) * 4;
        let limit = device.limits().max_storage_buffer_binding_size;
        assert!(
            bytes <= limit,
            "the compute splat path needs {bytes} bytes of storage binding for {width}×{height} and this \
             device binds at most {limit}: use a smaller target or the quad path"
        );
        let buffer = |label| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: bytes,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let depth_bits = buffer("splat compute depth bits");
        let colors = buffer("splat compute colours");
        let raster_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("splat compute winners"),
            layout: &self.raster_layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: depth_bits.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: colors.as_entire_binding() },
            ],
        });
        let resolve_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("splat resolve"),
            layout: &self.resolve_layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: frame_buffer.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: depth_bits.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: colors.as_entire_binding() },
            ],
        });
        self.targets =
            Some(RasterTargets { size: (width, height), depth_bits, colors, raster_bind_group, resolve_bind_group });
    }

    /// Clears the winners and rasterizes every chunk: all depth dispatches, then all colour dispatches.
    /// `draws` holds (dynamic uniform offset, chunk, groups_x, groups_y).
    #[allow(clippy::too_many_arguments)]
    pub fn rasterize(
        &mut self,
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        frame_buffer: &wgpu::Buffer,
        size: (u32, u32),
        frame_bind_group: &wgpu::BindGroup,
        draws: &[(u32, &NodeChunk, (u32, u32))],
        timestamp_writes: Option<wgpu::ComputePassTimestampWrites<'_>>,
    ) {
        self.ensure_targets(device, frame_buffer, size.0, size.1);
        let targets = self.targets.as_ref().expect("just made");
        encoder.clear_buffer(&targets.depth_bits, 0, None);
        encoder.clear_buffer(&targets.colors, 0, None);
        let mut pass =
            encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("splat compute"), timestamp_writes });
        pass.set_bind_group(2, &targets.raster_bind_group, &[]);
        for pipeline in [&self.depth_pipeline, &self.color_pipeline] {
            pass.set_pipeline(pipeline);
            for (offset, chunk, (x, y)) in draws {
                pass.set_bind_group(0, frame_bind_group, &[*offset]);
                pass.set_bind_group(1, &chunk.bind_group, &[]);
                pass.dispatch_workgroups(*x, *y, 1);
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
}

#[cfg(test)]
mod tests {
    use super::dispatch_grid;

    #[test]
    fn dispatch_grid_covers_every_point_within_the_dimension_limit() {
        assert_eq!(dispatch_grid(0, 65535), (0, 0));
        assert_eq!(dispatch_grid(1, 65535), (1, 1));
        assert_eq!(dispatch_grid(256 * 65535, 65535), (65535, 1));
        let (x, y) = dispatch_grid(256 * 65535 + 1, 65535);
        assert_eq!((x, y), (65535, 2));
        assert!(u64::from(x) * u64::from(y) * 256 > 256 * 65535);
    }
}
