// Screen-space hole filling on the splatted G-buffer (src/render/fill.rs says
// why this rule). Reads copies of the unfilled colour and linear depth bits,
// so every invocation sees the unfilled input, and writes the pixels it fills
// into the G-buffer; every other pixel is left as it is.
//
// A background pixel (no point) is filled when covered pixels of its
// (2 RADIUS + 1)² window enclose it: of the 8 sectors of 45° around it, no two
// neighbouring ones are empty. Beside a straight or convex edge (the sky above
// a horizon, a scan shadow wider than the window) half the sectors are empty,
// so real gaps stay open and silhouettes do not grow.
//
// It takes its depth and colour from the FARTHEST surface in the window: the
// covered pixels whose depth lies within BAND (relative) of the window's
// largest depth, averaged with weights 1 / distance². A hole beside a nearer
// edge therefore gets the surface behind, never the nearer one's colour.

// `Frame` (FrameUniform) comes from frame.wgsl, prepended at compile time.

// Half the window: 4 px is the 9×9 closing of the hole metric (render/holes.rs).
const RADIUS: i32 = 4;
// Depths within this fraction of the window's farthest are one surface: wider
// than the depth change across the window of ground seen at ~15° (≈ 2 %),
// narrower than most silhouettes.
const BAND: f32 = 0.05;

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(1) var color_in: texture_2d<f32>;
@group(0) @binding(2) var depth_bits_in: texture_2d<u32>;
@group(0) @binding(3) var color_out: texture_storage_2d<rgba8unorm, write>;
@group(0) @binding(4) var depth_bits_out: texture_storage_2d<r32uint, write>;

// The view distance at p; 0 outside the target, for no point, and for
// anything not a positive finite float (NaN fails both comparisons).
fn depth_at(p: vec2<i32>) -> f32 {
    if p.x < 0 || p.y < 0 || p.x >= i32(frame.width) || p.y >= i32(frame.height) {
        return 0.0;
    }
    let d = bitcast<f32>(textureLoad(depth_bits_in, p, 0).x);
    return select(0.0, d, d > 0.0 && d <= 3.0e38);
}

// Which of the 8 sectors of 45° the offset d (not 0) points into: the
// half-open octants counted around from +x (integer compares, no atan2; the
// window loops give every invocation the same offset, so the branches are
// uniform).
fn sector(d: vec2<i32>) -> u32 {
    if d.x > 0 && d.y >= 0 {
        return select(1u, 0u, d.x > d.y);
    }
    if d.x <= 0 && d.y > 0 {
        return select(3u, 2u, d.y > -d.x);
    }
    if d.x < 0 && d.y <= 0 {
        return select(5u, 4u, -d.x > -d.y);
    }
    return select(7u, 6u, -d.y > d.x);
}

// The workgroup's 16×16 pixels and their RADIUS margin: each invocation
// loads about 2 depths once instead of 81.
const GROUP: i32 = 16;
const SIDE: i32 = GROUP + 2 * RADIUS;
const PIXELS: u32 = u32(GROUP * GROUP);
var<workgroup> tile: array<f32, SIDE * SIDE>;
// How many invocations loaded a covered pixel: a group with none (open sky)
// has nothing to fill. One atomic an invocation at most, not one a pixel
// (atomics are what a CPU adapter pays for).
var<workgroup> covered: atomic<u32>;
// The group's background pixels (local indices), packed: the window loops
// below then run on as many invocations as there are holes to look at, the
// first ones, instead of on every SIMD batch that holds one (a CPU adapter
// runs a loop for a batch as long as any of its lanes needs it).
var<workgroup> background: array<u32, PIXELS>;
var<workgroup> background_count: atomic<u32>;

@compute @workgroup_size(16, 16)
fn main(@builtin(local_invocation_index) li: u32, @builtin(workgroup_id) group: vec3<u32>) {
    let origin = vec2<i32>(group.xy) * GROUP - vec2<i32>(RADIUS);
    var any_covered = false;
    for (var k = li; k < u32(SIDE * SIDE); k += PIXELS) {
        let d = depth_at(origin + vec2<i32>(i32(k) % SIDE, i32(k) / SIDE));
        tile[k] = d;
        any_covered = any_covered || d > 0.0;
    }
    if any_covered {
        atomicAdd(&covered, 1u);
    }
    // A uniform load waits for the whole tile (its barrier) and gives every
    // invocation the group's total.
    if workgroupUniformLoad(&covered) == 0u {
        return;
    }
    // This invocation's own pixel (row-major in the group) joins the list if it is background.
    let own = vec2<i32>(i32(li) % GROUP, i32(li) / GROUP);
    let own_pixel = origin + vec2<i32>(RADIUS) + own;
    let on_target = own_pixel.x < i32(frame.width) && own_pixel.y < i32(frame.height);
    if on_target && tile[(own.y + RADIUS) * SIDE + own.x + RADIUS] <= 0.0 {
        background[atomicAdd(&background_count, 1u)] = li;
    }
    let holes = workgroupUniformLoad(&background_count);
    if li >= holes {
        return;
    }
    let at = background[li];
    let local = vec2<i32>(i32(at) % GROUP, i32(at) / GROUP) + vec2<i32>(RADIUS);
    let c = origin + local;
    // Which sectors hold a covered pixel, and the farthest depth among them.
    var sectors = 0u;
    var farthest = 0.0;
    for (var dy = -RADIUS; dy <= RADIUS; dy++) {
        for (var dx = -RADIUS; dx <= RADIUS; dx++) {
            let d = tile[(local.y + dy) * SIDE + local.x + dx];
            if d > 0.0 {
                sectors |= 1u << sector(vec2<i32>(dx, dy));
                farthest = max(farthest, d);
            }
        }
    }
    let empty = ~sectors & 0xffu;
    let enclosed = (empty & ((empty >> 1u) | (empty << 7u)) & 0xffu) == 0u;
    if !enclosed {
        return;
    }
    // The farthest surface, weighted by 1 / distance².
    let floor_depth = farthest * (1.0 - BAND);
    var weight = 0.0;
    var depth_sum = 0.0;
    var colour_sum = vec4<f32>(0.0);
    for (var dy = -RADIUS; dy <= RADIUS; dy++) {
        for (var dx = -RADIUS; dx <= RADIUS; dx++) {
            let d = tile[(local.y + dy) * SIDE + local.x + dx];
            if d > 0.0 && d >= floor_depth {
                let w = 1.0 / f32(dx * dx + dy * dy);
                weight += w;
                // In units of the farthest depth, so no sum overflows near f32's maximum.
                depth_sum += w * (d / farthest);
                colour_sum += w * textureLoad(color_in, c + vec2<i32>(dx, dy), 0);
            }
        }
    }
    // weight > 0: the farthest pixel itself is in the band.
    let depth = min(depth_sum / weight, 1.0) * farthest;
    textureStore(color_out, c, colour_sum / weight);
    textureStore(depth_bits_out, c, vec4<u32>(bitcast<u32>(depth), 0u, 0u, 0u));
}
