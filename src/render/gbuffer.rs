//! The G-buffer both splat paths write, and reading it back to the CPU.
//!
//! | target        | format       | content                                                  |
//! |---------------|--------------|----------------------------------------------------------|
//! | colour        | Rgba8Unorm   | the point's RGBA8 (sRGB-encoded bytes); background elsewhere |
//! | linear depth  | R32Float     | view distance (−z in view space), metres; 0 = no point   |
//! | normal        | Rgba16Float  | view-space unit normal in xyz, w = 0; 0 where none        |
//! | depth         | Depth32Float | reverse-Z: near / view distance, 1 at near, 0 = cleared   |
//!
//! All but the depth target can be copied out (`COPY_SRC`); all can be bound
//! as textures by later passes (the linear depth as a non-filterable
//! `texture_2d<f32>`, which also works on GL, where a depth texture cannot be
//! read with `textureLoad` in compute).
//!
//! The splat passes do not render the linear depth directly: GL cannot
//! render to R32Float, so they write its bits to an R32Uint target
//! (`linear_depth_bits`, internal) and the normals pass, which reads the
//! depth anyway, stores it as R32Float. Every target is complete once
//! [`super::Renderer::render`] has returned.

use super::RenderContext;

/// The render targets of one frame size.
pub struct GBuffer {
    pub width: u32,
    pub height: u32,
    pub color: wgpu::Texture,
    pub color_view: wgpu::TextureView,
    pub linear_depth: wgpu::Texture,
    pub linear_depth_view: wgpu::TextureView,
    pub normal: wgpu::Texture,
    pub normal_view: wgpu::TextureView,
    pub depth: wgpu::Texture,
    pub depth_view: wgpu::TextureView,
    /// `bitcast<u32>(view distance)`, rendered by the splat passes (only its view is used).
    _linear_depth_bits: wgpu::Texture,
    pub(crate) linear_depth_bits_view: wgpu::TextureView,
}

impl GBuffer {
    pub const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
    pub const LINEAR_DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Float;
    pub const NORMAL_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;
    pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
    /// What the splat passes render the linear depth as (its bits).
    pub(crate) const LINEAR_DEPTH_BITS_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Uint;

    pub(crate) fn new(device: &wgpu::Device, width: u32, height: u32) -> GBuffer {
        let target = |label: &str, format, usage| {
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
            let view = texture.create_view(&wgpu::TextureViewDescriptor {
                label: Some(&format!("{label} view")),
                ..Default::default()
            });
            (texture, view)
        };
        use wgpu::TextureUsages as U;
        let (color, color_view) =
            target("gbuffer colour", Self::COLOR_FORMAT, U::RENDER_ATTACHMENT | U::TEXTURE_BINDING | U::COPY_SRC);
        let (linear_depth, linear_depth_view) = target(
            "gbuffer linear depth",
            Self::LINEAR_DEPTH_FORMAT,
            U::STORAGE_BINDING | U::TEXTURE_BINDING | U::COPY_SRC,
        );
        let (_linear_depth_bits, linear_depth_bits_view) = target(
            "gbuffer linear depth bits",
            Self::LINEAR_DEPTH_BITS_FORMAT,
            U::RENDER_ATTACHMENT | U::TEXTURE_BINDING,
        );
        let (normal, normal_view) =
            target("gbuffer normal", Self::NORMAL_FORMAT, U::STORAGE_BINDING | U::TEXTURE_BINDING | U::COPY_SRC);
        let (depth, depth_view) =
            target("gbuffer depth", Self::DEPTH_FORMAT, U::RENDER_ATTACHMENT | U::TEXTURE_BINDING);
        GBuffer {
            width,
            height,
            color,
            color_view,
            linear_depth,
            linear_depth_view,
            normal,
            normal_view,
            depth,
            depth_view,
            _linear_depth_bits,
            linear_depth_bits_view,
        }
    }
}

/// Copies a whole 2-D texture to the CPU, rows unpadded (`width × bytes_per_texel` each).
pub(crate) fn read_texture(ctx: &RenderContext, texture: &wgpu::Texture, bytes_per_texel: u32) -> Vec<u8> {
    let (width, height) = (texture.width(), texture.height());
    let row = width * bytes_per_texel;
    let padded_row = row.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
    let buffer = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("gbuffer readback"),
        size: u64::from(padded_row) * u64::from(height),
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    });
    let mut encoder =
        ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("gbuffer readback") });
    encoder.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo {
            texture,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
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
    let bytes = map_and_read(ctx, &buffer);
    let mut out = Vec::with_capacity((row * height) as usize);
    for y in 0..height as usize {
        let start = y * padded_row as usize;
        out.extend_from_slice(&bytes[start..start + row as usize]);
    }
    out
}

/// Maps a `MAP_READ` buffer whose copy was submitted, waits, and copies it out.
pub(crate) fn map_and_read(ctx: &RenderContext, buffer: &wgpu::Buffer) -> Vec<u8> {
    let (sender, receiver) = std::sync::mpsc::channel();
    buffer.map_async(wgpu::MapMode::Read, .., move |result| {
        let _ = sender.send(result);
    });
    ctx.device.poll(wgpu::PollType::wait_indefinitely()).expect("GPU device lost while waiting for a readback");
    receiver.recv().expect("buffer map callback did not run").expect("mapping a readback buffer failed");
    let bytes = buffer.get_mapped_range(..).expect("readback buffer is mapped").to_vec();
    buffer.unmap();
    bytes
}

/// IEEE 754 half to f32 (the normal target is Rgba16Float).
pub(crate) fn f16_to_f32(h: u16) -> f32 {
    let sign = if h & 0x8000 != 0 { -1.0 } else { 1.0 };
    let exponent = i32::from((h >> 10) & 0x1f);
    let mantissa = f32::from(h & 0x3ff);
    match exponent {
        0 => sign * mantissa * 2f32.powi(-24),
        31 if mantissa == 0.0 => sign * f32::INFINITY,
        31 => f32::NAN,
        e => sign * (1.0 + mantissa / 1024.0) * 2f32.powi(e - 15),
    }
}

#[cfg(test)]
mod tests {
    use super::f16_to_f32;

    #[test]
    fn half_floats_decode() {
        assert_eq!(f16_to_f32(0x3c00), 1.0);
        assert_eq!(f16_to_f32(0xbc00), -1.0);
        assert_eq!(f16_to_f32(0x0000), 0.0);
        assert_eq!(f16_to_f32(0x3800), 0.5);
        assert_eq!(f16_to_f32(0x7bff), 65504.0);
        assert_eq!(f16_to_f32(0x0001), 2f32.powi(-24));
        assert!(f16_to_f32(0x7c00).is_infinite() && f16_to_f32(0x7e00).is_nan());
    }
}
