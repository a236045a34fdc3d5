// Per-frame constants shared by the splat, resolve and normal passes; the
// renderer prepends this file to each of them (WGSL has no includes).
// Mirrors `FrameUniform` in src/render/shader_structs.rs (208 bytes).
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
    // Compute path: 1 = average every point within blend_epsilon (relative)
    // of a pixel's nearest depth, 0 = the nearest point's colour.
    blend: u32,
    blend_epsilon: f32,
    _pad0: u32,
    // Which points the splat passes draw (`FrameFilter` in src/render/filter.rs):
    // FILTER_CLIP, FILTER_OUTSIDE, FILTER_CLASSES, FILTER_RETURNS bits; 0 draws all.
    filter_bits: u32,
    // The return rule: RETURN_FIRST, RETURN_LAST, RETURN_ONLY, or RETURN_NUMBER + n.
    returns_rule: u32,
    _pad1: vec2<u32>,
    // The clip box, eye-relative (xyz; w unused).
    clip_min: vec4<f32>,
    clip_max: vec4<f32>,
    // Class c is kept where bit c % 32 of word c / 32 is set.
    classes: array<vec4<u32>, 2>,
};

const FILTER_CLIP: u32 = 1u;
const FILTER_OUTSIDE: u32 = 2u;
const FILTER_CLASSES: u32 = 4u;
const FILTER_RETURNS: u32 = 8u;
const RETURN_FIRST: u32 = 0u;
const RETURN_LAST: u32 = 1u;
const RETURN_ONLY: u32 = 2u;
const RETURN_NUMBER: u32 = 3u;
// A point's tag word (`PointTag` in src/render/filter.rs): class in bits 0–7,
// return number in 8–11, number of returns in 12–15; TAG_CLASS and
// TAG_RETURNS say which of them the dataset stores.
const TAG_CLASS: u32 = 0x10000u;
const TAG_RETURNS: u32 = 0x20000u;

// Whether the frame's filter keeps a point at eye-relative `p` with tag word `tag`
// (the CPU twin is `PointFilter::keeps` in src/dataset/filter.rs, in f64).
fn frame_keeps(p: vec3<f32>, tag: u32) -> bool {
    let f = frame.filter_bits;
    if (f & FILTER_CLIP) != 0u {
        let inside = all(p >= frame.clip_min.xyz) && all(p <= frame.clip_max.xyz);
        if inside == ((f & FILTER_OUTSIDE) != 0u) {
            return false;
        }
    }
    if (f & FILTER_CLASSES) != 0u {
        let point_class = tag & 0xffu;
        let word = frame.classes[point_class >> 7u][(point_class >> 5u) & 3u];
        if (tag & TAG_CLASS) == 0u || ((word >> (point_class & 31u)) & 1u) == 0u {
            return false;
        }
    }
    if (f & FILTER_RETURNS) != 0u {
        let number = (tag >> 8u) & 0xfu;
        let returns = (tag >> 12u) & 0xfu;
        let r = frame.returns_rule;
        var keep = false;
        if r == RETURN_FIRST {
            keep = number == 1u;
        } else if r == RETURN_LAST {
            keep = number == returns;
        } else if r == RETURN_ONLY {
            keep = returns == 1u;
        } else {
            keep = number == r - RETURN_NUMBER;
        }
        if (tag & TAG_RETURNS) == 0u || !keep {
            return false;
        }
    }
    return true;
}
