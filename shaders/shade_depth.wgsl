// Shared by the shading passes that read the G-buffer depth: the uniform and
// depth bindings and their helpers, prepended after shade.wgsl (WGSL has no
// includes). Every such pass binds `shade` at 0 and `linear_depth` at 1.
@group(0) @binding(0) var<uniform> shade: Shade;
@group(0) @binding(1) var linear_depth: texture_2d<f32>;

// View distance, 0 for background; callers check the bounds.
fn depth_at(p: vec2<i32>) -> f32 {
    let d = textureLoad(linear_depth, p, 0).x;
    return select(0.0, d, d > 0.0 && d <= 3.0e38);
}

fn on_target(p: vec2<i32>) -> bool {
    return p.x >= 0 && p.y >= 0 && p.x < i32(shade.width) && p.y < i32(shade.height);
}

fn smooth_h(x: f32) -> f32 {
    return x * x * (3.0 - 2.0 * x);
}

// Whether no sample of a ring of this reach (the smallest max(|offset.x|,
// |offset.y|) of its samples) can land on the target from p, whichever way
// each is flipped (CPU twin: src/shading/pattern.rs `ring_off_target`).
fn ring_off_target(p: vec2<i32>, reach: f32) -> bool {
    let ex = max(p.x, i32(shade.width) - 1 - p.x);
    let ey = max(p.y, i32(shade.height) - 1 - p.y);
    return reach > f32(max(ex, ey));
}
