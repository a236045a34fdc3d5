// Eye-Dome Lighting as Potree does it (CPU twin: src/shading/cpu.rs `edl`).
// response = mean over the 8 neighbours (`shade.edl_offsets`, at the EDL
// radius, rounded) of
// max(0, log2 z(P) - log2 z(q)); a neighbour seen from a background pixel
// adds 100 (Potree's silhouette); off-screen and background neighbours add
// nothing. Writes 1 - exp(-300 strength response).

// `Shade`, the `shade` and `linear_depth` bindings, `depth_at`, `on_target` and
// `smooth_h` come from shade.wgsl and shade_depth.wgsl, prepended at compile time.

@group(0) @binding(5) var term_out: texture_storage_2d<r32float, write>;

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
        let pair = shade.edl_offsets[i / 2u];
        let q = p + select(pair.xy, pair.zw, (i & 1u) != 0u);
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
