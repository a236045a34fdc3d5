//! Normal reconstruction from the linear depth, which this pass also
//! publishes (shaders/normals.wgsl).
//!
//! Points carry no normals (LiDAR rarely has them, and a splat's orientation
//! is unknown), so the lighting passes get view-space normals rebuilt in
//! screen space: each pixel's neighbours are unprojected, and per axis the
//! one with the smaller depth step gives the tangent, so normals do not
//! smear across silhouettes. It runs after either splat path.
//!
//! The splat passes write the view distance's bits to an R32Uint target,
//! because GL (llvmpipe included) cannot render to R32Float, and this pass
//! reads them (a `texture_2d<u32>`: a depth texture could not be read in
//! compute on GL) and writes both the R32Float linear depth and the
//! Rgba16Float normal as storage textures, which every backend supports.

use super::gbuffer::GBuffer;

pub(crate) const SHADER: &str =
    concat!(include_str!("../../shaders/frame.wgsl"), include_str!("../../shaders/normals.wgsl"));

/// `@workgroup_size(8, 8)` in normals.wgsl.
const TILE: u32 = 8;

pub(crate) struct NormalPass {
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
    bind_group: wgpu::BindGroup,
    size: (u32, u32),
}

impl NormalPass {
    pub fn new(device: &wgpu::Device, frame_buffer: &wgpu::Buffer, gbuffer: &GBuffer) -> NormalPass {
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("normals"),
            entries: &[
                super::renderer::uniform_entry(0, wgpu::ShaderStages::COMPUTE),
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Uint,
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::StorageTexture {
                        access: wgpu::StorageTextureAccess::WriteOnly,
                        format: GBuffer::NORMAL_FORMAT,
                        view_dimension: wgpu::TextureViewDimension::D2,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 3,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::StorageTexture {
                        access: wgpu::StorageTextureAccess::WriteOnly,
                        format: GBuffer::LINEAR_DEPTH_FORMAT,
                        view_dimension: wgpu::TextureViewDimension::D2,
                    },
                    count: None,
                },
            ],
        });
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("normals.wgsl"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("normals"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("normals"),
            layout: Some(&pipeline_layout),
            module: &module,
            entry_point: Some("main"),
            compilation_options: Default::default(),
            cache: None,
        });
        let bind_group = Self::bind_group(device, &layout, frame_buffer, gbuffer);
        NormalPass { pipeline, layout, bind_group, size: (gbuffer.width, gbuffer.height) }
    }

    fn bind_group(
        device: &wgpu::Device,
        layout: &wgpu::BindGroupLayout,
        frame_buffer: &wgpu::Buffer,
        gbuffer: &GBuffer,
    ) -> wgpu::BindGroup {
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("normals"),
            layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: frame_buffer.as_entire_binding() },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&gbuffer.linear_depth_bits_view),
                },
                wgpu::BindGroupEntry { binding: 2, resource: wgpu::BindingResource::TextureView(&gbuffer.normal_view) },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: wgpu::BindingResource::TextureView(&gbuffer.linear_depth_view),
                },
            ],
        })
    }

    pub fn resize(&mut self, device: &wgpu::Device, frame_buffer: &wgpu::Buffer, gbuffer: &GBuffer) {
        self.bind_group = Self::bind_group(device, &self.layout, frame_buffer, gbuffer);
        self.size = (gbuffer.width, gbuffer.height);
    }

    pub fn encode(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        timestamp_writes: Option<wgpu::ComputePassTimestampWrites<'_>>,
    ) {
        let mut pass =
            encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("normals"), timestamp_writes });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &self.bind_group, &[]);
        pass.dispatch_workgroups(self.size.0.div_ceil(TILE), self.size.1.div_ceil(TILE), 1);
    }
}
