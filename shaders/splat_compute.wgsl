// Splat pass, compute path: a software rasterizer of round, adaptive splats
// (Schütz, Kerbl, Wimmer 2021, "Rendering Point Clouds with Compute Shaders
// and Vertex Order Optimization"), in its portable 32-bit form.
//
// Footprint: each point covers the pixels of a splat sized as the quad path
// sizes them (splat_quad.wgsl): diameter point_size × spacing × proj_scale /
// view distance, clamped to [min_point_px, max_point_px], where spacing is
// that of the deepest level drawn at the point's place: the point walks the
// frame's tree of drawn nodes (`lods`) from its node down through the drawn
// children whose octant holds it, and takes the last one's spacing (Potree's
// per-point adaptive size; no seams where nodes of different levels meet).
// The pixels whose
// centres lie in the disc of that radius around the projected centre (and in
// its square, for splats under √2 px, as the quads keep), never fewer than
// the pixel under the centre. The depth is the centre's over the whole
// splat, as for the quads. A thread walks its footprint row by row, each row
// only over its covered span, so no iteration is masked off (on a CPU
// adapter every storage access with a per-thread address is a loop over the
// SIMD lanes, taken or not).
//
// The depth is reverse-Z, a positive float in (0, 1] where larger is closer,
// and positive floats order like their bit patterns as u32: so
//   depth_main:  atomicMax(depth_bits[pixel], bits(depth)) over the
//                footprint keeps the closest;
//   color_main:  a second dispatch projects every point again (the same
//                code, so the same footprint and depth) and, per footprint
//                pixel whose nearest depth z0 it reaches,
//                - blend on: adds r, g, b and 1 to the pixel's sums, if its
//                  view distance is at most (1 + blend_epsilon) × the
//                  nearest's (z × (1 + ε) ≥ z0, since distance = near / z),
//                  in two words (see `blend_add`);
//                - blend off: atomicMax of its colour, if its depth is the
//                  nearest (within 4 ulps: two pipelines may round the same
//                  expression apart), so ties are deterministic.
// 64-bit atomics (depth and colour in one word) are not portable in wgpu.
// The resolve pass (splat_resolve.wgsl) then writes the G-buffer.
//
// Points live in a few large pool buffers (src/render/node.rs); a frame
// draws each pool buffer with one dispatch per pass, whatever the number of
// nodes. The CPU splits every drawn node range into tasks of up to 4 × 256
// points (one workgroup each, 4 points a thread: `Task`, its first point and
// its entry in the node table `NodeDraw`, which holds eye_from_node, the
// range's end and its node's entry in `lods`), so a thread finds its point
// and node without a search. Dispatches of more than 65535 workgroups use a
// 2-D grid (`dispatch.groups_x` wide).

// `Frame` (FrameUniform) comes from frame.wgsl, prepended at compile time.

// Mirrors `DispatchUniform` in src/render/shader_structs.rs (16 bytes).
struct Dispatch {
    task_base: u32,
    task_count: u32,
    groups_x: u32,
    // 1: `radii` has a slot for each point of the frame's tasks.
    cached: u32,
};

// Mirrors `SplatTask` in src/render/shader_structs.rs (8 bytes).
struct Task {
    first: u32,
    draw: u32,
};

// Mirrors `NodeDraw` in src/render/shader_structs.rs (32 bytes).
struct NodeDraw {
    eye_from_node: vec3<f32>,
    end: u32,
    lod: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
};


// Mirrors `PointVertex` in src/render/shader_structs.rs (16 bytes).
struct PointVertex {
    position: vec3<f32>,
    color: u32,
};

const WORKGROUP: u32 = 256u;
// Points per thread and task: a task covers TASK_STEPS × WORKGROUP points
// (`POINTS_PER_TASK` in src/render/splat_compute.rs).
const TASK_STEPS: u32 = 4u;
// Depths below this (points beyond near × 1e30) are dropped, so that the
// resolve's near / depth stays finite.
const MIN_DEPTH: f32 = 1e-30;
// Blend off: how many ulps apart two passes' depths of one point may be.
const TIE_ULPS: u32 = 4u;
// `splat`'s `cached` when no radius is known (a splat's radius is at least 0.5).
const NO_RADIUS: f32 = 0.0;

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(1) var<uniform> dispatch: Dispatch;
@group(0) @binding(2) var<storage, read> tasks: array<Task>;
@group(0) @binding(3) var<storage, read> draws: array<NodeDraw>;
@group(0) @binding(4) var<storage, read> lods: array<LodNode>;
// Per point slot of the frame's tasks (task × TASK_STEPS × WORKGROUP + its
// place in the task), the splat radius the depth pass found (negative:
// culled), so that the colour pass projects the point again but does not walk
// the LOD tree again: the walk was a third of a pass on a CPU adapter.
@group(0) @binding(5) var<storage, read_write> radii: array<f32>;
@group(1) @binding(0) var<storage, read> points: array<PointVertex>;
// Each point's tag word (class, returns), read only where the frame filters by them.
@group(1) @binding(1) var<storage, read> tags: array<u32>;
// Depth pass: the nearest depth bits per pixel.
@group(2) @binding(0) var<storage, read_write> depth_bits: array<atomic<u32>>;
// Colour pass, blend off: the nearest point's colour per pixel.
@group(2) @binding(1) var<storage, read_write> colors: array<atomic<u32>>;
// The same buffer as depth_bits, bound read-only for the colour pass (which
// only reads the winners): a plain load, where an atomic one costs more.
@group(2) @binding(2) var<storage, read> depth_winners: array<u32>;
// Colour pass, blend on: per pixel the sums of r, g, b (0–255 each) and the
// number of points added, in two words: r | g << 16 and count | b << 16.
@group(2) @binding(3) var<storage, read_write> sums: array<atomic<u32>>;

// At most this many points blend into a pixel: 256 × 255 fits a 16-bit sum.
// More reach a pixel only where a far, dense node packs hundreds of points
// within 1 % of one depth into it (or a merged scan repeats one point); the
// first BLEND_MAX to arrive are averaged, so there, and only there, the colour
// depends on the order in which the GPU runs the points.
const BLEND_MAX: u32 = 256u;

// Adds one point's colour to a pixel's sums. The count word (count | b << 16)
// is claimed with a compare-exchange that never takes the count past
// BLEND_MAX: a full pixel's word is never written again, so the count cannot
// wrap (it did with a plain add every 65,536 points, letting hundreds more
// into the sums and carrying into b), and only the points that claimed a slot
// add to the r | g word. An uncontended claim is one load and one exchange,
// the cost of the add it replaces.
fn blend_add(pixel: u32, rgb: vec3<u32>) {
    let word = 2u * pixel + 1u;
    var seen = atomicLoad(&sums[word]);
    loop {
        if (seen & 0xffffu) >= BLEND_MAX {
            return;
        }
        let claim = atomicCompareExchangeWeak(&sums[word], seen, seen + (1u | (rgb.z << 16u)));
        if claim.exchanged {
            break;
        }
        seen = claim.old_value;
    }
    atomicAdd(&sums[2u * pixel], rgb.x | (rgb.y << 16u));
}

// A workgroup's task: the node range's eye_from_node and LOD node and the
// points [first, end) it covers, TASK_STEPS × 256 at most (this thread takes
// first + local, first + local + 256, ...); empty past the dispatch's tasks.
struct Job {
    first: u32,
    end: u32,
    eye_from_node: vec3<f32>,
    lod: u32,
    // The radius cache's slot of the task's first point.
    slot: u32,
};

fn job(wg: vec3<u32>) -> Job {
    let t = wg.y * dispatch.groups_x + wg.x;
    if t >= dispatch.task_count {
        return Job(0u, 0u, vec3<f32>(0.0), 0u, 0u);
    }
    let task = tasks[dispatch.task_base + t];
    let draw = draws[task.draw];
    let slot = (dispatch.task_base + t) * TASK_STEPS * WORKGROUP;
    return Job(task.first, min(draw.end, task.first + TASK_STEPS * WORKGROUP), draw.eye_from_node, draw.lod, slot);
}


// One point's splat on screen: the projected centre (pixels), its radius
// (pixels; negative: culled) and depth (reverse-Z).
struct Splat {
    centre: vec2<f32>,
    radius: f32,
    depth: f32,
};

// Whether the frame's filter keeps point `index` at eye-relative `p`; its tag
// word is read only where a class or return rule needs it.
fn point_kept(p: vec3<f32>, index: u32) -> bool {
    if frame.filter_bits == 0u {
        return true;
    }
    var tag = 0u;
    if (frame.filter_bits & (FILTER_CLASSES | FILTER_RETURNS)) != 0u {
        tag = tags[index];
    }
    return frame_keeps(p, tag);
}

// The splat of a point whose radius `cached` holds (negative: culled), or,
// with `cached` NO_RADIUS, whose radius comes from the size rule: the same
// arithmetic either way, so both passes cover the same pixels.
fn splat(position: vec3<f32>, index: u32, eye_from_node: vec3<f32>, lod: u32, cached: f32) -> Splat {
    let culled = Splat(vec2<f32>(0.0), -1.0, 0.0);
    if cached < 0.0 {
        return culled;
    }
    let p = eye_from_node + position;
    // A cached radius belongs to a point the filter kept.
    if cached == NO_RADIUS && !point_kept(p, index) {
        return culled;
    }
    let clip = frame.clip_from_eye_relative * vec4<f32>(p, 1.0);
    if !(clip.w >= frame.near) {
        return culled;
    }
    let ndc = clip.xyz / clip.w;
    if !(ndc.z >= MIN_DEPTH && ndc.z <= 1.0) {
        return culled;
    }
    var radius = cached;
    if cached == NO_RADIUS {
        // The size rule both paths share (splat_lod.wgsl), as a radius.
        radius = splat_radius_px(p, lod, clip.w);
    }
    let centre = ndc_to_pixel(ndc.xy);
    // Off screen by more than its radius (or not a number): nothing to cover.
    if !(centre.x + radius >= 0.0 && centre.x - radius < frame.viewport.x
        && centre.y + radius >= 0.0 && centre.y - radius < frame.viewport.y) {
        return culled;
    }
    return Splat(centre, radius, ndc.z);
}

// The first and last (inclusive) pixel whose centre lies in the half-open
// interval (c − h, c + h], clamped to [0, size − 1]; first > last if none.
// A splat of 1 px (h = 0.5) covers exactly the pixel under its centre.
fn span(c: f32, h: f32, size: u32) -> vec2<i32> {
    let first = max(i32(floor(c - h - 0.5)) + 1, 0);
    let last = min(i32(floor(c + h - 0.5)), i32(size) - 1);
    return vec2<i32>(first, last);
}

// The covered rows of a splat.
fn rows(s: Splat) -> vec2<i32> {
    return span(s.centre.y, s.radius, frame.height);
}

// The covered pixels of row `y` of a splat (splat_lod.wgsl's `row_half_width`).
fn row_span(s: Splat, y: i32) -> vec2<i32> {
    return span(s.centre.x, row_half_width(f32(y) + 0.5 - s.centre.y, s.radius), frame.width);
}

@compute @workgroup_size(256)
fn depth_main(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) local: u32) {
    let j = job(wg);
    let cache = dispatch.cached != 0u;
    for (var i = j.first + local; i < j.end; i += WORKGROUP) {
        let point = points[i];
        let s = splat(point.position, i, j.eye_from_node, j.lod, NO_RADIUS);
        if cache {
            radii[j.slot + i - j.first] = s.radius;
        }
        if s.radius < 0.0 {
            continue;
        }
        let bits = bitcast<u32>(s.depth);
        let ys = rows(s);
        for (var y = ys.x; y <= ys.y; y++) {
            let xs = row_span(s, y);
            let row = u32(y) * frame.width;
            for (var x = xs.x; x <= xs.y; x++) {
                // A load first: where a nearer point is already in (most of
                // an overdrawn footprint), no locked read-modify-write.
                let pixel = row + u32(x);
                if atomicLoad(&depth_bits[pixel]) < bits {
                    atomicMax(&depth_bits[pixel], bits);
                }
            }
        }
    }
}

@compute @workgroup_size(256)
fn color_main(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) local: u32) {
    let j = job(wg);
    let blend = frame.blend != 0u;
    let cache = dispatch.cached != 0u;
    for (var i = j.first + local; i < j.end; i += WORKGROUP) {
        let point = points[i];
        var cached = NO_RADIUS;
        if cache {
            cached = radii[j.slot + i - j.first];
        }
        let s = splat(point.position, i, j.eye_from_node, j.lod, cached);
        if s.radius < 0.0 {
            continue;
        }
        // The largest nearest depth this point still counts for.
        var reach = bitcast<u32>(s.depth) + TIE_ULPS;
        if blend {
            reach = max(bitcast<u32>(s.depth * (1.0 + frame.blend_epsilon)), reach);
        }
        let rgb = vec3<u32>(point.color & 0xffu, (point.color >> 8u) & 0xffu, (point.color >> 16u) & 0xffu);
        let ys = rows(s);
        for (var y = ys.x; y <= ys.y; y++) {
            let xs = row_span(s, y);
            let row = u32(y) * frame.width;
            for (var x = xs.x; x <= xs.y; x++) {
                let pixel = row + u32(x);
                if depth_winners[pixel] > reach {
                    continue;
                }
                if blend {
                    blend_add(pixel, rgb);
                } else {
                    atomicMax(&colors[pixel], point.color);
                }
            }
        }
    }
}
