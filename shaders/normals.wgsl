// Normal reconstruction from the linear depth (view distance) of the G-buffer,
// which this pass also publishes: the splat passes write the view distance's
// bits to an R32Uint target (GL cannot render to R32Float), and this pass
// writes them as the R32Float linear depth, with anything that is not a
// positive finite number (no point) as 0.
//
// Each pixel is unprojected to a view-space position. Per axis, the tangent
// is taken towards the neighbour whose depth is closer to this pixel's (a
// one-sided difference that does not straddle silhouettes); a neighbour that
// is background, or whose depth differs by more than DISCONTINUITY × depth,
// is not used. The normal is cross(tangent_y, tangent_x), normalized and
// turned towards the eye. Background, pixels with no usable neighbour on an
// axis, and degenerate (zero-length) crosses get normal 0.
//
// Positions are computed in units of the centre pixel's depth, so the
// arithmetic is scale-free: the same numbers at 5 cm and at 10,000 km.

// `Frame` (FrameUniform) comes from frame.wgsl, prepended at compile time.

// A depth step larger than this fraction of the depth is an edge, not a slope
// (at 60° fov and 256 px that still accepts surfaces up to ~87° from facing).
const DISCONTINUITY: f32 = 0.1;
// Crosses shorter than this (relative to the tangents) are degenerate.
const MIN_SIN2: f32 = 1e-12;

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(1) var linear_depth_bits: texture_2d<u32>;
@group(0) @binding(2) var normals: texture_storage_2d<rgba16float, write>;
@group(0) @binding(3) var linear_depth: texture_storage_2d<r32float, write>;

// The view distance at p; 0 outside the target, for no point, and for
// anything not a positive finite float (NaN fails both comparisons).
fn depth_at(p: vec2<i32>) -> f32 {
    if p.x < 0 || p.y < 0 || p.x >= i32(frame.width) || p.y >= i32(frame.height) {
        return 0.0;
    }
    let d = bitcast<f32>(textureLoad(linear_depth_bits, p, 0).x);
    return select(0.0, d, d > 0.0 && d <= 3.0e38);
}

// View-space position of pixel p at view distance `scale` (the centre depth = 1).
fn view_position(p: vec2<i32>, scale: f32) -> vec3<f32> {
    let ndc = vec2<f32>(
        (f32(p.x) + 0.5) * 2.0 * frame.inv_viewport.x - 1.0,
        1.0 - (f32(p.y) + 0.5) * 2.0 * frame.inv_viewport.y,
    );
    return vec3<f32>(ndc.x * frame.tan_half_fov * frame.aspect, ndc.y * frame.tan_half_fov, -1.0) * scale;
}

// Tangent along `step` (xyz, w = 1) or w = 0 when neither neighbour is usable.
fn tangent(c: vec2<i32>, dc: f32, step: vec2<i32>) -> vec4<f32> {
    let dm = depth_at(c - step);
    let dp = depth_at(c + step);
    let em = abs(dm - dc);
    let ep = abs(dp - dc);
    let limit = DISCONTINUITY * dc;
    let use_m = dm > 0.0 && em <= limit;
    let use_p = dp > 0.0 && ep <= limit;
    let centre = view_position(c, 1.0);
    if use_p && (!use_m || ep <= em) {
        return vec4<f32>(view_position(c + step, dp / dc) - centre, 1.0);
    }
    if use_m {
        return vec4<f32>(centre - view_position(c - step, dm / dc), 1.0);
    }
    return vec4<f32>(0.0);
}

@compute @workgroup_size(8, 8)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= frame.width || id.y >= frame.height {
        return;
    }
    let c = vec2<i32>(id.xy);
    let dc = depth_at(c);
    var n = vec3<f32>(0.0);
    if dc > 0.0 {
        let tx = tangent(c, dc, vec2<i32>(1, 0));
        let ty = tangent(c, dc, vec2<i32>(0, 1));
        if tx.w > 0.0 && ty.w > 0.0 {
            // Pixel +y is view -y, so cross(ty, tx) faces the eye on a facing surface.
            let cr = cross(ty.xyz, tx.xyz);
            let len2 = dot(cr, cr);
            if len2 > MIN_SIN2 * dot(tx.xyz, tx.xyz) * dot(ty.xyz, ty.xyz) && len2 > 0.0 {
                n = cr * inverseSqrt(len2);
                // Towards the eye: the eye is at the origin, the point at view_position(c, 1).
                if dot(n, view_position(c, 1.0)) > 0.0 {
                    n = -n;
                }
            }
        }
    }
    textureStore(normals, c, vec4<f32>(n, 0.0));
    textureStore(linear_depth, c, vec4<f32>(dc, 0.0, 0.0, 0.0));
}
