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
//! depth anyway, stores it as R32Float. The fill pass (when on) writes the
//! colour and depth bits again, by copies. Every target is complete once
//! [`super::Renderer::render`] has returned.

use super::wgpu_util::texture_2d;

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
    /// `bitcast<u32>(view distance)`, rendered by the splat passes (and
    /// copied into by the fill pass).
    pub(crate) linear_depth_bits: wgpu::Texture,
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
        let target = |label: &str, format, usage| texture_2d(device, label, format, (width, height), usage);
        use wgpu::TextureUsages as U;
        let (color, color_view) = target(
            "gbuffer colour",
            Self::COLOR_FORMAT,
            // STORAGE_BINDING: the fill pass writes its filled pixels in place.
            U::RENDER_ATTACHMENT | U::TEXTURE_BINDING | U::STORAGE_BINDING | U::COPY_SRC | U::COPY_DST,
        );
        let (linear_depth, linear_depth_view) = target(
            "gbuffer linear depth",
            Self::LINEAR_DEPTH_FORMAT,
            U::STORAGE_BINDING | U::TEXTURE_BINDING | U::COPY_SRC,
        );
        let (linear_depth_bits, linear_depth_bits_view) = target(
            "gbuffer linear depth bits",
            Self::LINEAR_DEPTH_BITS_FORMAT,
            U::RENDER_ATTACHMENT | U::TEXTURE_BINDING | U::STORAGE_BINDING | U::COPY_SRC | U::COPY_DST,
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
            linear_depth_bits,
            linear_depth_bits_view,
        }
    }

    /// The colour attachments the splat passes write, in `@location` order:
    /// colour, linear depth bits.
    pub(crate) fn color_targets() -> [Option<wgpu::ColorTargetState>; 2] {
        [Self::COLOR_FORMAT, Self::LINEAR_DEPTH_BITS_FORMAT]
            .map(|format| Some(wgpu::ColorTargetState { format, blend: None, write_mask: wgpu::ColorWrites::ALL }))
    }
}

/// The normal target's texels (Rgba16Float, 8 bytes each) as xyz in f32.
pub(crate) fn decode_normals(bytes: &[u8]) -> Vec<[f32; 3]> {
    bytes
        .chunks_exact(8)
        .map(|b| std::array::from_fn(|i| half::f16::from_le_bytes([b[2 * i], b[2 * i + 1]]).to_f32()))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::decode_normals;

    #[test]
    fn normal_texels_decode_as_half_floats_and_drop_w() {
        // (1, -1, 0.5, w = 65504) and (0, smallest subnormal, -0.5, w = 0).
        let bytes = [0x00, 0x3c, 0x00, 0xbc, 0x00, 0x38, 0xff, 0x7b, 0, 0, 0x01, 0x00, 0x00, 0xb8, 0, 0];
        assert_eq!(decode_normals(&bytes), vec![[1.0, -1.0, 0.5], [0.0, 2f32.powi(-24), -0.5]]);
    }
}
