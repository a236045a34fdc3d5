//! The long-lived GPU side of the shading stage: the term, blurred and
//! shaded targets of one size, one term pass per method ([`super::term`]),
//! the blur and compose passes, and a GPU timer ([`crate::render::timer`]).
//!
//! One frame ([`ShadingPass::run`]) is one compute pass of two or three
//! dispatches (the method's term → blur → compose), timed from its start to
//! its end with timestamp queries when the device has them.
//!
//! Adding a method is adding a term pass (see [`super::term`]). Adding a step
//! that is not a method (a hole filling of the G-buffer before the term, say)
//! is: its pipeline and layout in [`ShadingPass::new`], its target in
//! [`Targets`] if it writes one, and its dispatch in [`ShadingPass::run_views`]
//! at its place in the order, reading the views the steps before it wrote.

use super::gpu::ShadeUniform;
use super::term::{self, depth_pass_shader, Terms, TERM_FORMAT};
use super::{FrameConsts, ShadeParams};
use crate::render::timer::GpuTimer;
use crate::render::wgpu_util::{
    compute_pipeline, read_texture, scoped, storage_texture_entry, texture_2d, texture_entry, uniform_entry, view_entry,
};
use crate::render::{BlitPass, GBuffer, RenderContext, RenderError, Renderer};

pub(crate) const BLUR_SHADER: &str = depth_pass_shader!("ao_blur.wgsl");
pub(crate) const COMPOSE_SHADER: &str =
    concat!(include_str!("../../shaders/shade.wgsl"), include_str!("../../shaders/shade_compose.wgsl"));

const SHADED_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// `@workgroup_size(8, 8)` of every shading pass.
const TILE: u32 = 8;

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
            let usage = wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST;
            let (texture, view) = texture_2d(&ctx.device, label, format, (width, height), usage);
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
    use wgpu::TextureUsages as U;
    let (texture, view) =
        texture_2d(device, label, format, (width, height), U::STORAGE_BINDING | U::TEXTURE_BINDING | U::COPY_SRC);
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

/// The targets, the term passes and the blur and compose passes of the shading stage.
pub struct ShadingPass {
    term_layout: wgpu::BindGroupLayout,
    blur_layout: wgpu::BindGroupLayout,
    compose_layout: wgpu::BindGroupLayout,
    terms: Terms,
    blur: wgpu::ComputePipeline,
    compose: wgpu::ComputePipeline,
    uniform: wgpu::Buffer,
    /// Bound at the table's binding for a method that samples none.
    empty_table: wgpu::Buffer,
    targets: Targets,
    timer: Option<GpuTimer>,
    timing: bool,
    last_term_is_blurred: bool,
    /// Presents the shaded colour (the renderer's blit, pointed at our target).
    blit: BlitPass,
}

impl ShadingPass {
    pub fn new(ctx: &RenderContext, width: u32, height: u32) -> ShadingPass {
        let device = &ctx.device;
        let compute = wgpu::ShaderStages::COMPUTE;
        let unfiltered = wgpu::TextureSampleType::Float { filterable: false };
        // Blur and compose: the uniform, two inputs, one output.
        let step_layout = |label, output| {
            device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some(label),
                entries: &[
                    uniform_entry::<ShadeUniform>(0, compute),
                    texture_entry(1, compute, unfiltered),
                    texture_entry(2, compute, unfiltered),
                    storage_texture_entry(3, output),
                ],
            })
        };
        let blur_layout = step_layout("ao blur", TERM_FORMAT);
        let compose_layout = step_layout("shade compose", SHADED_FORMAT);
        let term_layout = term::layout(device);
        let uniform = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("shade uniform"),
            size: size_of::<ShadeUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let empty_table = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("shading sample table (none)"),
            size: 32,
            usage: wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        });
        let targets = Self::targets(device, width.max(1), height.max(1));
        let blit = BlitPass::new(device, &targets.shaded.view);
        ShadingPass {
            terms: Terms::new(device, &term_layout),
            blur: compute_pipeline(device, "ao_blur.wgsl", BLUR_SHADER, "main", &[&blur_layout]),
            compose: compute_pipeline(device, "shade_compose.wgsl", COMPOSE_SHADER, "main", &[&compose_layout]),
            term_layout,
            blur_layout,
            compose_layout,
            uniform,
            empty_table,
            targets,
            timer: GpuTimer::new(ctx, "reading back the shading timestamps", 2),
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

    /// With `true`, [`ShadingPass::run`] never waits for its timestamps and
    /// returns an earlier frame's once they arrive (`crate::render::timer`).
    pub fn set_gpu_timing_deferred(&mut self, deferred: bool) {
        if let Some(timer) = self.timer.as_mut() {
            timer.set_deferred(deferred);
        }
    }

    pub fn width(&self) -> u32 {
        self.targets.width
    }

    pub fn height(&self) -> u32 {
        self.targets.height
    }

    /// Shades the renderer's G-buffer (call after `Renderer::render`); the
    /// targets follow the G-buffer's size. Returns the GPU ms of the shading
    /// alone when timestamp queries exist and timing is on; an error when
    /// reading them back fails (a lost device).
    pub fn run(
        &mut self,
        ctx: &RenderContext,
        renderer: &Renderer,
        params: &ShadeParams,
    ) -> Result<Option<f64>, RenderError> {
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
    pub fn run_inputs(
        &mut self,
        ctx: &RenderContext,
        inputs: &ShadingInputs,
        params: &ShadeParams,
    ) -> Result<Option<f64>, RenderError> {
        let views = Views {
            width: inputs.width,
            height: inputs.height,
            color: &inputs.color_view,
            depth: &inputs.depth_view,
            normal: &inputs.normal_view,
        };
        self.run_views(ctx, views, params)
    }

    fn run_views(
        &mut self,
        ctx: &RenderContext,
        views: Views<'_>,
        params: &ShadeParams,
    ) -> Result<Option<f64>, RenderError> {
        scoped(ctx, "shading a frame", || self.shade(ctx, views, params))
    }

    fn shade(
        &mut self,
        ctx: &RenderContext,
        views: Views<'_>,
        params: &ShadeParams,
    ) -> Result<Option<f64>, RenderError> {
        let device = &ctx.device;
        let (width, height) = (views.width.max(1), views.height.max(1));
        if (width, height) != (self.targets.width, self.targets.height) {
            self.targets = Self::targets(device, width, height);
            self.blit.set_source(device, &self.targets.shaded.view);
        }
        let frame = FrameConsts::new(width, height, params.fov_y);
        // The fields every pass reads; the method's pass fills its own.
        let mut uniform = ShadeUniform {
            width,
            height,
            rings: 1,
            samples: 1,
            tan_half_fov: frame.tan_half_fov(),
            aspect: frame.aspect(),
            gain: params.gain(),
            ..bytemuck::Zeroable::zeroed()
        };
        let method = self.terms.get(params.shading);
        method.prepare(ctx, params, &frame, &mut uniform);
        ctx.queue.write_buffer(&self.uniform, 0, bytemuck::bytes_of(&uniform));

        let t = &self.targets;
        let uniform_entry = wgpu::BindGroupEntry { binding: 0, resource: self.uniform.as_entire_binding() };
        let table = method.table().unwrap_or(&self.empty_table);
        let term_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("shading term"),
            layout: &self.term_layout,
            entries: &[
                uniform_entry.clone(),
                view_entry(1, views.depth),
                view_entry(2, views.normal),
                wgpu::BindGroupEntry { binding: 4, resource: table.as_entire_binding() },
                view_entry(5, &t.term.view),
            ],
        });
        let blur = params.blur();
        let blur_group = blur.then(|| {
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("ao blur"),
                layout: &self.blur_layout,
                entries: &[
                    uniform_entry.clone(),
                    view_entry(1, views.depth),
                    view_entry(2, &t.term.view),
                    view_entry(3, &t.blurred.view),
                ],
            })
        });
        let final_term = if blur { &t.blurred.view } else { &t.term.view };
        let compose_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("shade compose"),
            layout: &self.compose_layout,
            entries: &[
                uniform_entry.clone(),
                view_entry(1, views.color),
                view_entry(2, final_term),
                view_entry(3, &t.shaded.view),
            ],
        });

        let timer = self.timer.as_ref().filter(|_| self.timing);
        let groups = (width.div_ceil(TILE), height.div_ceil(TILE));
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("shading") });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("shading"),
                timestamp_writes: timer.map(|t| t.compute_pass(Some(0), Some(1))),
            });
            let steps = [
                Some((method.pipeline(), &term_group)),
                blur_group.as_ref().map(|group| (&self.blur, group)),
                Some((&self.compose, &compose_group)),
            ];
            for (pipeline, group) in steps.into_iter().flatten() {
                pass.set_pipeline(pipeline);
                pass.set_bind_group(0, group, &[]);
                pass.dispatch_workgroups(groups.0, groups.1, 1);
            }
        }
        if let Some(timer) = timer {
            timer.resolve(&mut encoder);
        }
        ctx.queue.submit([encoder.finish()]);
        self.last_term_is_blurred = blur;
        let Some(timer) = timer else { return Ok(None) };
        Ok(timer.read_ms(ctx)?.map(|t| t.ms[0]))
    }

    /// The last run's term (after the blur when it was on), row-major, top row
    /// first: occlusion 0 … 1 for PointAO/SSAO, 1 − shade for EDL/Phong, 0 for none.
    pub fn read_ao(&self, ctx: &RenderContext) -> Result<Vec<f32>, RenderError> {
        let t = if self.last_term_is_blurred { &self.targets.blurred } else { &self.targets.term };
        let bytes = read_texture(ctx, &t.texture, 4, "reading back the shading term")?;
        Ok(bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect())
    }

    /// The last run's shaded colour (RGBA8, sRGB-encoded bytes as the G-buffer colour).
    pub fn read_shaded(&self, ctx: &RenderContext) -> Result<image::RgbaImage, RenderError> {
        let bytes = read_texture(ctx, &self.targets.shaded.texture, 4, "reading back the shaded colour")?;
        Ok(crate::render::rgba_image(self.targets.width, self.targets.height, bytes))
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
