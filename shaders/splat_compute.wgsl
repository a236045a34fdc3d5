// Splat pass, compute path: a software rasterizer for points of about a pixel
// (Schütz, Kerbl, Wimmer 2021, "Rendering Point Clouds with Compute Shaders
// and Vertex Order Optimization"), in its portable 32-bit form.
//
// One thread per point projects it to one pixel. The depth is reverse-Z, a
// positive float in (0, 1] where larger is closer, and positive floats order
// like their bit patterns as u32: so
//   depth_main:  atomicMax(depth_bits[pixel], bits(depth))   keeps the closest,
//   color_main:  a second dispatch over the same points writes the colour of
//                the point whose depth equals the winner (atomicMax on ties,
//                so the result does not depend on thread order).
// 64-bit atomics (depth and colour in one word) are not portable in wgpu.
// The resolve pass (splat_resolve.wgsl) then writes the G-buffer.
//
// Workgroups are 256 threads; big nodes use a 2-D grid of workgroups
// (`draw.groups_x` wide) since a dimension holds at most 65535.

// Mirrors `FrameUniform` in src/render/gpu.rs (128 bytes).
struct Frame {
    clip_from_eye_relative: mat4x4<f32>,
    viewport: vec2<f32>,
    inv_viewport: vec2<f32>,
    proj_scale: f32,
    tan_half_fov: f32,
    aspect: f32,
    near: f32,
    point_size: f32,
    min_point_px: f32,
    max_point_px: f32,
    width: u32,
    height: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
};

// Mirrors `DrawUniform` in src/render/gpu.rs (32 bytes).
struct Draw {
    eye_from_node: vec3<f32>,
    spacing: f32,
    point_count: u32,
    groups_x: u32,
    _pad0: u32,
    _pad1: u32,
};

// Mirrors `PointVertex` in src/render/gpu.rs (16 bytes).
struct PointVertex {
    position: vec3<f32>,
    color: u32,
};

const WORKGROUP: u32 = 256u;
const CULLED: u32 = 0xffffffffu;
// Depths below this (points beyond near × 1e30) are dropped, so that the
// resolve's near / depth stays finite.
const MIN_DEPTH: f32 = 1e-30;

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(1) var<uniform> draw: Draw;
@group(1) @binding(0) var<storage, read> points: array<PointVertex>;
@group(2) @binding(0) var<storage, read_write> depth_bits: array<atomic<u32>>;
@group(2) @binding(1) var<storage, read_write> colors: array<atomic<u32>>;

fn point_index(wg: vec3<u32>, local: u32) -> u32 {
    return (wg.y * draw.groups_x + wg.x) * WORKGROUP + local;
}

// (pixel index, depth bits) of point i, or (CULLED, 0).
fn project(i: u32) -> vec2<u32> {
    let clip = frame.clip_from_eye_relative * vec4<f32>(draw.eye_from_node + points[i].position, 1.0);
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
    let i = point_index(wg, local);
    if i >= draw.point_count {
        return;
    }
    let hit = project(i);
    if hit.x == CULLED {
        return;
    }
    // Most points lose: a plain load first saves most of the atomic traffic.
    if atomicLoad(&depth_bits[hit.x]) < hit.y {
        atomicMax(&depth_bits[hit.x], hit.y);
    }
}

@compute @workgroup_size(256)
fn color_main(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_index) local: u32) {
    let i = point_index(wg, local);
    if i >= draw.point_count {
        return;
    }
    let hit = project(i);
    if hit.x == CULLED {
        return;
    }
    if atomicLoad(&depth_bits[hit.x]) == hit.y {
        atomicMax(&colors[hit.x], points[i].color);
    }
}
