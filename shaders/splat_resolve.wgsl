// Resolve of the compute splat path: a full-screen triangle turns the
// rasterizer's per-pixel results (depth bits; the blended colour sums, or the
// nearest point's colour with blend off) into the same G-buffer
// the quad path writes: colour, linear depth bits (near / depth: the view
// distance, as u32 bits) and the Depth32Float target (frag_depth), so shading passes do
// not know which path drew the frame. Pixels no point reached are
// discarded and keep the render pass's clear values (background, 0, 0).

// `Frame` (FrameUniform) comes from frame.wgsl, prepended at compile time.

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(1) var<storage, read> depth_bits: array<u32>;
@group(0) @binding(2) var<storage, read> colors: array<u32>;
// Blend on: r | g << 16 and count | b << 16 a pixel (splat_compute.wgsl's
// `blend_add`: the sums are of the first BLEND_MAX points of the count).
@group(0) @binding(3) var<storage, read> sums: array<u32>;
// splat_compute.wgsl's BLEND_MAX.
const BLEND_MAX: u32 = 256u;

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
    // The rasterizer only stores depths in [1e-30, 1]: the quotient is finite.
    let depth = bitcast<f32>(bits);
    var out: GBufferOut;
    if frame.blend != 0u {
        // The nearest point always adds itself, so n ≥ 1 where bits ≠ 0.
        let rg = sums[2u * index];
        let nb = sums[2u * index + 1u];
        let n = f32(clamp(nb & 0xffffu, 1u, BLEND_MAX));
        let rgb = vec3<f32>(f32(rg & 0xffffu), f32(rg >> 16u), f32(nb >> 16u));
        out.color = vec4<f32>(rgb / (255.0 * n), 1.0);
    } else {
        out.color = unpack4x8unorm(colors[index]);
    }
    out.linear_depth_bits = bitcast<u32>(frame.near / depth);
    out.depth = depth;
    return out;
}
