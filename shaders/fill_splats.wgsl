// The compute path's fill pass: the shared rule (fill.wgsl, before this
// file) read straight from the rasterizer's per-pixel results
// (splat_winners.wgsl, prepended), which no pass after the splats writes: so
// it needs no copies of the G-buffer, and fills the G-buffer the resolve
// wrote.

fn depth_at(p: vec2<i32>) -> f32 {
    if !on_frame(p) {
        return 0.0;
    }
    return winner_distance(u32(p.y) * frame.width + u32(p.x));
}

fn color_at(p: vec2<i32>) -> vec4<f32> {
    return winner_color(u32(p.y) * frame.width + u32(p.x));
}
