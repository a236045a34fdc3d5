//! The point filter on the GPU: both splat paths skip the points a
//! [`PointFilter`] drops while they splat, so toggling a class or moving the
//! clip box costs no upload.
//!
//! A point's class and returns travel in a tag word ([`PointTag`]) beside its
//! vertex, in a buffer parallel to the point pool (src/render/node.rs); the
//! box travels eye-relative in f32, like the points. The exact test, in f64
//! world coordinates, is [`PointFilter::keeps`]: what `export`, `pick` and
//! `profile` apply. On the GPU a point within f32 rounding of a box face
//! (well under a millimetre at a kilometre from the eye) may fall either way.

use crate::dataset::{PointFilter, ReturnFilter};
use glam::DVec3;

/// Bits of `Frame.filter` (shaders/frame.wgsl).
const FILTER_CLIP: u32 = 1;
const FILTER_OUTSIDE: u32 = 2;
const FILTER_CLASSES: u32 = 4;
const FILTER_RETURNS: u32 = 8;
/// `Frame.returns_rule`: first, last, only, or `RETURN_NUMBER + n`.
const RETURN_NUMBER: u32 = 3;

/// One point's class and returns as the splat shaders read them.
pub struct PointTag;

impl PointTag {
    /// The dataset stores the point's class (`TAG_CLASS` in shaders/frame.wgsl).
    pub const CLASS: u32 = 0x1_0000;
    /// The dataset stores the point's returns (`TAG_RETURNS`).
    pub const RETURNS: u32 = 0x2_0000;

    /// The tag word of a point: class in bits 0–7, return number in 8–11,
    /// number of returns in 12–15, and which of them are known.
    pub fn word(class: Option<u8>, returns: Option<(u8, u8)>) -> u32 {
        let mut w = 0;
        if let Some(c) = class {
            w |= u32::from(c) | PointTag::CLASS;
        }
        if let Some((n, of)) = returns {
            w |= u32::from(n & 15) << 8 | u32::from(of & 15) << 12 | PointTag::RETURNS;
        }
        w
    }
}

/// The filter fields of the frame uniform.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FrameFilter {
    pub filter: u32,
    pub returns_rule: u32,
    pub clip_min: [f32; 4],
    pub clip_max: [f32; 4],
    pub classes: [[u32; 4]; 2],
}

impl FrameFilter {
    /// `filter` for a frame seen from `eye` (the box made eye-relative in f64, then cast).
    pub fn new(filter: &PointFilter, eye: DVec3) -> FrameFilter {
        let mut f = FrameFilter::default();
        if let Some(b) = filter.clip {
            f.filter |= FILTER_CLIP | if b.outside { FILTER_OUTSIDE } else { 0 };
            let rel = |v: [f64; 3]| {
                let r = (DVec3::from(v) - eye).as_vec3();
                [r.x, r.y, r.z, 0.0]
            };
            (f.clip_min, f.clip_max) = (rel(b.min), rel(b.max));
        }
        if let Some(set) = filter.classes {
            f.filter |= FILTER_CLASSES;
            let w = set.words();
            f.classes = [[w[0], w[1], w[2], w[3]], [w[4], w[5], w[6], w[7]]];
        }
        if let Some(r) = filter.returns {
            f.filter |= FILTER_RETURNS;
            f.returns_rule = match r {
                ReturnFilter::First => 0,
                ReturnFilter::Last => 1,
                ReturnFilter::Only => 2,
                ReturnFilter::Number(n) => RETURN_NUMBER + u32::from(n),
            };
        }
        f
    }

    /// Whether the splat passes read the tag words (a class or return rule is set).
    pub fn reads_tags(&self) -> bool {
        self.filter & (FILTER_CLASSES | FILTER_RETURNS) != 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::{ClassSet, ClipBox};

    #[test]
    fn the_box_goes_eye_relative_and_classes_into_words() {
        let eye = DVec3::new(5e6, 5e6, 100.0);
        let filter = PointFilter {
            clip: Some(ClipBox { min: [5e6 + 1.0, 5e6 - 2.0, 90.0], max: [5e6 + 3.0, 5e6, 110.0], outside: true }),
            classes: Some(ClassSet::of([2, 40, 200])),
            returns: Some(ReturnFilter::Number(2)),
        };
        let f = FrameFilter::new(&filter, eye);
        assert_eq!(f.filter, FILTER_CLIP | FILTER_OUTSIDE | FILTER_CLASSES | FILTER_RETURNS);
        assert_eq!(f.clip_min, [1.0, -2.0, -10.0, 0.0]);
        assert_eq!(f.clip_max, [3.0, 0.0, 10.0, 0.0]);
        assert_eq!(f.classes[0][0], 1 << 2);
        assert_eq!(f.classes[0][1], 1 << 8);
        assert_eq!(f.classes[1][2], 1 << 8);
        assert_eq!(f.returns_rule, RETURN_NUMBER + 2);
        assert!(f.reads_tags());
        assert_eq!(FrameFilter::new(&PointFilter::default(), eye), FrameFilter::default());
        assert_eq!(PointTag::word(Some(6), Some((2, 3))), 6 | 2 << 8 | 3 << 12 | PointTag::CLASS | PointTag::RETURNS);
    }
}
