// Edge-aware 5x5 blur of the term (CPU twin: src/shading/cpu.rs `blur`):
// binomial weights x max(0, 1 - |z(q) - z(p)| / (EDGE z(p))), so the weight
// falls to 0 across depth edges; background and off-screen neighbours are
// left out, background pixels keep their term.

// `Shade`, the `shade` and `linear_depth` bindings, `depth_at`, `on_target` and
// `smooth_h` come from shade.wgsl and shade_depth.wgsl, prepended at compile time.

@group(0) @binding(2) var term_in: texture_2d<f32>;
@group(0) @binding(3) var term_out: texture_storage_2d<r32float, write>;

// Mirrors BLUR_EDGE in src/shading/cpu.rs.
const EDGE: f32 = 0.05;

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
