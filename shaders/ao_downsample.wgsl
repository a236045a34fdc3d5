// The half-resolution G-buffer of `--ao-resolution half` (CPU twin:
// src/shading/cpu.rs `downsample`, which says why): each 2x2 block is
// represented by its nearest surface texel (ties to the first in reading
// order), whose normal it keeps and whose depth moves along its tangent
// plane to the ray through the half texel's centre, so the half buffer is a
// frame of its own (ceil(w/2) x ceil(h/2), the same field of view).

// `Shade` (of the full frame), the `shade` and `linear_depth` bindings,
// `depth_at` and `on_target` come from shade.wgsl and shade_depth.wgsl,
// prepended at compile time.

@group(0) @binding(2) var normals: texture_2d<f32>;
@group(0) @binding(3) var half_depth: texture_storage_2d<r32float, write>;
@group(0) @binding(4) var half_normals: texture_storage_2d<rgba32float, write>;

// The view-space ray through the centre of pixel p of a frame of `size`, at
// view distance 1 (CPU twin: src/shading/cpu.rs `view_ray`).
fn view_ray(p: vec2<i32>, size: vec2<u32>, aspect: f32) -> vec3<f32> {
    let t = shade.tan_half_fov;
    let ndc_x = (f32(p.x) + 0.5) * 2.0 / f32(size.x) - 1.0;
    let ndc_y = 1.0 - (f32(p.y) + 0.5) * 2.0 / f32(size.y);
    return vec3<f32>(ndc_x * t * aspect, ndc_y * t, -1.0);
}

@compute @workgroup_size(8, 8)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    let half = vec2<u32>((shade.width + 1u) / 2u, (shade.height + 1u) / 2u);
    if id.x >= half.x || id.y >= half.y {
        return;
    }
    let c = vec2<i32>(id.xy);
    var best_z = 0.0;
    var best = vec2<i32>(0, 0);
    for (var k = 0; k < 4; k++) {
        let q = 2 * c + vec2<i32>(k & 1, k >> 1u);
        if !on_target(q) {
            continue;
        }
        let z = depth_at(q);
        if z > 0.0 && (best_z <= 0.0 || z < best_z) {
            best_z = z;
            best = q;
        }
    }
    if best_z <= 0.0 {
        textureStore(half_depth, c, vec4<f32>(0.0));
        textureStore(half_normals, c, vec4<f32>(0.0));
        return;
    }
    let n = textureLoad(normals, best, 0).xyz;
    let r_full = view_ray(best, vec2<u32>(shade.width, shade.height), shade.aspect);
    let r_half = view_ray(c, half, f32(half.x) / f32(half.y));
    let a = n.x * r_full.x + n.y * r_full.y + n.z * r_full.z;
    let b = n.x * r_half.x + n.y * r_half.y + n.z * r_half.z;
    var z_half = best_z;
    if b < -1e-3 {
        let ratio = a / b;
        if ratio >= 0.5 && ratio <= 2.0 {
            z_half = best_z * ratio;
        }
    }
    textureStore(half_depth, c, vec4<f32>(z_half, 0.0, 0.0, 0.0));
    textureStore(half_normals, c, vec4<f32>(n, 0.0));
}
