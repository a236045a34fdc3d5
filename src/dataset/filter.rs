//! Which points a survey command keeps: a clip box (inside or outside), a set
//! of ASPRS classes and a return rule, the same for `export`, `pick`,
//! `profile`, `render` and the viewer.
//!
//! A point passes when it passes every part that is set. Tests are exact, in
//! f64 world coordinates of the lattice point (`units × scale + offset`), so
//! a box edge on a point keeps it (inclusive, like PDAL's `filters.crop`).
//! [`PointFilter::node_may_pass`] lets a walk skip whole nodes: it never
//! skips a node that holds a passing point.

use super::AttributeKind;
use serde::{Deserialize, Serialize};

/// An axis-aligned box in world coordinates, inclusive; `outside` keeps the
/// points outside it instead (Potree's "clip outside").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ClipBox {
    pub min: [f64; 3],
    pub max: [f64; 3],
    #[serde(default)]
    pub outside: bool,
}

impl ClipBox {
    pub fn contains(&self, p: [f64; 3]) -> bool {
        (0..3).all(|a| p[a] >= self.min[a] && p[a] <= self.max[a])
    }

    /// Whether a point at `p` is kept.
    pub fn keeps(&self, p: [f64; 3]) -> bool {
        self.contains(p) != self.outside
    }
}

/// A set of ASPRS classes (0–255), as 256 bits.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct ClassSet(pub [u64; 4]);

impl ClassSet {
    pub const NONE: ClassSet = ClassSet([0; 4]);
    pub const ALL: ClassSet = ClassSet([u64::MAX; 4]);

    pub fn of(classes: impl IntoIterator<Item = u8>) -> ClassSet {
        let mut s = ClassSet::NONE;
        for c in classes {
            s.insert(c);
        }
        s
    }

    pub fn contains(&self, class: u8) -> bool {
        self.0[usize::from(class >> 6)] >> (class & 63) & 1 == 1
    }

    pub fn insert(&mut self, class: u8) {
        self.0[usize::from(class >> 6)] |= 1 << (class & 63);
    }

    pub fn remove(&mut self, class: u8) {
        self.0[usize::from(class >> 6)] &= !(1 << (class & 63));
    }

    /// The classes in the set, ascending.
    pub fn iter(&self) -> impl Iterator<Item = u8> + '_ {
        (0..=255u8).filter(|&c| self.contains(c))
    }

    /// As eight 32-bit words, class c in bit c % 32 of word c / 32 (what the splat shaders read).
    pub fn words(&self) -> [u32; 8] {
        std::array::from_fn(|i| (self.0[i / 2] >> (32 * (i % 2))) as u32)
    }
}

impl std::fmt::Debug for ClassSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_set().entries(self.iter()).finish()
    }
}

/// Which returns of a pulse are kept (PDAL's `returns` option).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReturnFilter {
    /// Return number 1.
    First,
    /// Return number = number of returns.
    Last,
    /// Single returns (number of returns 1).
    Only,
    /// Return number N.
    Number(u8),
}

impl ReturnFilter {
    /// Whether return `number` of `of` passes.
    pub fn keeps(self, number: u8, of: u8) -> bool {
        match self {
            ReturnFilter::First => number == 1,
            ReturnFilter::Last => number == of,
            ReturnFilter::Only => of == 1,
            ReturnFilter::Number(n) => number == n,
        }
    }

    /// Parses `first`, `last`, `only` or a return number.
    pub fn parse(s: &str) -> Result<ReturnFilter, String> {
        match s.trim() {
            "first" => Ok(ReturnFilter::First),
            "last" => Ok(ReturnFilter::Last),
            "only" | "single" => Ok(ReturnFilter::Only),
            n => match n.parse::<u8>() {
                Ok(n @ 1..=15) => Ok(ReturnFilter::Number(n)),
                _ => Err(format!("'{s}' is not first, last, only or a return number 1–15")),
            },
        }
    }
}

/// The points a command keeps; the default keeps all.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PointFilter {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clip: Option<ClipBox>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub classes: Option<ClassSet>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub returns: Option<ReturnFilter>,
}

impl PointFilter {
    pub fn is_empty(&self) -> bool {
        self.clip.is_none() && self.classes.is_none() && self.returns.is_none()
    }

    /// The attributes a test needs besides positions.
    pub fn needs(&self) -> Vec<AttributeKind> {
        let mut kinds = Vec::new();
        if self.classes.is_some() {
            kinds.push(AttributeKind::Classification);
        }
        if self.returns.is_some() {
            kinds.push(AttributeKind::Returns);
        }
        kinds
    }

    /// Whether a node with world bounds `min`..`max` may hold a passing
    /// point (by the clip box only; `slack` widens the node's box, for
    /// points a lattice step outside it).
    pub fn node_may_pass(&self, min: [f64; 3], max: [f64; 3], slack: [f64; 3]) -> bool {
        let Some(b) = self.clip else { return true };
        let lo: [f64; 3] = std::array::from_fn(|a| min[a] - slack[a]);
        let hi: [f64; 3] = std::array::from_fn(|a| max[a] + slack[a]);
        if b.outside {
            // Skipped only when the whole node is inside the box.
            !(b.contains(lo) && b.contains(hi))
        } else {
            (0..3).all(|a| hi[a] >= b.min[a] && lo[a] <= b.max[a])
        }
    }

    /// Whether a point passes: `world` its position, `class` and `returns`
    /// (number, of) its fields, `None` where the dataset does not store them
    /// (then a class or return rule keeps nothing: no point is known to pass).
    pub fn keeps(&self, world: [f64; 3], class: Option<u8>, returns: Option<(u8, u8)>) -> bool {
        if self.clip.is_some_and(|b| !b.keeps(world)) {
            return false;
        }
        if let Some(set) = self.classes {
            if !class.is_some_and(|c| set.contains(c)) {
                return false;
            }
        }
        if let Some(r) = self.returns {
            if !returns.is_some_and(|(n, of)| r.keeps(n, of)) {
                return false;
            }
        }
        true
    }
}

/// The class of a point from its classification byte: formats 0–5 keep the
/// class in the low 5 bits (flags above), 6–10 the whole byte.
pub fn class_of(point_format: u8, byte: u8) -> u8 {
    if point_format >= 6 {
        byte
    } else {
        byte & 0x1f
    }
}

/// (return number, number of returns) from a point's returns field (its first byte):
/// 3 + 3 bits in formats 0–5, 4 + 4 in 6–10.
pub fn returns_of(point_format: u8, byte: u8) -> (u8, u8) {
    if point_format >= 6 {
        (byte & 0x0f, byte >> 4)
    } else {
        (byte & 0x07, (byte >> 3) & 0x07)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn class_sets_hold_every_class() {
        let s = ClassSet::of([0, 2, 63, 64, 255]);
        assert!(s.contains(0) && s.contains(2) && s.contains(63) && s.contains(64) && s.contains(255));
        assert!(!s.contains(1) && !s.contains(65) && !s.contains(254));
        assert_eq!(s.iter().collect::<Vec<_>>(), vec![0, 2, 63, 64, 255]);
        let w = s.words();
        assert_eq!(w[0], 0b101);
        assert_eq!(w[1], 1 << 31);
        assert_eq!(w[2], 1);
        assert_eq!(w[7], 1 << 31);
    }

    #[test]
    fn clip_boxes_are_inclusive_and_invert() {
        let b = ClipBox { min: [0.0; 3], max: [1.0; 3], outside: false };
        assert!(b.keeps([1.0, 0.0, 0.5]));
        assert!(!b.keeps([1.0 + 1e-9, 0.0, 0.5]));
        let o = ClipBox { outside: true, ..b };
        assert!(!o.keeps([1.0, 0.0, 0.5]));
        assert!(o.keeps([2.0, 0.0, 0.5]));
    }

    #[test]
    fn nodes_are_skipped_only_when_nothing_in_them_can_pass() {
        let inside =
            PointFilter { clip: Some(ClipBox { min: [0.0; 3], max: [1.0; 3], outside: false }), ..Default::default() };
        let none = [0.0; 3];
        assert!(inside.node_may_pass([0.5; 3], [2.0; 3], none));
        assert!(!inside.node_may_pass([1.5; 3], [2.0; 3], none));
        assert!(inside.node_may_pass([1.5; 3], [2.0; 3], [0.5; 3]), "slack reaches the box");
        let mut outside = inside;
        outside.clip.as_mut().unwrap().outside = true;
        assert!(!outside.node_may_pass([0.2; 3], [0.8; 3], none));
        assert!(outside.node_may_pass([0.5; 3], [2.0; 3], none));
    }

    #[test]
    fn returns_follow_the_point_formats() {
        // Format 1: return 2 of 3 is 0b011_010.
        assert_eq!(returns_of(1, 0b0001_1010), (2, 3));
        // Format 6: return 2 of 3 is 0x32.
        assert_eq!(returns_of(6, 0x32), (2, 3));
        assert_eq!(class_of(1, 0b1110_0010), 2);
        assert_eq!(class_of(6, 200), 200);
        let f = |r| PointFilter { returns: Some(r), ..Default::default() };
        assert!(f(ReturnFilter::First).keeps([0.0; 3], None, Some((1, 3))));
        assert!(f(ReturnFilter::Last).keeps([0.0; 3], None, Some((3, 3))));
        assert!(!f(ReturnFilter::Only).keeps([0.0; 3], None, Some((1, 3))));
        assert!(f(ReturnFilter::Number(2)).keeps([0.0; 3], None, Some((2, 3))));
        assert!(!f(ReturnFilter::First).keeps([0.0; 3], None, None), "unknown returns pass no return rule");
        assert_eq!(ReturnFilter::parse("last"), Ok(ReturnFilter::Last));
        assert!(ReturnFilter::parse("0").is_err());
    }
}
