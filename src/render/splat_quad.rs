//! The quad splat path: instanced screen-aligned splats, one triangle each (shaders/splat_quad.wgsl).
//!
//! Why instanced quads and not point primitives: wgpu's point list has a
//! fixed size of one pixel, and Potree's adaptive size needs splats of many
//! pixels. The node's range of its pool buffer is bound as a per-instance
//! vertex buffer (one draw per node range), and each
//! instance draws one triangle around the splat, whose fragment shader keeps
//! the pixels the compute path covers (the quad of two triangles it replaced
//! cost a CPU rasterizer a third more vertices and twice the set-ups). The depth is the centre's, constant
//! over the splat, and tested reverse-Z against Depth32Float with
//! `GreaterEqual`, not `Greater`: wgpu's GL backend maps depth [0, 1] to
//! [-1, 1] in the vertex shader, which rounds depths under ~6e-8 (points
//! beyond near / 6e-8, 800 km at a 5 cm near plane) to exactly the clear
//! value 0; `GreaterEqual` still draws them. Equal depths: the last drawn wins.

use super::gbuffer::GBuffer;
use super::node::NodeChunk;

pub(crate) const SHADER: &str = concat!(
    include_str!("../../shaders/frame.wgsl"),
    include_str!("../../shaders/splat_lod.wgsl"),
    include_str!("../../shaders/splat_quad.wgsl")
);

const INSTANCE_ATTRIBUTES: [wgpu::VertexAttribute; 2] = wgpu::vertex_attr_array![0 => Float32x3, 1 => Uint32];
/// The tag words (src/render/filter.rs), a second instance buffer beside the points.
const TAG_ATTRIBUTES: [wgpu::VertexAttribute; 1] = wgpu::vertex_attr_array![2 => Uint32];

pub(crate) struct QuadSplatPass {
    pipeline: wgpu::RenderPipeline,
    /// The same with the frame's filter: `vs_filtered` also fetches each point's tag word.
    filtered: wgpu::RenderPipeline,
}

impl QuadSplatPass {
    pub fn new(device: &wgpu::Device, frame_layout: &wgpu::BindGroupLayout) -> QuadSplatPass {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("splat_quad.wgsl"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("splat quad"),
            bind_group_layouts: &[Some(frame_layout)],
            immediate_size: 0,
        });
        let points = wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<super::PointVertex>() as u64,
            step_mode: wgpu::VertexStepMode::Instance,
            attributes: &INSTANCE_ATTRIBUTES,
        };
        let tags = wgpu::VertexBufferLayout {
            array_stride: 4,
            step_mode: wgpu::VertexStepMode::Instance,
            attributes: &TAG_ATTRIBUTES,
        };
        let make = |entry: &str, buffers: &[Option<wgpu::VertexBufferLayout>]| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("splat quad"),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some(entry),
                    compilation_options: Default::default(),
                    buffers,
                },
                primitive: wgpu::PrimitiveState {
                    topology: wgpu::PrimitiveTopology::TriangleList,
                    cull_mode: None,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: GBuffer::DEPTH_FORMAT,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(wgpu::CompareFunction::GreaterEqual),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some("fs_main"),
                    compilation_options: Default::default(),
                    targets: &GBuffer::color_targets(),
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let pipeline = make("vs_main", &[Some(points.clone())]);
        let filtered = make("vs_filtered", &[Some(points), Some(tags)]);
        QuadSplatPass { pipeline, filtered }
    }

    /// Draws each chunk (a range of a pool buffer and of its tags) with its
    /// draw uniform (`offset` into the dynamic uniform); `filtered`: through
    /// the pipeline that applies the frame's filter.
    pub fn draw(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        frame_bind_group: &wgpu::BindGroup,
        draws: &[(u32, &wgpu::Buffer, &wgpu::Buffer, NodeChunk)],
        filtered: bool,
    ) {
        const POINT_BYTES: u64 = std::mem::size_of::<super::PointVertex>() as u64;
        pass.set_pipeline(if filtered { &self.filtered } else { &self.pipeline });
        for (offset, buffer, tags, chunk) in draws {
            let (first, n) = (u64::from(chunk.first), u64::from(chunk.points));
            pass.set_bind_group(0, frame_bind_group, &[*offset]);
            pass.set_vertex_buffer(0, buffer.slice(first * POINT_BYTES..(first + n) * POINT_BYTES));
            if filtered {
                pass.set_vertex_buffer(1, tags.slice(first * 4..(first + n) * 4));
            }
            pass.draw(0..3, 0..chunk.points);
        }
    }
}
