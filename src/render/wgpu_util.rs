//! The wgpu descriptor helpers every pass uses (renderer and shading alike),
//! and reading GPU results back to the CPU.
//!
//! They sit here, below both `render` and `shading`, so that no pass
//! imports from the renderer that owns it: a pass builds its layouts and
//! pipelines from these, and the renderer only sequences passes.
//!
//! Readbacks wait for the GPU; when it is lost (a driver reset, a removed
//! device) or a mapping fails they return [`RenderError::Gpu`] naming what
//! was being read, never panic. [`scoped`] is how: the work runs inside a
//! wgpu error scope, so what wgpu reports about objects of a lost device
//! comes back as an error instead of reaching its default handler, which panics.

use super::{GpuFailure, RenderContext, RenderError};
use std::num::NonZeroU64;

/// A uniform buffer binding of one `T`, no dynamic offset.
pub(crate) fn uniform_entry<T>(binding: u32, visibility: wgpu::ShaderStages) -> wgpu::BindGroupLayoutEntry {
    buffer_entry(binding, visibility, wgpu::BufferBindingType::Uniform, false, NonZeroU64::new(size_of::<T>() as u64))
}

/// A uniform buffer binding of one `T` at a dynamic offset (one slot per draw or dispatch).
pub(crate) fn dynamic_uniform_entry<T>(binding: u32, visibility: wgpu::ShaderStages) -> wgpu::BindGroupLayoutEntry {
    buffer_entry(binding, visibility, wgpu::BufferBindingType::Uniform, true, NonZeroU64::new(size_of::<T>() as u64))
}

/// A storage buffer binding of at least `min_size` bytes (`None`: any size).
pub(crate) fn storage_entry(
    binding: u32,
    visibility: wgpu::ShaderStages,
    read_only: bool,
    min_size: Option<NonZeroU64>,
) -> wgpu::BindGroupLayoutEntry {
    buffer_entry(binding, visibility, wgpu::BufferBindingType::Storage { read_only }, false, min_size)
}

fn buffer_entry(
    binding: u32,
    visibility: wgpu::ShaderStages,
    ty: wgpu::BufferBindingType,
    has_dynamic_offset: bool,
    min_binding_size: Option<NonZeroU64>,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Buffer { ty, has_dynamic_offset, min_binding_size },
        count: None,
    }
}

/// A sampled 2-D texture binding (`texture_2d<f32>`, `<u32>`, …).
pub(crate) fn texture_entry(
    binding: u32,
    visibility: wgpu::ShaderStages,
    sample_type: wgpu::TextureSampleType,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Texture {
            sample_type,
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: false,
        },
        count: None,
    }
}

/// A write-only 2-D storage texture binding of `format`, for compute.
pub(crate) fn storage_texture_entry(binding: u32, format: wgpu::TextureFormat) -> wgpu::BindGroupLayoutEntry {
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

/// A bind group entry of a texture view.
pub(crate) fn view_entry(binding: u32, view: &wgpu::TextureView) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry { binding, resource: wgpu::BindingResource::TextureView(view) }
}

/// A compute pipeline of `source`'s `entry_point` over these bind group layouts.
pub(crate) fn compute_pipeline(
    device: &wgpu::Device,
    label: &str,
    source: &str,
    entry_point: &str,
    layouts: &[&wgpu::BindGroupLayout],
) -> wgpu::ComputePipeline {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    let layouts: Vec<Option<&wgpu::BindGroupLayout>> = layouts.iter().copied().map(Some).collect();
    let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(label),
        bind_group_layouts: &layouts,
        immediate_size: 0,
    });
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(label),
        layout: Some(&pipeline_layout),
        module: &module,
        entry_point: Some(entry_point),
        // No zero-fill of workgroup memory: on wgpu's GL backend naga writes
        // it (one invocation every word, then a barrier), which made the fill
        // pass 0.9 s a frame on llvmpipe against 18 ms for its dispatch
        // alone. The shaders that have workgroup memory (fill.wgsl,
        // normals.wgsl) write each word before any invocation reads it, and
        // the fill sets its counters itself.
        compilation_options: wgpu::PipelineCompilationOptions {
            zero_initialize_workgroup_memory: false,
            ..Default::default()
        },
        cache: None,
    })
}

/// A 2-D texture of one mip level and sample, and its default view.
pub(crate) fn texture_2d(
    device: &wgpu::Device,
    label: &str,
    format: wgpu::TextureFormat,
    (width, height): (u32, u32),
    usage: wgpu::TextureUsages,
) -> (wgpu::Texture, wgpu::TextureView) {
    let texture = device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage,
        view_formats: &[],
    });
    let view = texture.create_view(&wgpu::TextureViewDescriptor { label: Some(label), ..Default::default() });
    (texture, view)
}

/// Runs `work` inside a validation error scope: its own error, else the
/// first error wgpu reported meanwhile, as [`RenderError::Gpu`] for `what`.
pub(crate) fn scoped<T>(
    ctx: &RenderContext,
    what: &'static str,
    work: impl FnOnce() -> Result<T, RenderError>,
) -> Result<T, RenderError> {
    let scope = ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
    let result = work();
    // Native wgpu reports errors as they happen: the future is ready.
    match (result, pollster::block_on(scope.pop())) {
        (Ok(_), Some(e)) => Err(RenderError::Gpu { what, cause: GpuFailure::Wgpu(one_line(&e)) }),
        (result, _) => result,
    }
}

/// A wgpu error as one line: its causes ("In Buffer::map_async: Buffer with
/// 'texture readback' label is invalid"), else its own text with the line
/// breaks folded.
fn one_line(error: &wgpu::Error) -> String {
    let mut causes = Vec::new();
    let mut source = std::error::Error::source(error);
    while let Some(e) = source {
        causes.push(e.to_string());
        source = e.source();
    }
    let text = if causes.is_empty() { error.to_string() } else { causes.join(": ") };
    text.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// Copies a whole 2-D texture to the CPU, rows unpadded (`width × bytes_per_texel` each).
/// `what` names it in the error ("reading back the colour target").
pub(crate) fn read_texture(
    ctx: &RenderContext,
    texture: &wgpu::Texture,
    bytes_per_texel: u32,
    what: &'static str,
) -> Result<Vec<u8>, RenderError> {
    scoped(ctx, what, || copy_out(ctx, texture, bytes_per_texel, what))
}

fn copy_out(
    ctx: &RenderContext,
    texture: &wgpu::Texture,
    bytes_per_texel: u32,
    what: &'static str,
) -> Result<Vec<u8>, RenderError> {
    let (width, height) = (texture.width(), texture.height());
    let row = width * bytes_per_texel;
    let padded_row = row.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
    let buffer = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("texture readback"),
        size: u64::from(padded_row) * u64::from(height),
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    });
    let mut encoder =
        ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("texture readback") });
    encoder.copy_texture_to_buffer(
        texture.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(padded_row),
                rows_per_image: Some(height),
            },
        },
        wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
    );
    ctx.queue.submit([encoder.finish()]);
    let bytes = map_and_read(ctx, &buffer, what)?;
    let mut out = Vec::with_capacity((row * height) as usize);
    for y in 0..height as usize {
        let start = y * padded_row as usize;
        out.extend_from_slice(&bytes[start..start + row as usize]);
    }
    Ok(out)
}

/// Maps a `MAP_READ` buffer whose copy was submitted, waits, and copies it
/// out. Call it inside [`scoped`].
pub(crate) fn map_and_read(
    ctx: &RenderContext,
    buffer: &wgpu::Buffer,
    what: &'static str,
) -> Result<Vec<u8>, RenderError> {
    let failed = |cause| RenderError::Gpu { what, cause };
    let (sender, receiver) = std::sync::mpsc::channel();
    buffer.map_async(wgpu::MapMode::Read, .., move |result| {
        let _ = sender.send(result);
    });
    ctx.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| failed(GpuFailure::Poll(e)))?;
    receiver.recv().map_err(|_| failed(GpuFailure::NoCallback))?.map_err(|e| failed(GpuFailure::Map(e)))?;
    let bytes = buffer.get_mapped_range(..).map_err(|e| failed(GpuFailure::Range(e)))?.to_vec();
    buffer.unmap();
    Ok(bytes)
}
