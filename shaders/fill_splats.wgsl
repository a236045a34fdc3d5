// The compute path's fill pass: the shared rule (fill.wgsl, prepended) read
// straight from the rasterizer's per-pixel results (splat_winners.wgsl,
// prepended), which no pass after the splats writes: so it needs no copies
// of the G-buffer, and writes the pixels it fills into the G-buffer the
// resolve wrote.

@group(0) @binding(4) var color_out: texture_storage_2d<rgba8unorm, write>;
@group(0) @binding(5) var depth_bits_out: texture_storage_2d<r32uint, write>;

fn depth_at(p: vec2<i32>) -> f32 {
    if p.x < 0 || p.y < 0 || p.x >= i32(frame.width) || p.y >= i32(frame.height) {
        return 0.0;
    }
    return winner_distance(u32(p.y) * frame.width + u32(p.x));
}

fn color_at(p: vec2<i32>) -> vec4<f32> {
    return winner_color(u32(p.y) * frame.width + u32(p.x));
}

fn write_filled(p: vec2<i32>, color: vec4<f32>, depth: f32) {
    textureStore(color_out, p, color);
    textureStore(depth_bits_out, p, vec4<u32>(bitcast<u32>(depth), 0u, 0u, 0u));
}

@compute @workgroup_size(16, 16)
fn main(@builtin(local_invocation_index) li: u32, @builtin(workgroup_id) group: vec3<u32>) {
    fill_group(li, group.xy);
}
