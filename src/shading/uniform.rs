//! The uniform every shading pass reads, mirrored by `struct Shade` at the
//! top of each `shaders/shade_*.wgsl` and `shaders/ao_blur.wgsl` (144 bytes).

/// Mirrors `struct Shade` in shaders/shade_*.wgsl and shaders/ao_blur.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ShadeUniform {
    pub width: u32,
    pub height: u32,
    /// PointAO: S_r; SSAO: 1; EDL: 1.
    pub rings: u32,
    /// PointAO: S_h; SSAO: samples; EDL: 8.
    pub samples: u32,
    pub tan_half_fov: f32,
    pub aspect: f32,
    /// PointAO's δ0 (clamped).
    pub delta0: f32,
    /// SSAO: world radius per metre of view distance.
    pub k: f32,
    /// SSAO: bias (relative depth).
    pub bias: f32,
    /// EDL: strength.
    pub strength: f32,
    /// Phong: ambient and diffuse.
    pub ambient: f32,
    pub diffuse: f32,
    /// Compose: the gain on the term.
    pub gain: f32,
    /// PointAO: 1 when depths are compared with the pixel's tangent plane.
    pub plane: u32,
    /// PointAO: the light term's id ([`super::LightTerm::id`]).
    pub light: u32,
    /// PointAO: tan of the angle bias (plane reference only).
    pub slope_bias: f32,
    /// PointAO, SSAO: hemispheres left out for being under a pixel (bit j).
    pub skip_rings: u32,
    /// PointAO, SSAO: 1 when hemispheres with no sample on the target are left out.
    pub skip_far: u32,
    /// PointAO: 1 when samples hidden behind the seen surface occlude too ([`super::AoParams::solid`]).
    pub solid: u32,
    pub _pad: u32,
    /// EDL: its 8 neighbour offsets (pixels), two a row as (x0, y0, x1, y1).
    /// In the uniform rather than a sample table: on a CPU adapter a storage
    /// read costs a loop over the SIMD lanes even where every lane reads the
    /// same word, and the table reads were two thirds of EDL's pass there
    /// (docs/benchmarks.md, "What a pass costs on lavapipe").
    pub edl_offsets: [[i32; 4]; 4],
}

const _: () = assert!(std::mem::size_of::<ShadeUniform>() == 144);
