// Screen-space hole filling, the fill pass of both splat paths
// (src/render/fill.rs says why this rule). This file holds the rule, its
// outputs and its entry point; the file that follows it says
// where the unfilled frame is read from (the quad path's copies of its
// G-buffer, fill_gbuffer.wgsl; the compute path's per-pixel winners,
// fill_splats.wgsl) by defining the `frame` binding and
//   fn depth_at(p: vec2<i32>) -> f32        the unfilled view distance at p;
//                                           0 for no point and off the target
//   fn color_at(p: vec2<i32>) -> vec4<f32>  the unfilled colour at a covered p
// Only filled pixels are written, each once, into the G-buffer. Every read is
// of the unfilled input, never of what the pass writes, so the result does
// not depend on the order of the workgroups.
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
//
// Cost on a CPU adapter, where every access whose address differs per
// invocation is a loop over the SIMD lanes: each invocation loads its own
// pixel and about 1.25 of the tile's margin; only the group's background
// pixels, packed into the first invocations, run the window loops; the loops
// are flat (one counter over the window: on these packed invocations, a
// branch a tap, lavapipe ran nested loops at twice the cost).

// `Frame` (FrameUniform) comes from frame.wgsl, prepended at compile time.

// The G-buffer's colour and linear depth bits, written where filled.
@group(0) @binding(4) var color_out: texture_storage_2d<rgba8unorm, write>;
@group(0) @binding(5) var depth_bits_out: texture_storage_2d<r32uint, write>;

// Whether p is a pixel of the target (the margins of edge groups are not).
fn on_frame(p: vec2<i32>) -> bool {
    return p.x >= 0 && p.y >= 0 && p.x < i32(frame.width) && p.y < i32(frame.height);
}

fn write_filled(p: vec2<i32>, color: vec4<f32>, depth: f32) {
    textureStore(color_out, p, color);
    textureStore(depth_bits_out, p, vec4<u32>(bitcast<u32>(depth), 0u, 0u, 0u));
}

// Half the window: 4 px is the 9×9 closing of the hole metric (render/holes.rs).
const RADIUS: i32 = 4;
const WINDOW: i32 = 2 * RADIUS + 1;
// Depths within this fraction of the window's farthest are one surface: wider
// than the depth change across the window of ground seen at ~15° (≈ 2 %),
// narrower than most silhouettes.
const BAND: f32 = 0.05;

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

// The workgroup's 16×16 pixels and their RADIUS margin, as view distances.
const GROUP: i32 = 16;
const SIDE: i32 = GROUP + 2 * RADIUS;
const PIXELS: u32 = u32(GROUP * GROUP);
const MARGIN: u32 = u32(SIDE * SIDE) - PIXELS;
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

// The tile position of margin entry m (0 ≤ m < MARGIN): the RADIUS rows above
// the group, the RADIUS rows below, then the side columns of the rows between.
fn margin_at(m: u32) -> vec2<i32> {
    let band = u32(RADIUS * SIDE);
    if m < band {
        return vec2<i32>(i32(m % u32(SIDE)), i32(m / u32(SIDE)));
    }
    if m < 2u * band {
        let k = m - band;
        return vec2<i32>(i32(k % u32(SIDE)), GROUP + RADIUS + i32(k / u32(SIDE)));
    }
    let k = m - 2u * band;
    let column = i32(k % u32(2 * RADIUS));
    return vec2<i32>(select(column + GROUP, column, column < RADIUS), RADIUS + i32(k / u32(2 * RADIUS)));
}

// The workgroup `group` (16×16 pixels), invocation `li`: one pixel each.
fn fill_group(li: u32, group: vec2<u32>) {
    // Workgroup memory starts undefined (src/render/wgpu_util.rs
    // `compute_pipeline`): the counters start at 0 before anyone counts.
    if li == 0u {
        atomicStore(&covered, 0u);
        atomicStore(&background_count, 0u);
    }
    workgroupBarrier();
    let origin = vec2<i32>(group) * GROUP - vec2<i32>(RADIUS);
    let own = vec2<i32>(i32(li) % GROUP, i32(li) / GROUP) + vec2<i32>(RADIUS);
    let own_pixel = origin + own;
    // This invocation's own pixel, then its share of the margin.
    let own_depth = depth_at(own_pixel);
    tile[own.y * SIDE + own.x] = own_depth;
    var any_covered = own_depth > 0.0;
    for (var m = li; m < MARGIN; m += PIXELS) {
        let q = margin_at(m);
        let d = depth_at(origin + q);
        tile[q.y * SIDE + q.x] = d;
        any_covered = any_covered || d > 0.0;
    }
    if any_covered {
        atomicAdd(&covered, 1u);
    }
    if on_frame(own_pixel) && own_depth <= 0.0 {
        background[atomicAdd(&background_count, 1u)] = li;
    }
    // A uniform load waits for the whole tile (its barrier) and gives every
    // invocation the group's count.
    let holes = workgroupUniformLoad(&background_count);
    if li >= holes || atomicLoad(&covered) == 0u {
        return;
    }
    let at = background[li];
    let local = vec2<i32>(i32(at) % GROUP, i32(at) / GROUP) + vec2<i32>(RADIUS);
    let c = origin + local;
    // Which sectors hold a covered pixel, and the farthest depth among them.
    let corner = (local.y - RADIUS) * SIDE + local.x - RADIUS;
    var sectors = 0u;
    var farthest = 0.0;
    for (var k = 0; k < WINDOW * WINDOW; k++) {
        let d = tile[corner + (k / WINDOW) * SIDE + k % WINDOW];
        if d > 0.0 {
            sectors |= 1u << sector(vec2<i32>(k % WINDOW - RADIUS, k / WINDOW - RADIUS));
            farthest = max(farthest, d);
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
    for (var k = 0; k < WINDOW * WINDOW; k++) {
        let d = tile[corner + (k / WINDOW) * SIDE + k % WINDOW];
        if d > 0.0 && d >= floor_depth {
            let o = vec2<i32>(k % WINDOW - RADIUS, k / WINDOW - RADIUS);
            let w = 1.0 / f32(o.x * o.x + o.y * o.y);
            weight += w;
            // In units of the farthest depth, so no sum overflows near f32's maximum.
            depth_sum += w * (d / farthest);
            colour_sum += w * color_at(c + o);
        }
    }
    // weight > 0: the farthest pixel itself is in the band.
    write_filled(c, colour_sum / weight, min(depth_sum / weight, 1.0) * farthest);
}

@compute @workgroup_size(16, 16)
fn main(@builtin(local_invocation_index) li: u32, @builtin(workgroup_id) group: vec3<u32>) {
    fill_group(li, group.xy);
}
