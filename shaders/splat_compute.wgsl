// Splat pass, compute path: a software rasterizer for points of about a pixel
// (Schütz, Kerbl, Wimmer 2021, "Rendering Point Clouds with Compute Shaders
// and Vertex Order Optimization"), in its portable 32-bit form.
//
// One thread per point projects it to one pixel. The depth is reverse-Z, a
// positive float in (0, 1] where larger is closer, and positive floats order
// like their bit patterns as u32: so
//   depth_main:  atomicMax(depth_bits[pixel], bits(depth))   keeps the closest,
//                and writes each point's verdict to its hint slot: (pixel,
//                depth bits, colour) if the point was at least as close as
//                the pixel's depth when it got there, else CULLED. A point
//                that loses then can never win (depths only grow), so the
//                final winner and every point tied with it are candidates.
//   color_main:  a second dispatch over the hint slots alone (no positions,
//                no node table): a candidate whose depth equals the final
//                winner writes its colour (atomicMax on ties, so the result
//                does not depend on thread order). It reads the winners
//                through a read-only binding. No point is projected twice.
// 64-bit atomics (depth and colour in one word) are not portable in wgpu.
// The resolve pass (splat_resolve.wgsl) then writes the G-buffer.
//
// Why this shape: on a CPU adapter (llvmpipe) every storage-buffer access
// with a per-thread address is a loop over the SIMD lanes, and it runs
// whether or not a lane takes the branch around it; so each pass makes as
// few such accesses as it can (one load and one atomic a point in the depth
// pass, no separate "is it closer" load first; the hint carries the colour
// so that the colour pass does not read the points at all).
//
// Points live in a few large pool buffers (src/render/node.rs); a frame
// draws each pool buffer with one dispatch per pass, whatever the number of
// nodes. The CPU splits every drawn node range into tasks of up to 4 × 256
// points (one workgroup each, 4 points a thread: `Task`, its first point,
// its first hint slot and its entry in the node table `NodeDraw`, which
// holds eye_from_node and the range's end), so a thread finds its point and
// node without a search. Dispatches of more than 65535 workgroups use a 2-D
// grid (`dispatch.groups_x` wide).

// `Frame` (FrameUniform) comes from frame.wgsl, prepended at compile time.

// Mirrors `DispatchUniform` in src/render/gpu.rs (16 bytes).
struct Dispatch {
    task_base: u32,
    task_count: u32,
    groups_x: u32,
    // Points (and hint slots) of the dispatch.
    points: u32,
};

// Mirrors `SplatTask` in src/render/gpu.rs (12 bytes).
struct Task {
    first: u32,
    draw: u32,
    slot: u32,
};

// Mirrors `NodeDraw` in src/render/gpu.rs (16 bytes).
struct NodeDraw {
    eye_from_node: vec3<f32>,
    end: u32,
};

// Mirrors `PointVertex` in src/render/gpu.rs (16 bytes).
struct PointVertex {
    position: vec3<f32>,
    color: u32,
};

const WORKGROUP: u32 = 256u;
// Points per thread and task: a task covers TASK_STEPS × WORKGROUP points
// (`POINTS_PER_TASK` in src/render/splat_compute.rs).
const TASK_STEPS: u32 = 4u;
const CULLED: u32 = 0xffffffffu;
// Depths below this (points beyond near × 1e30) are dropped, so that the
// resolve's near / depth stays finite.
const MIN_DEPTH: f32 = 1e-30;

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(1) var<uniform> dispatch: Dispatch;
@group(0) @binding(2) var<storage, read> tasks: array<Task>;
@group(0) @binding(3) var<storage, read> draws: array<NodeDraw>;
@group(1) @binding(0) var<storage, read> points: array<PointVertex>;
@group(2) @binding(0) var<storage, read_write> depth_bits: array<atomic<u32>>;
@group(2) @binding(1) var<storage, read_write> colors: array<atomic<u32>>;
// The same buffer as depth_bits, bound read-only for the colour pass (which
// only reads the winners): a plain load, where an atomic one costs more.
@group(2) @binding(2) var<storage, read> depth_winners: array<u32>;
// Mirrors `HINT_BYTES` in src/render/splat_compute.rs (12 bytes).
struct Hint {
    pixel: u32,
    depth: u32,
    color: u32,
};

// The dispatch's hint slots, one per point: a candidate's (pixel, depth bits,
// colour), or pixel = CULLED. Written by the depth pass, read by the colour pass.
@group(3) @binding(0) var<storage, read_write> hints_out: array<Hint>;
@group(3) @binding(1) var<storage, read> hints: array<Hint>;

// A workgroup's task: the node range's eye_from_node and the points
// [first, end) it covers, TASK_STEPS × 256 at most (this thread takes
// first + local, first + local + 256, ...), whose hints start at `slot`;
// empty past the dispatch's tasks.
struct Job {
    first: u32,
    end: u32,
    slot: u32,
    eye_from_node: vec3<f32>,
};

fn job(wg: vec3<u32>) -> Job {
    let t = wg.y * dispatch.groups_x + wg.x;
    if t >= dispatch.task_count {
        return Job(0u, 0u, 0u, vec3<f32>(0.0));
    }
    let task = tasks[dispatch.task_base + t];
    let draw = draws[task.draw];
    return Job(task.first, min(draw.end, task.first + TASK_STEPS * WORKGROUP), task.slot, draw.eye_from_node);
}

// (pixel index, depth bits) of a point at `position` in its node, or (CULLED, 0).
fn project(position: vec3<f32>, eye_from_node: vec3<f32>) -> vec2<u32> {
    let clip = frame.clip_from_eye_relative * vec4<f32>(eye_from_node + position, 1.0);
    if !(clip.w >= frame.near) {
        return vec2<u32>(CULLED, 0u);
    }
    let ndc = clip.xyz / clip.w;
    let px = (ndc.x * 0.5 + 0.5) * frame.viewport.x;
    let py = (0.5 - ndc.y * 0.5) * frame.viewport.y;
    if !(px >= 0.0 && px < frame.viewport.x && py >= 0.0 && py < frame.viewport.y) {
        return vec2<u32>(CULLED, 0u);
    }
    if !(ndc.z >= MIN_DEPTH && ndc.z <= 1.0) {
        return vec2<u32>(CULLED, 0u);
    }
    let x = min(u32(px), frame.width - 1u);
    let y = min(u32(py), frame.height - 1u);
    return vec2<u32>(y * frame.width + x, bitcast<u32>(ndc.z));
}

@compute @workgroup_size(256)
fn depth_main(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) local: u32) {
    let j = job(wg);
    for (var i = j.first + local; i < j.end; i += WORKGROUP) {
        let point = points[i];
        let hit = project(point.position, j.eye_from_node);
        var hint = Hint(CULLED, 0u, 0u);
        // atomicMax returns the depth before: at most ours means we were the
        // closest so far (ties included, so every point tied with the winner
        // is a candidate).
        if hit.x != CULLED && atomicMax(&depth_bits[hit.x], hit.y) <= hit.y {
            hint = Hint(hit.x, hit.y, point.color);
        }
        hints_out[j.slot + (i - j.first)] = hint;
    }
}

@compute @workgroup_size(256)
fn color_main(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) local: u32) {
    let first = (wg.y * dispatch.groups_x + wg.x) * (TASK_STEPS * WORKGROUP);
    let end = min(dispatch.points, first + TASK_STEPS * WORKGROUP);
    for (var slot = first + local; slot < end; slot += WORKGROUP) {
        let hint = hints[slot];
        if hint.pixel != CULLED && depth_winners[hint.pixel] == hint.depth {
            atomicMax(&colors[hint.pixel], hint.color);
        }
    }
}
