// Headlight Phong (Lambert + ambient, the light at the eye; CPU twin:
// src/shading/cpu.rs `phong`). Writes 1 - (ambient + diffuse max(<n, L>, 0))
// clamped to [0, 1]; 0 where there is no point or no normal.

// `Shade`, the `shade` and `linear_depth` bindings, `depth_at`, `on_target` and
// `smooth_h` come from shade.wgsl and shade_depth.wgsl, prepended at compile time.

@group(0) @binding(2) var normals: texture_2d<f32>;
@group(0) @binding(5) var term_out: texture_storage_2d<r32float, write>;

@compute @workgroup_size(8, 8)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= shade.width || id.y >= shade.height {
        return;
    }
    let p = vec2<i32>(id.xy);
    let zp = depth_at(p);
    let n = textureLoad(normals, p, 0).xyz;
    if zp <= 0.0 || dot(n, n) <= 0.0 {
        textureStore(term_out, p, vec4<f32>(0.0));
        return;
    }
    let t = shade.tan_half_fov;
    let ndc_x = (f32(id.x) + 0.5) * 2.0 / f32(shade.width) - 1.0;
    let ndc_y = 1.0 - (f32(id.y) + 0.5) * 2.0 / f32(shade.height);
    let v = vec3<f32>(-ndc_x * t * shade.aspect, -ndc_y * t, 1.0);
    let l = v / sqrt(dot(v, v));
    let lambert = max(n.x * l.x + n.y * l.y + n.z * l.z, 0.0);
    let term = clamp(1.0 - (shade.ambient + shade.diffuse * lambert), 0.0, 1.0);
    textureStore(term_out, p, vec4<f32>(term, 0.0, 0.0, 0.0));
}
