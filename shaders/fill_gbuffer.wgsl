// The quad path's fill pass: the shared rule (fill.wgsl, before this file)
// on the splatted G-buffer. It reads copies of the unfilled colour and
// linear depth bits (src/render/fill.rs makes them), as fill.wgsl writes the
// pixels it fills into the G-buffer in place; every other pixel keeps what
// the splats wrote.

// `Frame` (FrameUniform) comes from frame.wgsl, prepended at compile time.

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(1) var color_in: texture_2d<f32>;
@group(0) @binding(2) var depth_bits_in: texture_2d<u32>;

// The view distance at p; 0 outside the target, for no point, and for
// anything not a positive finite float (NaN fails both comparisons).
fn depth_at(p: vec2<i32>) -> f32 {
    if !on_frame(p) {
        return 0.0;
    }
    let d = bitcast<f32>(textureLoad(depth_bits_in, p, 0).x);
    return select(0.0, d, d > 0.0 && d <= 3.0e38);
}

fn color_at(p: vec2<i32>) -> vec4<f32> {
    return textureLoad(color_in, p, 0);
}
