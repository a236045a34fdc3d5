// Shaded colour = G-buffer colour x clamp(1 - gain x term, 0, 1), alpha kept
// (CPU twin: src/shading/cpu.rs `compose`). Colours are multiplied as stored
// (sRGB-encoded bytes), as Potree does.

// `Shade` (ShadeUniform) comes from shade.wgsl, prepended at compile time.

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
