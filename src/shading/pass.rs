//! The long-lived GPU side of the shading stage: layouts, pipelines, the term
//! and shaded targets of one size, the sample table and a GPU timer.
//!
//! One frame ([`ShadingPass::run`]) is one compute pass of two or three
//! dispatches (term → blur → compose), timed from its start to its end with
//! timestamp queries when the device has them. The sample table is rebuilt
//! and uploaded only when the method, its settings or the size change.

use super::gpu::ShadeUniform;
use super::{cpu, pattern, pointao, FrameConsts, ShadeParams, Shading};
use crate::render::{map_and_read, read_texture, BlitPass, GBuffer, RenderContext, Renderer};

/// A pass that reads the G-buffer's depth: `shaders/FILE` after the
/// shade.wgsl and shade_depth.wgsl preludes (WGSL has no includes).
macro_rules! depth_pass_shader {
    ($file:literal) => {
        concat!(
            include_str!("../../shaders/shade.wgsl"),
            include_str!("../../shaders/shade_depth.wgsl"),
            include_str!(concat!("../../shaders/", $file))
        )
    };
}

pub(crate) const POINTAO_SHADER: &str = depth_pass_shader!("shade_pointao.wgsl");
pub(crate) const SSAO_SHADER: &str = depth_pass_shader!("shade_ssao.wgsl");
pub(crate) const EDL_SHADER: &str = depth_pass_shader!("shade_edl.wgsl");
pub(crate) const PHONG_SHADER: &str = depth_pass_shader!("shade_phong.wgsl");
pub(crate) const BLUR_SHADER: &str = depth_pass_shader!("ao_blur.wgsl");
pub(crate) const COMPOSE_SHADER: &str =
    concat!(include_str!("../../shaders/shade.wgsl"), include_str!("../../shaders/shade_compose.wgsl"));

const TERM_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Float;
const SHADED_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// G-buffer-like inputs uploaded from the CPU (tests, tools): colour RGBA8,
/// linear depth R32Float, normals Rgba32Float (exact f32, so the CPU reference
/// sees the very same numbers).
pub struct ShadingInputs {
    pub width: u32,
    pub height: u32,
    _color: wgpu::Texture,
    color_view: wgpu::TextureView,
    _depth: wgpu::Texture,
    depth_view: wgpu::TextureView,
    _normal: wgpu::Texture,
    normal_view: wgpu::TextureView,
}

impl ShadingInputs {
    /// # Panics
    /// When a slice does not hold `width × height` entries.
    pub fn upload(ctx: &RenderContext, color: &image::RgbaImage, depth: &[f32], normals: &[[f32; 3]]) -> ShadingInputs {
        let (width, height) = color.dimensions();
        let n = (width * height) as usize;
        assert!(depth.len() == n && normals.len() == n, "inputs must be {width}×{height}");
        let make = |label: &str, format: wgpu::TextureFormat, bytes: &[u8], texel: u32| {
            let texture = ctx.device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            });
            ctx.queue.write_texture(
                texture.as_image_copy(),
                bytes,
                wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(width * texel),
                    rows_per_image: Some(height),
                },
                wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
            );
            let view = texture.create_view(&wgpu::TextureViewDescriptor { label: Some(label), ..Default::default() });
            (texture, view)
        };
        let normal4: Vec<[f32; 4]> = normals.iter().map(|v| [v[0], v[1], v[2], 0.0]).collect();
        let (_color, color_view) = make("shading input colour", GBuffer::COLOR_FORMAT, color.as_raw(), 4);
        let (_depth, depth_view) =
            make("shading input depth", GBuffer::LINEAR_DEPTH_FORMAT, bytemuck::cast_slice(depth), 4);
        let (_normal, normal_view) =
            make("shading input normal", wgpu::TextureFormat::Rgba32Float, bytemuck::cast_slice(&normal4), 16);
        ShadingInputs { width, height, _color, color_view, _depth, depth_view, _normal, normal_view }
    }
}

/// The inputs of one run: three views of `width × height`.
#[derive(Clone, Copy)]
struct Views<'a> {
    width: u32,
    height: u32,
    color: &'a wgpu::TextureView,
    depth: &'a wgpu::TextureView,
    normal: &'a wgpu::TextureView,
}

struct Target {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
}

fn target(device: &wgpu::Device, label: &str, format: wgpu::TextureFormat, width: u32, height: u32) -> Target {
    let texture = device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage: wgpu::TextureUsages::STORAGE_BINDING
            | wgpu::TextureUsages::TEXTURE_BINDING
            | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    let view = texture.create_view(&wgpu::TextureViewDescriptor { label: Some(label), ..Default::default() });
    Target { texture, view }
}

struct Targets {
    width: u32,
    height: u32,
    /// The method's term.
    term: Target,
    /// The blurred term.
    blurred: Target,
    shaded: Target,
}

/// What the current table was made for (method, its settings, size).
#[derive(PartialEq)]
struct TableKey(Shading, String, u32, u32);

/// Pipelines, targets and the sample table of the shading stage.
pub struct ShadingPass {
    method_layout: wgpu::BindGroupLayout,
    blur_layout: wgpu::BindGroupLayout,
    compose_layout: wgpu::BindGroupLayout,
    pointao: wgpu::ComputePipeline,
    ssao: wgpu::ComputePipeline,
    edl: wgpu::ComputePipeline,
    phong: wgpu::ComputePipeline,
    blur: wgpu::ComputePipeline,
    compose: wgpu::ComputePipeline,
    uniform: wgpu::Buffer,
    table: wgpu::Buffer,
    table_key: Option<TableKey>,
    targets: Targets,
    timer: Option<(wgpu::QuerySet, wgpu::Buffer, wgpu::Buffer, f64)>,
    timing: bool,
    last_term_is_blurred: bool,
    /// Presents the shaded colour (the renderer's blit, pointed at our target).
    blit: BlitPass,
}

fn texture_entry(binding: u32, filterable: bool, stages: wgpu::ShaderStages) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: stages,
        ty: wgpu::BindingType::Texture {
            sample_type: wgpu::TextureSampleType::Float { filterable },
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: false,
        },
        count: None,
    }
}

fn storage_texture_entry(binding: u32, format: wgpu::TextureFormat) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::StorageTexture {
            access: wgpu::StorageTextureAccess::WriteOnly,
            format,
            view_dimension: wgpu::TextureViewDimension::D2,
        },
        count: None,
    }
}

fn uniform_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: wgpu::BufferSize::new(std::mem::size_of::<ShadeUniform>() as u64),
        },
        count: None,
    }
}

fn table_buffer(device: &wgpu::Device, bytes: u64) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("shading sample table"),
        size: bytes.max(32).next_power_of_two(),
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

impl ShadingPass {
    pub fn new(ctx: &RenderContext, width: u32, height: u32) -> ShadingPass {
        let device = &ctx.device;
        let compute = wgpu::ShaderStages::COMPUTE;
        let method_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("shading method"),
            entries: &[
                uniform_entry(0),
                texture_entry(1, false, compute),
                texture_entry(2, false, compute),
                wgpu::BindGroupLayoutEntry {
                    binding: 4,
                    visibility: compute,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Storage { read_only: true },
                        has_dynamic_offset: false,
                        min_binding_size: wgpu::BufferSize::new(32),
                    },
                    count: None,
                },
                storage_texture_entry(5, TERM_FORMAT),
            ],
        });
        let blur_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("ao blur"),
            entries: &[
                uniform_entry(0),
                texture_entry(1, false, compute),
                texture_entry(2, false, compute),
                storage_texture_entry(3, TERM_FORMAT),
            ],
        });
        let compose_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("shade compose"),
            entries: &[
                uniform_entry(0),
                texture_entry(1, false, compute),
                texture_entry(2, false, compute),
                storage_texture_entry(3, SHADED_FORMAT),
            ],
        });
        let pipeline = |label: &str, source: &str, layout: &wgpu::BindGroupLayout| {
            let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(label),
                source: wgpu::ShaderSource::Wgsl(source.into()),
            });
            let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(label),
                bind_group_layouts: &[Some(layout)],
                immediate_size: 0,
            });
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(label),
                layout: Some(&pipeline_layout),
                module: &module,
                entry_point: Some("main"),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let uniform = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("shade uniform"),
            size: std::mem::size_of::<ShadeUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let timer = ctx.device.features().contains(wgpu::Features::TIMESTAMP_QUERY).then(|| {
            let set = device.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("shading timestamps"),
                ty: wgpu::QueryType::Timestamp,
                count: 2,
            });
            let buffer = |label, usage| {
                device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size: 16,
                    usage,
                    mapped_at_creation: false,
                })
            };
            let resolve =
                buffer("shading timestamps resolve", wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC);
            let readback =
                buffer("shading timestamps readback", wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ);
            (set, resolve, readback, f64::from(ctx.queue.get_timestamp_period()))
        });
        let targets = Self::targets(device, width.max(1), height.max(1));
        let blit = BlitPass::new(device, &targets.shaded.view);
        ShadingPass {
            pointao: pipeline("shade_pointao.wgsl", POINTAO_SHADER, &method_layout),
            ssao: pipeline("shade_ssao.wgsl", SSAO_SHADER, &method_layout),
            edl: pipeline("shade_edl.wgsl", EDL_SHADER, &method_layout),
            phong: pipeline("shade_phong.wgsl", PHONG_SHADER, &method_layout),
            blur: pipeline("ao_blur.wgsl", BLUR_SHADER, &blur_layout),
            compose: pipeline("shade_compose.wgsl", COMPOSE_SHADER, &compose_layout),
            method_layout,
            blur_layout,
            compose_layout,
            uniform,
            table: table_buffer(device, 32),
            table_key: None,
            targets,
            timer,
            timing: true,
            last_term_is_blurred: false,
            blit,
        }
    }

    fn targets(device: &wgpu::Device, width: u32, height: u32) -> Targets {
        Targets {
            width,
            height,
            term: target(device, "shading term", TERM_FORMAT, width, height),
            blurred: target(device, "shading term blurred", TERM_FORMAT, width, height),
            shaded: target(device, "shaded colour", SHADED_FORMAT, width, height),
        }
    }

    /// Whether [`ShadingPass::run`] measures GPU time (when the device can; on by default).
    pub fn set_gpu_timing(&mut self, on: bool) {
        self.timing = on;
    }

    pub fn width(&self) -> u32 {
        self.targets.width
    }

    pub fn height(&self) -> u32 {
        self.targets.height
    }

    /// Shades the renderer's G-buffer (call after `Renderer::render`); the
    /// targets follow the G-buffer's size. Returns the GPU ms of the shading
    /// alone when timestamp queries exist and timing is on.
    pub fn run(&mut self, ctx: &RenderContext, renderer: &Renderer, params: &ShadeParams) -> Option<f64> {
        let g = renderer.gbuffer();
        let views = Views {
            width: g.width,
            height: g.height,
            color: &g.color_view,
            depth: &g.linear_depth_view,
            normal: &g.normal_view,
        };
        self.run_views(ctx, views, params)
    }

    /// Shades inputs uploaded from the CPU (tests, tools).
    pub fn run_inputs(&mut self, ctx: &RenderContext, inputs: &ShadingInputs, params: &ShadeParams) -> Option<f64> {
        let views = Views {
            width: inputs.width,
            height: inputs.height,
            color: &inputs.color_view,
            depth: &inputs.depth_view,
            normal: &inputs.normal_view,
        };
        self.run_views(ctx, views, params)
    }

    fn run_views(&mut self, ctx: &RenderContext, views: Views<'_>, params: &ShadeParams) -> Option<f64> {
        let device = &ctx.device;
        let (width, height) = (views.width.max(1), views.height.max(1));
        if (width, height) != (self.targets.width, self.targets.height) {
            self.targets = Self::targets(device, width, height);
            self.blit.set_source(device, &self.targets.shaded.view);
        }
        let frame = FrameConsts::new(width, height, params.fov_y);
        let mut uniform = ShadeUniform {
            width,
            height,
            rings: 1,
            samples: 1,
            tan_half_fov: frame.tan_half_fov(),
            aspect: frame.aspect(),
            delta0: pointao::clamp_delta0(params.ao.delta0),
            k: cpu::ssao_k(&params.ssao, &frame),
            bias: if params.ssao.bias.is_finite() { params.ssao.bias } else { 0.0 },
            strength: if params.edl.strength.is_finite() { params.edl.strength.max(0.0) } else { 0.0 },
            ambient: params.phong.ambient,
            diffuse: params.phong.diffuse,
            gain: params.gain(),
            plane: u32::from(params.ao.plane_reference),
            _pad: [0; 2],
        };
        let (pipeline, key) = match params.shading {
            Shading::PointAo => {
                (uniform.rings, uniform.samples) = cpu::ao_counts(&params.ao);
                (&self.pointao, format!("{:?}", params.ao))
            }
            Shading::Ssao => {
                uniform.samples = cpu::ssao_samples(&params.ssao);
                (&self.ssao, format!("{:?}", params.ssao))
            }
            Shading::Edl => {
                uniform.samples = 8;
                (&self.edl, format!("{:?}", params.edl))
            }
            Shading::Phong => (&self.phong, String::new()),
            Shading::None => {
                // Phong with ambient 1 and no diffuse writes a term of 0 everywhere.
                (uniform.ambient, uniform.diffuse) = (1.0, 0.0);
                (&self.phong, String::new())
            }
        };
        let pipeline = pipeline.clone();
        let key = TableKey(params.shading, key, width, height);
        if self.table_key.as_ref() != Some(&key) {
            let table = match params.shading {
                Shading::PointAo => Some(cpu::pointao_table(&params.ao, &frame)),
                Shading::Ssao => Some(cpu::ssao_table(&params.ssao, &frame)),
                Shading::Edl => Some(cpu::edl_table(&params.edl)),
                Shading::Phong | Shading::None => None,
            };
            if let Some(table) = table {
                let data = pattern::to_gpu(&table);
                let bytes: &[u8] = bytemuck::cast_slice(&data);
                if bytes.len() as u64 > self.table.size() {
                    self.table = table_buffer(device, bytes.len() as u64);
                }
                ctx.queue.write_buffer(&self.table, 0, bytes);
                self.table_key = Some(key);
            }
        }
        ctx.queue.write_buffer(&self.uniform, 0, bytemuck::bytes_of(&uniform));

        let t = &self.targets;
        let entry =
            |binding, view| wgpu::BindGroupEntry { binding, resource: wgpu::BindingResource::TextureView(view) };
        let method_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("shading method"),
            layout: &self.method_layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: self.uniform.as_entire_binding() },
                entry(1, views.depth),
                entry(2, views.normal),
                wgpu::BindGroupEntry { binding: 4, resource: self.table.as_entire_binding() },
                entry(5, &t.term.view),
            ],
        });
        let blur = params.blur();
        let blur_group = blur.then(|| {
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("ao blur"),
                layout: &self.blur_layout,
                entries: &[
                    wgpu::BindGroupEntry { binding: 0, resource: self.uniform.as_entire_binding() },
                    entry(1, views.depth),
                    entry(2, &t.term.view),
                    entry(3, &t.blurred.view),
                ],
            })
        });
        let final_term = if blur { &t.blurred.view } else { &t.term.view };
        let compose_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("shade compose"),
            layout: &self.compose_layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: self.uniform.as_entire_binding() },
                entry(1, views.color),
                entry(2, final_term),
                entry(3, &t.shaded.view),
            ],
        });

        let timer = self.timer.as_ref().filter(|_| self.timing);
        let groups = (width.div_ceil(8), height.div_ceil(8));
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("shading") });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("shading"),
                timestamp_writes: timer.map(|(set, ..)| wgpu::ComputePassTimestampWrites {
                    query_set: set,
                    beginning_of_pass_write_index: Some(0),
                    end_of_pass_write_index: Some(1),
                }),
            });
            pass.set_pipeline(&pipeline);
            pass.set_bind_group(0, &method_group, &[]);
            pass.dispatch_workgroups(groups.0, groups.1, 1);
            if let Some(group) = &blur_group {
                pass.set_pipeline(&self.blur);
                pass.set_bind_group(0, group, &[]);
                pass.dispatch_workgroups(groups.0, groups.1, 1);
            }
            pass.set_pipeline(&self.compose);
            pass.set_bind_group(0, &compose_group, &[]);
            pass.dispatch_workgroups(groups.0, groups.1, 1);
        }
        if let Some((set, resolve, readback, _)) = timer {
            encoder.resolve_query_set(set, 0..2, resolve, 0);
            encoder.copy_buffer_to_buffer(resolve, 0, readback, 0, 16);
        }
        ctx.queue.submit([encoder.finish()]);
        self.last_term_is_blurred = blur;
        let (_, _, readback, period_ns) = timer?;
        let bytes = map_and_read(ctx, readback);
        let tick = |i: usize| u64::from_le_bytes(bytes[i * 8..i * 8 + 8].try_into().expect("8 bytes"));
        let (start, end) = (tick(0), tick(1));
        (end >= start).then(|| (end - start) as f64 * period_ns / 1e6)
    }

    /// The last run's term (after the blur when it was on), row-major, top row
    /// first: occlusion 0 … 1 for PointAO/SSAO, 1 − shade for EDL/Phong, 0 for none.
    pub fn read_ao(&self, ctx: &RenderContext) -> Vec<f32> {
        let t = if self.last_term_is_blurred { &self.targets.blurred } else { &self.targets.term };
        let bytes = read_texture(ctx, &t.texture, 4);
        bytemuck::cast_slice::<u8, f32>(&bytes).to_vec()
    }

    /// The last run's shaded colour (RGBA8, sRGB-encoded bytes as the G-buffer colour).
    pub fn read_shaded(&self, ctx: &RenderContext) -> image::RgbaImage {
        let bytes = read_texture(ctx, &self.targets.shaded.texture, 4);
        image::RgbaImage::from_raw(self.targets.width, self.targets.height, bytes).expect("4 bytes a pixel")
    }

    /// The shaded colour target (Rgba8Unorm, `TEXTURE_BINDING`), for a viewer
    /// that composes it itself.
    pub fn shaded_view(&self) -> &wgpu::TextureView {
        &self.targets.shaded.view
    }

    /// Copies the shaded colour to a surface texture (scaled if the sizes
    /// differ), as `Renderer::blit_to` does for the unshaded colour.
    pub fn blit_to(&self, ctx: &RenderContext, target: &wgpu::TextureView, format: wgpu::TextureFormat) {
        self.blit.blit(ctx, target, format);
    }
}
