// The shading passes' uniform; the shading stage prepends this file to each
// of its passes (WGSL has no includes).
// Mirrors `ShadeUniform` in src/shading/uniform.rs (144 bytes).
struct Shade {
    width: u32,
    height: u32,
    rings: u32,
    samples: u32,
    tan_half_fov: f32,
    aspect: f32,
    delta0: f32,
    k: f32,
    bias: f32,
    strength: f32,
    ambient: f32,
    diffuse: f32,
    gain: f32,
    plane: u32,
    light: u32,
    slope_bias: f32,
    skip_rings: u32,
    skip_far: u32,
    solid: u32,
    _pad2: u32,
    // EDL: its 8 neighbour offsets, two a row.
    edl_offsets: array<vec4<i32>, 4>,
};
