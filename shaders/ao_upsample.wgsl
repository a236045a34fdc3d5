// The half-resolution term brought back to the full frame (CPU twin:
// src/shading/cpu.rs `upsample`): a joint bilateral upsample. Each pixel
// blends the 2x2 half texels around it with bilinear weights x the blur's
// depth weight max(0, 1 - |z(texel) - z(p)| / (EDGE z(p))), so no texel across
// a depth edge is blended in; where none of the four is on the pixel's
// surface, it takes the texel of the 3x3 around its block of nearest depth.
// Background pixels get 0.

// `Shade` (of the full frame), the `shade` and `linear_depth` (full) bindings,
// `depth_at` and `on_target` come from shade.wgsl and shade_depth.wgsl,
// prepended at compile time.

@group(0) @binding(2) var half_depth: texture_2d<f32>;
@group(0) @binding(3) var half_term: texture_2d<f32>;
@group(0) @binding(4) var term_out: texture_storage_2d<r32float, write>;

// Mirrors UPSAMPLE_EDGE in src/shading/cpu.rs.
const EDGE: f32 = 0.05;

// The half texel's depth, 0 for background and off the half target.
fn half_depth_at(q: vec2<i32>, size: vec2<i32>) -> f32 {
    if q.x < 0 || q.y < 0 || q.x >= size.x || q.y >= size.y {
        return 0.0;
    }
    let d = textureLoad(half_depth, q, 0).x;
    return select(0.0, d, d > 0.0 && d <= 3.0e38);
}

@compute @workgroup_size(8, 8)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= shade.width || id.y >= shade.height {
        return;
    }
    let p = vec2<i32>(id.xy);
    let z = depth_at(p);
    if z <= 0.0 {
        textureStore(term_out, p, vec4<f32>(0.0));
        return;
    }
    let size = vec2<i32>(textureDimensions(half_depth));
    // The footprint's first texel (floor((p - 1) / 2)) and the next one's weight.
    let first = (p - vec2<i32>(1, 1)) >> vec2<u32>(1u, 1u);
    let f = select(vec2<f32>(0.25), vec2<f32>(0.75), (p & vec2<i32>(1, 1)) == vec2<i32>(0, 0));
    var sum = 0.0;
    var weight = 0.0;
    for (var dy = 0; dy < 2; dy++) {
        let wy = select(f.y, 1.0 - f.y, dy == 0);
        for (var dx = 0; dx < 2; dx++) {
            let wx = select(f.x, 1.0 - f.x, dx == 0);
            let q = first + vec2<i32>(dx, dy);
            let zq = half_depth_at(q, size);
            if zq <= 0.0 {
                continue;
            }
            let edge = max(1.0 - abs(zq - z) / (EDGE * z), 0.0);
            let w = wx * wy * edge;
            sum += w * textureLoad(half_term, q, 0).x;
            weight += w;
        }
    }
    if weight > 1e-6 {
        textureStore(term_out, p, vec4<f32>(sum / weight, 0.0, 0.0, 0.0));
        return;
    }
    let block = p / 2;
    var best_dz = -1.0;
    var best = 0.0;
    for (var dy = -1; dy <= 1; dy++) {
        for (var dx = -1; dx <= 1; dx++) {
            let q = block + vec2<i32>(dx, dy);
            let zq = half_depth_at(q, size);
            let dz = abs(zq - z);
            if zq > 0.0 && (best_dz < 0.0 || dz < best_dz) {
                best_dz = dz;
                best = textureLoad(half_term, q, 0).x;
            }
        }
    }
    textureStore(term_out, p, vec4<f32>(best, 0.0, 0.0, 0.0));
}
