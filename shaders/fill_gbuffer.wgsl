// The quad path's fill pass: the shared rule (fill.wgsl, prepended) on the
// splatted G-buffer. It reads copies of the unfilled colour and linear depth
// bits (src/render/fill.rs makes them) and writes the pixels it fills into
// the G-buffer in place; every other pixel keeps what the splats wrote.

// `Frame` (FrameUniform) comes from frame.wgsl, prepended at compile time.

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(1) var color_in: texture_2d<f32>;
@group(0) @binding(2) var depth_bits_in: texture_2d<u32>;
@group(0) @binding(3) var color_out: texture_storage_2d<rgba8unorm, write>;
@group(0) @binding(4) var depth_bits_out: texture_storage_2d<r32uint, write>;

// The view distance at p; 0 outside the target, for no point, and for
// anything not a positive finite float (NaN fails both comparisons).
fn depth_at(p: vec2<i32>) -> f32 {
    if p.x < 0 || p.y < 0 || p.x >= i32(frame.width) || p.y >= i32(frame.height) {
        return 0.0;
    }
    let d = bitcast<f32>(textureLoad(depth_bits_in, p, 0).x);
    return select(0.0, d, d > 0.0 && d <= 3.0e38);
}

fn color_at(p: vec2<i32>) -> vec4<f32> {
    return textureLoad(color_in, p, 0);
}

fn write_filled(p: vec2<i32>, color: vec4<f32>, depth: f32) {
    textureStore(color_out, p, color);
    textureStore(depth_bits_out, p, vec4<u32>(bitcast<u32>(depth), 0u, 0u, 0u));
}

@compute @workgroup_size(16, 16)
fn main(@builtin(local_invocation_index) li: u32, @builtin(workgroup_id) group: vec3<u32>) {
    fill_group(li, group.xy);
}
