// SSAO term, normal-oriented hemisphere (CPU twin: src/shading/cpu.rs `ssao`).
// Sample point S = P + k z(P) len_i omega_i, omega flipped into the normal's
// hemisphere; it is read at the table's pixel offset (constant in pixels, as
// the world radius is proportional to z). Occluded when the scene there is
// nearer than S by more than the bias (a soft step of width SOFTNESS in
// relative depth), weighted by the range check smoothstep(0, 1, k / |dz/z|).
// Off-screen samples are not counted; background never occludes. With the
// skip on, the term is 0 where the radius is under a pixel or no sample can
// land on the target.

// `Shade`, the `shade` and `linear_depth` bindings, `depth_at`, `on_target` and
// `smooth_h` come from shade.wgsl and shade_depth.wgsl, prepended at compile time.

@group(0) @binding(2) var normals: texture_2d<f32>;
@group(0) @binding(4) var<storage, read> table: array<vec4<f32>>;
@group(0) @binding(5) var term_out: texture_storage_2d<r32float, write>;

// Mirrors SSAO_SOFTNESS in src/shading/cpu.rs.
const SOFTNESS: f32 = 0.01;

@compute @workgroup_size(8, 8)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= shade.width || id.y >= shade.height {
        return;
    }
    let p = vec2<i32>(id.xy);
    let zp = depth_at(p);
    let rotation = (id.x & 3u) + 4u * (id.y & 3u);
    let samples = shade.samples;
    // Skipped (radius under a pixel, or no sample on the target): 0.
    let skipped = shade.skip_rings != 0u || (shade.skip_far != 0u && ring_off_target(p, table[2u * rotation * samples].w));
    if zp <= 0.0 || skipped {
        textureStore(term_out, p, vec4<f32>(0.0));
        return;
    }
    let n = textureLoad(normals, p, 0).xyz;
    var sum = 0.0;
    var count = 0u;
    for (var i = 0u; i < samples; i++) {
        let a = table[2u * (rotation * samples + i)];
        let dir = table[2u * (rotation * samples + i) + 1u].xyz;
        let dotn = dir.x * n.x + dir.y * n.y + dir.z * n.z;
        let sign = select(1.0, -1.0, dotn < 0.0);
        let q = p + vec2<i32>(sign * a.xy);
        if !on_target(q) {
            continue;
        }
        count += 1u;
        let zq = depth_at(q);
        if zq <= 0.0 {
            continue;
        }
        let zs = 1.0 - shade.k * a.z * sign * dir.z;
        let occ = clamp((zs - zq / zp - shade.bias) / SOFTNESS, 0.0, 1.0);
        let rel = max(abs((zp - zq) / zp), 1e-6);
        let range = smooth_h(clamp(shade.k / rel, 0.0, 1.0));
        sum += occ * range;
    }
    textureStore(term_out, p, vec4<f32>(sum / f32(max(count, 1u)), 0.0, 0.0, 0.0));
}
