// Normal reconstruction from the linear depth (view distance) of the G-buffer,
// which this pass also publishes: the splat passes write the view distance's
// bits to an R32Uint target (GL cannot render to R32Float), and this pass
// writes them as the R32Float linear depth, with anything that is not a
// positive finite number (no point) as 0.
//
// Splats are flat: every pixel of a footprint holds its point's one depth, so
// the depth buffer of a tilted surface is a staircase of terraces one splat
// wide. Differences to the next pixel see a terrace's flat top (a normal
// facing the eye) or its riser (a normal far too steep). The normal is
// therefore fitted to a window wider than a footprint: for a plane
// n·p = c the inverse depth 1/z is affine in screen position, so the
// least-squares affine fit w = A + B·dx + C·dy of w = z(centre)/z(q) over
// the window's usable taps gives the plane's normal exactly on a plane and
// the mean slope of a staircase. A tap is usable when it has a point and its
// depth is within DISCONTINUITY × depth of the centre's (silhouettes do not
// mix surfaces); after the first fit, taps whose w misses it by more than
// OUTLIER are dropped and the plane fitted again, so at a crease the normal
// follows the side the centre lies on. Fewer than MIN_TAPS usable taps, a
// degenerate fit, background: normal 0.
//
// The linear depth this pass publishes is the fitted plane's at the pixel
// (dc / A) where there is a fit, so the shading passes see the sampled
// surface rather than its terraces; elsewhere the splat's own depth.
//
// The arithmetic is in units of the centre's depth (w = 1 there), so it is
// scale-free: the same numbers at 5 cm and at 10,000 km.

// `Frame` (FrameUniform) comes from frame.wgsl, prepended at compile time.

// A depth step larger than this fraction of the depth is an edge, not a slope.
const DISCONTINUITY: f32 = 0.1;
// Taps every STRIDE pixels, RADIUS taps each way: a 7×7-pixel window, of
// which the fit takes the checkerboard (i + j even: 25 of the 49). Every row
// and every column of the window has taps, so unlike a stride of 2 (which
// aliases with terraces two pixels tall: even rows would fit the terraces'
// tops, odd rows their feet) no row parity is left out; and on a CPU adapter
// each tap is a gather over the SIMD lanes, whatever memory it reads
// (workgroup memory included), so the taps are what the pass costs.
const STRIDE: i32 = 1;
const RADIUS: i32 = 3;
// A tap further than this from the first fit (in w, relative inverse depth) is another surface.
const OUTLIER: f32 = 0.05;
// A fit needs at least this many taps (the centre counts).
const MIN_TAPS: f32 = 6.0;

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

// The workgroup's 16×16 pixels and their RADIUS margin, loaded once: each
// invocation reads about 2 depths from the texture instead of 49 twice (a
// CPU adapter pays for every texture access with a per-lane address).
const GROUP: i32 = 16;
const SIDE: i32 = GROUP + 2 * RADIUS * STRIDE;
// 1 / view distance (0 for no point): a tap's w = dc / d is then one
// product, and the discontinuity test a range of w.
var<workgroup> tile: array<f32, SIDE * SIDE>;
// |d − dc| ≤ DISCONTINUITY · dc as a range of w = dc / d.
const W_MIN: f32 = 1.0 / (1.0 + DISCONTINUITY);
const W_MAX: f32 = 1.0 / (1.0 - DISCONTINUITY);

// The least-squares fit w = A + B·dx + C·dy over the usable taps around the
// tile position `t` (dx, dy in taps); with `first.n` > 0 only taps within
// OUTLIER of that fit count. n = 0 when the fit is degenerate; `ssr` is the
// sum of squared residuals, so a caller can tell when no tap can be an outlier.
struct Fit {
    a: f32,
    b: f32,
    c: f32,
    n: f32,
    ssr: f32,
};

fn fit(t: vec2<i32>, dc: f32, first: Fit) -> Fit {
    let none = Fit(0.0, 0.0, 0.0, 0.0, 0.0);
    // Sums of 1, dx, dy, dx², dx·dy, dy², w, w·dx, w·dy, w².
    var n = 0.0;
    var sx = 0.0;
    var sy = 0.0;
    var sxx = 0.0;
    var sxy = 0.0;
    var syy = 0.0;
    var sw = 0.0;
    var swx = 0.0;
    var swy = 0.0;
    var sww = 0.0;
    for (var j = -RADIUS; j <= RADIUS; j++) {
        // The window's checkerboard: (i + j) even.
        for (var i = -RADIUS + ((RADIUS + j) & 1); i <= RADIUS; i += 2) {
            let w = dc * tile[(t.y + j * STRIDE) * SIDE + t.x + i * STRIDE];
            if !(w >= W_MIN && w <= W_MAX) {
                continue;
            }
            let x = f32(i);
            let y = f32(j);
            if first.n > 0.0 && abs(w - (first.a + first.b * x + first.c * y)) > OUTLIER {
                continue;
            }
            n += 1.0;
            sx += x;
            sy += y;
            sxx += x * x;
            sxy += x * y;
            syy += y * y;
            sw += w;
            swx += w * x;
            swy += w * y;
            sww += w * w;
        }
    }
    if n < MIN_TAPS {
        return none;
    }
    // Cramer's rule on the 3×3 normal equations.
    let det = n * (sxx * syy - sxy * sxy) - sx * (sx * syy - sxy * sy) + sy * (sx * sxy - sxx * sy);
    if abs(det) < 1e-3 * n * n * n {
        return none;
    }
    let a = (sw * (sxx * syy - sxy * sxy) - sx * (swx * syy - sxy * swy) + sy * (swx * sxy - sxx * swy)) / det;
    let b = (n * (swx * syy - swy * sxy) - sw * (sx * syy - sxy * sy) + sy * (sx * swy - swx * sy)) / det;
    let c = (n * (sxx * swy - sxy * swx) - sx * (sx * swy - swx * sy) + sw * (sx * sxy - sxx * sy)) / det;
    // At the least-squares solution Σr² = Σw² − A·Σw − B·Σw·dx − C·Σw·dy.
    return Fit(a, b, c, n, max(sww - a * sw - b * swx - c * swy, 0.0));
}

// No shading reads normals: the splat's depth alone, normal 0, no fit. Its
// own entry point, not a uniform branch of `main`: as a branch that returned
// before the fit, lavapipe took about 55 ms longer for the empty 1280×720
// frame (a small shader returning before its barrier pays only about 4 ms,
// tools/adapter_costs.rs; the rest is running this large shader at all).
@compute @workgroup_size(16, 16)
fn publish_main(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x < frame.width && id.y < frame.height {
        let c = vec2<i32>(id.xy);
        textureStore(normals, c, vec4<f32>(0.0));
        textureStore(linear_depth, c, vec4<f32>(depth_at(c), 0.0, 0.0, 0.0));
    }
}

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) id: vec3<u32>, @builtin(local_invocation_index) li: u32,
        @builtin(workgroup_id) group: vec3<u32>) {
    let origin = vec2<i32>(group.xy) * GROUP - vec2<i32>(RADIUS * STRIDE);
    for (var k = li; k < u32(SIDE * SIDE); k += u32(GROUP * GROUP)) {
        let d = depth_at(origin + vec2<i32>(i32(k) % SIDE, i32(k) / SIDE));
        tile[k] = select(0.0, 1.0 / d, d > 0.0);
    }
    workgroupBarrier();
    if id.x >= frame.width || id.y >= frame.height {
        return;
    }
    let c = vec2<i32>(id.xy);
    let t = c - origin;
    // From the texture, not the tile: the published depth stays the splat's bits.
    let dc = depth_at(c);
    var n = vec3<f32>(0.0);
    // The published depth: the fitted plane's at the pixel where there is a
    // fit (the surface the splats sample, without their terraces), else the splat's.
    var depth = dc;
    if dc > 0.0 {
        var f = fit(t, dc, Fit(0.0, 0.0, 0.0, 0.0, 0.0));
        // Refit without the outliers, unless there can be none: every
        // residual is at most √Σr², so under half of OUTLIER (a margin for
        // f32's rounding of Σr²) the refit would take the same taps and
        // give the same plane.
        if f.n > 0.0 && f.ssr >= 0.25 * OUTLIER * OUTLIER {
            f = fit(t, dc, f);
        }
        if f.n > 0.0 {
            // w = A + B·dx + C·dy with dx = STRIDE px; in ndc, x_ndc grows by
            // 2/width a pixel and y_ndc falls by 2/height: w = α + β·x_ndc + γ·y_ndc.
            let beta = f.b * f32(frame.width) / (2.0 * f32(STRIDE));
            let gamma = -f.c * f32(frame.height) / (2.0 * f32(STRIDE));
            let centre = view_position(c, 1.0);
            let ndc = vec2<f32>(centre.x / (frame.tan_half_fov * frame.aspect), centre.y / frame.tan_half_fov);
            let alpha = f.a - beta * ndc.x - gamma * ndc.y;
            // n·p = k with p = (x_ndc·t·a, y_ndc·t, −1)·z gives k/z = n·ray:
            // n ∝ (β / (t·a), γ / t, −α).
            let m = vec3<f32>(beta / (frame.tan_half_fov * frame.aspect), gamma / frame.tan_half_fov, -alpha);
            let len2 = dot(m, m);
            if f.a > 1.0 - DISCONTINUITY && f.a < 1.0 + DISCONTINUITY {
                depth = dc / f.a;
            }
            if len2 > 0.0 {
                n = m * inverseSqrt(len2);
                // Towards the eye: the eye is at the origin, the point at `centre`.
                if dot(n, centre) > 0.0 {
                    n = -n;
                }
            }
        }
    }
    textureStore(normals, c, vec4<f32>(n, 0.0));
    textureStore(linear_depth, c, vec4<f32>(depth, 0.0, 0.0, 0.0));
}
