// Resolve of the compute splat path: a full-screen triangle turns the
// rasterizer's per-pixel results (splat_winners.wgsl, prepended) into the
// same G-buffer the quad path writes: colour, linear depth bits (near /
// depth: the view distance, as u32 bits) and the Depth32Float target
// (frag_depth), so shading passes do not know which path drew the frame.
// Pixels no point reached are discarded and keep the render pass's clear
// values (background, 0, 0). A fragment pass, not a compute one: a compute
// resolve storing every pixel into storage textures made the 1280×720 frame
// 50–70 ms slower on lavapipe.

@vertex
fn vs_main(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    // One triangle covering the screen: (-1,-1), (3,-1), (-1,3).
    let uv = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u));
    return vec4<f32>(uv * 2.0 - 1.0, 0.0, 1.0);
}

struct GBufferOut {
    @location(0) color: vec4<f32>,
    @location(1) linear_depth_bits: u32,
    @builtin(frag_depth) depth: f32,
};

@fragment
fn fs_main(@builtin(position) position: vec4<f32>) -> GBufferOut {
    let x = min(u32(position.x), frame.width - 1u);
    let y = min(u32(position.y), frame.height - 1u);
    let index = y * frame.width + x;
    let bits = depth_bits[index];
    if bits == 0u {
        discard;
    }
    var out: GBufferOut;
    out.color = winner_color(index);
    out.linear_depth_bits = bitcast<u32>(winner_distance(index));
    out.depth = bitcast<f32>(bits);
    return out;
}
