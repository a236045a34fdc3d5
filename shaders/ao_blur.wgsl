// Edge-aware 5x5 blur of the term (CPU twin: src/shading/cpu.rs `blur`):
// binomial weights x max(0, 1 - |z(q) - z(p)| / (EDGE z(p))), so the weight
// falls to 0 across depth edges; background and off-screen neighbours are
// left out, background pixels keep their term.

// `Shade` (ShadeUniform) comes from shade.wgsl, prepended at compile time.

@group(0) @binding(0) var<uniform> shade: Shade;
@group(0) @binding(1) var linear_depth: texture_2d<f32>;
@group(0) @binding(2) var term_in: texture_2d<f32>;
@group(0) @binding(3) var term_out: texture_storage_2d<r32float, write>;

// Mirrors BLUR_EDGE in src/shading/cpu.rs.
const EDGE: f32 = 0.05;

// View distance, 0 for background; callers check the bounds.
fn depth_at(p: vec2<i32>) -> f32 {
    let d = textureLoad(linear_depth, p, 0).x;
    return select(0.0, d, d > 0.0 && d <= 3.0e38);
}

fn on_target(p: vec2<i32>) -> bool {
    return p.x >= 0 && p.y >= 0 && p.x < i32(shade.width) && p.y < i32(shade.height);
}

fn binomial(i: i32) -> f32 {
    switch i {
        case -2, 2: { return 1.0; }
        case -1, 1: { return 4.0; }
        default: { return 6.0; }
    }
}

@compute @workgroup_size(8, 8)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= shade.width || id.y >= shade.height {
        return;
    }
    let p = vec2<i32>(id.xy);
    let centre = textureLoad(term_in, p, 0).x;
    let zp = depth_at(p);
    if zp <= 0.0 {
        textureStore(term_out, p, vec4<f32>(centre, 0.0, 0.0, 0.0));
        return;
    }
    var sum = 0.0;
    var weight = 0.0;
    for (var dy = -2; dy <= 2; dy++) {
        for (var dx = -2; dx <= 2; dx++) {
            let q = p + vec2<i32>(dx, dy);
            if !on_target(q) {
                continue;
            }
            let zq = depth_at(q);
            if zq <= 0.0 {
                continue;
            }
            let edge = max(1.0 - abs(zq - zp) / (EDGE * zp), 0.0);
            let w = binomial(dx) * binomial(dy) * edge;
            sum += w * textureLoad(term_in, q, 0).x;
            weight += w;
        }
    }
    textureStore(term_out, p, vec4<f32>(sum / max(weight, 1e-6), 0.0, 0.0, 0.0));
}
