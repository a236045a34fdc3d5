// Splat pass, quad path: one instanced, screen-aligned triangle per point.
//
// The points are an instance vertex buffer (`PointVertex`, 16 bytes); the
// three vertices of each instance are the corners of an equilateral
// triangle around the splat. A point's position is f32 relative to its node's
// origin and `draw.eye_from_node` is (node origin − eye), computed in f64 on
// the CPU: every number here is small, so there is no jitter at UTM coordinates.
//
// Size: the rule both paths share (splat_lod.wgsl, prepended): Potree's
// adaptive size with the spacing of the deepest drawn level at the point's
// place, found in the frame's LOD table (`lods`, read in the vertex shader).
//
// Footprint: the fragment shader keeps exactly the pixels the compute path
// covers (splat_compute.wgsl's `rows` and `row_span`: pixel centres within
// the disc of the splat's radius, at least √2 / 2, and within its square,
// each interval half-open the same way), so both paths cover the same
// pixels. One triangle a point, not a two-triangle quad: on a CPU rasterizer
// the quad path is bound by vertices and triangle set-up, not by fragments
// (a point size of 0.3 costs as much as 1.5), and a triangle has three
// vertices and one set-up where a quad strip has four and two.
//
// Output: colour (Rgba8Unorm), the linear depth's bits (R32Uint: the point
// centre's view distance, constant over the splat; normals.wgsl turns it into
// the R32Float linear depth, because GL cannot render to R32Float) and the
// Depth32Float reverse-Z test.

// `Frame` (FrameUniform) comes from frame.wgsl, prepended at compile time.

// Mirrors `DrawUniform` in src/render/shader_structs.rs (16 bytes): the node's entry in `lods`.
struct Draw {
    eye_from_node: vec3<f32>,
    lod: u32,
};

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(1) var<uniform> draw: Draw;
@group(0) @binding(2) var<storage, read> lods: array<LodNode>;

struct VertexIn {
    @builtin(vertex_index) corner: u32,
    @location(0) position: vec3<f32>,
    @location(1) color: u32,
};

// The filtered pipeline's vertex: also the point's tag word (class, returns:
// frame.wgsl's `frame_keeps`), a second instance buffer. A frame without a
// filter draws with `vs_main`, which fetches no tag: on a CPU rasterizer
// every fetched attribute costs the single-threaded vertex stage.
struct FilteredIn {
    @builtin(vertex_index) corner: u32,
    @location(0) position: vec3<f32>,
    @location(1) color: u32,
    @location(2) tag: u32,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    // The splat's centre in pixels (y down, as @builtin(position) in the fragment shader).
    @location(0) @interpolate(flat) centre: vec2<f32>,
    @location(1) @interpolate(flat) color: vec4<f32>,
    @location(2) @interpolate(flat) view_distance: f32,
    @location(3) @interpolate(flat) radius_px: f32,
};

// The corners of an equilateral triangle whose inscribed circle has radius 1.
const CORNERS = array<vec2<f32>, 3>(vec2<f32>(0.0, 2.0), vec2<f32>(-1.7320508, -1.0), vec2<f32>(1.7320508, -1.0));
// Added to the bounding circle's radius (pixels), so that no pixel centre the
// rule keeps lies on a triangle edge, where the rasterizer's snapping decides.
const MARGIN_PX: f32 = 0.05;

@vertex
fn vs_main(in: VertexIn) -> VertexOut {
    return splat_vertex(in.corner, in.position, in.color, true);
}

@vertex
fn vs_filtered(in: FilteredIn) -> VertexOut {
    return splat_vertex(in.corner, in.position, in.color, frame_keeps(draw.eye_from_node + in.position, in.tag));
}

// A corner of a point's triangle; `kept`: the frame's filter keeps the point.
fn splat_vertex(corner_index: u32, position: vec3<f32>, color: u32, kept: bool) -> VertexOut {
    var out: VertexOut;
    let corner = CORNERS[min(corner_index, 2u)];
    let p = draw.eye_from_node + position;
    let clip = frame.clip_from_eye_relative * vec4<f32>(p, 1.0);
    out.centre = vec2<f32>(0.0);
    out.color = unpack4x8unorm(color);
    // Behind the near plane, not a number, or filtered out: a zero-area triangle outside
    // the clip volume (all three corners equal), so nothing is rasterized.
    if !(clip.w >= frame.near) || !kept {
        out.clip = vec4<f32>(-2.0, -2.0, 0.5, 1.0);
        out.view_distance = 0.0;
        out.radius_px = 0.0;
        return out;
    }
    // The compute path's radius and centre (splat_lod.wgsl).
    let radius = splat_radius_px(p, draw.lod, clip.w);
    out.centre = ndc_to_pixel(clip.xy / clip.w);
    // The kept pixels lie within the smaller of the disc and the square's circumcircle.
    let bound = min(max(radius, MIN_DISC_PX), radius * 1.4142136) + MARGIN_PX;
    // A pixel is 2 / viewport in NDC.
    let offset_ndc = corner * bound * 2.0 * frame.inv_viewport;
    out.clip = vec4<f32>(clip.xy + offset_ndc * clip.w, clip.z, clip.w);
    out.view_distance = clip.w;
    out.radius_px = radius;
    return out;
}

struct GBufferOut {
    @location(0) color: vec4<f32>,
    // bitcast<u32>(view distance); 0 (the clear value) is 0.0: no point.
    @location(1) linear_depth_bits: u32,
};

@fragment
fn fs_main(in: VertexOut) -> GBufferOut {
    // The compute path's rule: rows whose centre lies in (c − r, c + r], and
    // in each the pixels whose centre lies in (c − half, c + half].
    let d = in.clip.xy - in.centre;
    let r = in.radius_px;
    let half = row_half_width(d.y, r);
    if !(d.y > -r && d.y <= r && d.x > -half && d.x <= half) {
        discard;
    }
    var out: GBufferOut;
    out.color = in.color;
    out.linear_depth_bits = bitcast<u32>(in.view_distance);
    return out;
}
