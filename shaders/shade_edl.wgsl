// Eye-Dome Lighting as Potree does it (CPU twin: src/shading/cpu.rs `edl`).
// response = mean over the 8 neighbours (table offsets at the EDL radius) of
// max(0, log2 z(P) - log2 z(q)); a neighbour seen from a background pixel
// adds 100 (Potree's silhouette); off-screen and background neighbours add
// nothing. Writes 1 - exp(-300 strength response).

// `Shade` (ShadeUniform) comes from shade.wgsl, prepended at compile time.

@group(0) @binding(0) var<uniform> shade: Shade;
@group(0) @binding(1) var linear_depth: texture_2d<f32>;
@group(0) @binding(4) var<storage, read> table: array<vec4<f32>>;
@group(0) @binding(5) var term_out: texture_storage_2d<r32float, write>;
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

@compute @workgroup_size(8, 8)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= shade.width || id.y >= shade.height {
        return;
    }
    let p = vec2<i32>(id.xy);
    let zp = depth_at(p);
    let lp = select(0.0, log2(max(zp, 1e-30)), zp > 0.0);
    var sum = 0.0;
    for (var i = 0u; i < 8u; i++) {
        let q = p + vec2<i32>(table[2u * i].xy);
        if !on_target(q) {
            continue;
        }
        let zq = depth_at(q);
        if zq > 0.0 {
            sum += select(100.0, max(lp - log2(zq), 0.0), zp > 0.0);
        }
    }
    let response = sum / 8.0;
    textureStore(term_out, p, vec4<f32>(1.0 - exp(-response * 300.0 * shade.strength), 0.0, 0.0, 0.0));
}
