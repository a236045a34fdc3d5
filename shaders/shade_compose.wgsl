// Shaded colour = G-buffer colour x clamp(1 - gain x term, 0, 1), alpha kept
// (CPU twin: src/shading/cpu.rs `compose`). Colours are multiplied as stored
// (sRGB-encoded bytes), as Potree does.

// Mirrors `ShadeUniform` in src/shading/gpu.rs (64 bytes).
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
    _pad1: u32,
    _pad2: u32,
};

@group(0) @binding(0) var<uniform> shade: Shade;
@group(0) @binding(1) var color: texture_2d<f32>;
@group(0) @binding(2) var term_in: texture_2d<f32>;
@group(0) @binding(3) var shaded: texture_storage_2d<rgba8unorm, write>;

@compute @workgroup_size(8, 8)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= shade.width || id.y >= shade.height {
        return;
    }
    let p = vec2<i32>(id.xy);
    let c = textureLoad(color, p, 0);
    let f = clamp(1.0 - shade.gain * textureLoad(term_in, p, 0).x, 0.0, 1.0);
    textureStore(shaded, p, vec4<f32>(c.rgb * f, c.a));
}
