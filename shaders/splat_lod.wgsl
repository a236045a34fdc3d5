// The splat size and footprint rules both splat paths share (splat_quad.wgsl,
// splat_compute.wgsl prepend it): a point takes the spacing of the deepest drawn node that
// holds it (Potree's adaptive size, per point rather than per node), found by
// walking the frame's tree of drawn nodes (`lods`, which the including
// shader binds) from its own node down through the drawn children whose
// octant holds it; its diameter is point_size × that spacing × proj_scale /
// view distance, clamped to [min_point_px, max_point_px] pixels. So where a
// node of one level meets a deeper neighbour, the points on either side of
// the boundary get the size of the level actually drawn there, on both paths.

// Mirrors `LodNode` in src/render/shader_structs.rs (64 bytes): a drawn node's box
// centre (eye-relative), its own level's spacing, 1 / its half extent, and
// per octant (bit 2 = x, 1 = y, 0 = z) the table index of the drawn child
// there, or NO_CHILD.
struct LodNode {
    eye_from_centre: vec3<f32>,
    spacing: f32,
    inv_half_extent: vec3<f32>,
    _pad: u32,
    children: array<u32, 8>,
};

// `NO_CHILD` in src/render/mod.rs.
const NO_CHILD: u32 = 0xffffffffu;
// Set in a draw's `lod` (`LEAF_LOD` in src/render/shader_structs.rs) when its node has
// no drawn child: its points take its own spacing without a walk (most
// points of a frame are in such nodes; the quad path does this per vertex).
const LEAF_LOD: u32 = 0x80000000u;
// A walk down the LOD tree takes at most this many steps (an octree of the
// dataset's 20 levels needs fewer), whatever the table holds.
const MAX_LOD_STEPS: u32 = 24u;

// The spacing of the deepest drawn node that holds the point at `p` (eye-
// relative), walking down from the table entry `lod` (with LEAF_LOD: that
// entry's own).
fn spacing_at(p: vec3<f32>, lod: u32) -> f32 {
    var node = lod & ~LEAF_LOD;
    if node >= arrayLength(&lods) {
        return 0.0;
    }
    if (lod & LEAF_LOD) != 0u {
        return lods[node].spacing;
    }
    // The point's place in the box, in half extents from its centre: a
    // child's box is the half on the point's side, so its coordinates are
    // twice these less that side (±1). A step reads one word (the child's
    // index), not the child's centre: on a CPU adapter every read of a
    // per-point address is a loop over the SIMD lanes.
    var u = (p - lods[node].eye_from_centre) * lods[node].inv_half_extent;
    for (var step = 0u; step < MAX_LOD_STEPS; step++) {
        let side = u > vec3<f32>(0.0);
        let octant = select(0u, 4u, side.x) | select(0u, 2u, side.y) | select(0u, 1u, side.z);
        let child = lods[node].children[octant];
        if child == NO_CHILD || child >= arrayLength(&lods) {
            break;
        }
        node = child;
        u = 2.0 * u - select(vec3<f32>(-1.0), vec3<f32>(1.0), side);
    }
    return lods[node].spacing;
}

// The splat's diameter in pixels at view distance `w` for a point at `p`
// (eye-relative) of LOD table entry `lod`.
fn splat_size_px(p: vec3<f32>, lod: u32, w: f32) -> f32 {
    return clamp(frame.point_size * spacing_at(p, lod) * frame.proj_scale / w, frame.min_point_px, frame.max_point_px);
}

// A footprint's radius never exceeds this, whatever max_point_px says: one
// compute thread's loop stays bounded (π 64² ≈ 13k pixels).
const MAX_RADIUS_PX: f32 = 64.0;
// Splats under √2 px keep their square: the disc is at least this wide.
const MIN_DISC_PX: f32 = 0.7072;

// The splat's radius in pixels, as both paths cover it.
fn splat_radius_px(p: vec3<f32>, lod: u32, w: f32) -> f32 {
    return clamp(0.5 * splat_size_px(p, lod, w), 0.5, MAX_RADIUS_PX);
}

// The pixel position (x right, y down) of a point at `ndc`.
fn ndc_to_pixel(ndc: vec2<f32>) -> vec2<f32> {
    return vec2<f32>((ndc.x * 0.5 + 0.5) * frame.viewport.x, (0.5 - ndc.y * 0.5) * frame.viewport.y);
}

// Half the covered width of a footprint's row whose pixel centres lie `dy`
// from the splat's centre: within the disc of its radius (at least
// MIN_DISC_PX, so small splats keep their square) and within its square.
fn row_half_width(dy: f32, radius: f32) -> f32 {
    let disc = max(radius, MIN_DISC_PX);
    return min(sqrt(max(disc * disc - dy * dy, 0.0)), radius);
}
