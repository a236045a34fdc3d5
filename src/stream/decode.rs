//! Decoding one node for a view: positions plus the one attribute its colour
//! mode needs, read with positioned reads, checked against their checksums
//! and decompressed ([`Dataset::read_node`]: blocks of a pointao dataset,
//! the LAZ chunk of a COPC file) here, on the loader threads, so a damaged or
//! truncated file is an error for that node.
//!
//! Positions become f32 offsets from the node's origin (its minimum corner,
//! kept in f64): at most the node's edge, so f32 is exact to well under a
//! millimetre for nodes up to kilometres wide. Colour is resolved to RGBA8
//! here, on the loader threads, so the GPU sees one 16-byte vertex format
//! whatever the mode, and a view coloured by intensity never reads RGB.

use crate::dataset::{AttributeKind, Dataset, DatasetError, NodeData, NodeKey};
use glam::DVec3;

/// How points are coloured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ColorMode {
    /// The scan's RGB (elevation where the dataset has none).
    Rgb,
    /// Return intensity as grey, stretched to the dataset's range.
    Intensity,
    /// Height as a colour ramp over the dataset's z range.
    Elevation,
    /// ASPRS classes in a fixed palette.
    Classification,
}

impl ColorMode {
    /// The attribute this mode reads besides positions.
    pub fn attribute(self) -> Option<AttributeKind> {
        match self {
            ColorMode::Rgb => Some(AttributeKind::Rgb),
            ColorMode::Intensity => Some(AttributeKind::Intensity),
            ColorMode::Elevation => None,
            ColorMode::Classification => Some(AttributeKind::Classification),
        }
    }

    /// The mode actually used on `ds`: modes whose attribute is not stored fall back to elevation.
    pub fn resolve(self, ds: &Dataset) -> ColorMode {
        match self.attribute() {
            Some(a) if ds.metadata.attribute_index(a).is_none() => ColorMode::Elevation,
            _ => self,
        }
    }
}

/// Dataset-wide colour scaling, measured once from the root node (defaults
/// where the root cannot be read: loading it then reports the error).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColorScale {
    pub z_min: f64,
    pub z_max: f64,
    /// Right shift that brings stored RGB to 8 bits (8 for 16-bit colour, 0 for 8-bit).
    pub rgb_shift: u32,
    pub intensity_max: f32,
}

impl ColorScale {
    pub fn for_dataset(ds: &Dataset) -> ColorScale {
        let (z_min, z_max) = ds.metadata.bounds.map(|b| (b.min[2], b.max[2])).unwrap_or((0.0, 1.0));
        let root = ds.root();
        let block = |kind| root.and_then(|r| ds.read_attribute(r, kind).ok().flatten());
        let max_u16 =
            |kind| -> Option<u16> { block(kind)?.chunks_exact(2).map(|c| u16::from_le_bytes([c[0], c[1]])).max() };
        let rgb_shift = if max_u16(AttributeKind::Rgb).is_some_and(|m| m <= 255) { 0 } else { 8 };
        // The 99th percentile keeps a few specular returns from turning everything dark.
        let intensity_max = block(AttributeKind::Intensity)
            .map(|b| {
                let mut v: Vec<u16> = b.chunks_exact(2).map(|c| u16::from_le_bytes([c[0], c[1]])).collect();
                v.sort_unstable();
                v.get(v.len().saturating_sub(1) * 99 / 100).copied().unwrap_or(1).max(1) as f32
            })
            .unwrap_or(65535.0);
        ColorScale { z_min, z_max: z_max.max(z_min + 1e-6), rgb_shift, intensity_max }
    }
}

/// One node decoded for drawing.
#[derive(Debug, Clone)]
pub struct DecodedNode {
    pub key: NodeKey,
    pub mode: ColorMode,
    /// World position of the node's minimum corner.
    pub origin: DVec3,
    /// Minimum point distance of the node's level, world units.
    pub spacing: f64,
    /// Offsets from `origin`, world units.
    pub positions: Vec<[f32; 3]>,
    /// RGBA8, red in the low byte.
    pub colors: Vec<u32>,
    /// Each point's tag word (class, returns: [`crate::render::filter::PointTag`]) when asked for, else empty.
    pub tags: Vec<u32>,
    /// Bytes read from the dataset's blocks (as stored: compressed in version 3).
    pub bytes_read: u64,
}

fn rgba(r: u8, g: u8, b: u8) -> u32 {
    u32::from(r) | u32::from(g) << 8 | u32::from(b) << 16 | 0xff << 24
}

/// A perceptual blue → green → yellow → red ramp, `t` in [0, 1].
pub fn ramp(t: f32) -> u32 {
    const STOPS: [[f32; 3]; 5] =
        [[0.15, 0.2, 0.65], [0.1, 0.6, 0.75], [0.35, 0.75, 0.3], [0.95, 0.85, 0.25], [0.8, 0.25, 0.15]];
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 } * (STOPS.len() - 1) as f32;
    let i = (t as usize).min(STOPS.len() - 2);
    let f = t - i as f32;
    let c: [u8; 3] = std::array::from_fn(|k| ((STOPS[i][k] * (1.0 - f) + STOPS[i + 1][k] * f) * 255.0) as u8);
    rgba(c[0], c[1], c[2])
}

/// ASPRS standard classes (LAS 1.4 table 17) in the colours viewers use.
pub fn class_color(class: u8) -> u32 {
    match class {
        2 => rgba(170, 130, 80),       // ground
        3 => rgba(140, 200, 110),      // low vegetation
        4 => rgba(80, 170, 60),        // medium vegetation
        5 => rgba(30, 120, 30),        // high vegetation
        6 => rgba(220, 80, 60),        // building
        7 => rgba(255, 0, 255),        // low point (noise)
        9 => rgba(60, 120, 230),       // water
        10 => rgba(120, 120, 120),     // rail
        11 => rgba(90, 90, 90),        // road surface
        13..=16 => rgba(240, 220, 60), // wires and towers
        17 => rgba(255, 140, 0),       // bridge deck
        18 => rgba(255, 0, 128),       // high noise
        _ => rgba(200, 200, 200),      // never classified, unclassified, others
    }
}

/// Decodes `key` for `mode` (already resolved for the dataset), from one
/// read of the node ([`Dataset::read_node`]: a COPC chunk is decoded once),
/// with each point's tag word if `tags` (what the GPU's class and return filters read).
pub fn decode(
    ds: &Dataset,
    key: NodeKey,
    mode: ColorMode,
    scale: &ColorScale,
    tags: bool,
) -> Result<DecodedNode, DatasetError> {
    let node = &ds.require_loaded(key)?;
    let m = &ds.metadata;
    let g = &m.grid;
    let index = mode.attribute().and_then(|a| m.attribute_index(a));
    let tagged = [AttributeKind::Classification, AttributeKind::Returns].map(|k| m.attribute_index(k).filter(|_| tags));
    let read: Vec<usize> = index.iter().chain(tagged.iter().flatten()).copied().collect();
    let mut data = NodeData::default();
    ds.read_node(node, &read, &mut data)?;
    let tags = tag_words(m.point_format, &mut data.blocks, tagged, tags);
    // The node's corner, or below it where a COPC writer put points outside the node.
    let origin =
        DVec3::from_array(std::array::from_fn(|a| (g.min_units[a] + data.base[a]) as f64 * g.scale[a] + g.offset[a]));
    let positions: Vec<[f32; 3]> = data
        .positions
        .chunks_exact(12)
        .map(|p| {
            std::array::from_fn(|a| {
                let v = u32::from_le_bytes([p[a * 4], p[a * 4 + 1], p[a * 4 + 2], p[a * 4 + 3]]);
                (f64::from(v) * g.scale[a]) as f32
            })
        })
        .collect();
    let colors: Vec<u32> = match data.blocks.pop() {
        Some(block) => match mode {
            ColorMode::Rgb => block
                .chunks_exact(6)
                .map(|c| {
                    let ch = |i: usize| (u16::from_le_bytes([c[i], c[i + 1]]) >> scale.rgb_shift).min(255) as u8;
                    rgba(ch(0), ch(2), ch(4))
                })
                .collect(),
            ColorMode::Intensity => block
                .chunks_exact(2)
                .map(|c| {
                    let v = (f32::from(u16::from_le_bytes([c[0], c[1]])) / scale.intensity_max).min(1.0).sqrt();
                    let l = (v * 255.0) as u8;
                    rgba(l, l, l)
                })
                .collect(),
            _ => {
                // Formats 0–5 keep classification flags in the top 3 bits.
                let mask = if m.point_format < 6 { 0x1f } else { 0xff };
                block.iter().map(|&c| class_color(c & mask)).collect()
            }
        },
        None => {
            let span = (scale.z_max - scale.z_min) as f32;
            let dz = (origin.z - scale.z_min) as f32;
            positions.iter().map(|p| ramp((dz + p[2]) / span)).collect()
        }
    };
    let bytes_read = data.bytes_read;
    Ok(DecodedNode { key, mode, origin, spacing: m.spacing(key.level), positions, colors, tags, bytes_read })
}

/// Takes the class and returns blocks (the last of `blocks`, as `tagged` says
/// they were read) off `blocks` and turns them into tag words; none unless `wanted`.
fn tag_words(format: u8, blocks: &mut Vec<Vec<u8>>, tagged: [Option<usize>; 2], wanted: bool) -> Vec<u32> {
    use crate::dataset::filter::{class_of, returns_of};
    use crate::render::filter::PointTag;
    let returns = tagged[1].and_then(|_| blocks.pop());
    let class = tagged[0].and_then(|_| blocks.pop());
    if !wanted {
        return Vec::new();
    }
    let stride = |b: &Vec<u8>, n: usize| b.len().checked_div(n).unwrap_or(1).max(1);
    let n = match (&class, &returns) {
        (Some(c), _) => c.len(),
        (None, Some(r)) => r.len() / if format >= 6 { 2 } else { 1 },
        (None, None) => return Vec::new(),
    };
    let rs = returns.as_ref().map(|r| stride(r, n)).unwrap_or(1);
    (0..n)
        .map(|i| {
            let c = class.as_ref().map(|b| class_of(format, b[i]));
            let r = returns.as_ref().map(|b| returns_of(format, b[i * rs]));
            PointTag::word(c, r)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    /// Every point of a converted file comes back from its node at its world
    /// position (within f32 rounding of the node offset), with its colour.
    #[test]
    fn decoded_nodes_hold_every_point_at_its_position_with_its_colour() {
        let dir = tempfile::tempdir().unwrap();
        let las_path = dir.path().join("p.las");
        let mut builder = las::Builder::from((1, 2));
        builder.point_format = las::point::Format::new(3).unwrap();
        let t = las::Transform { scale: 0.01, offset: 0.0 };
        builder.transforms = las::Vector { x: t, y: t, z: t };
        let mut w = las::Writer::from_path(&las_path, builder.into_header().unwrap()).unwrap();
        let mut want: HashMap<[i64; 3], (u32, u32)> = HashMap::new();
        for i in 0..3000i64 {
            let p = [500_000 + (i * 37) % 2000, 4_000_000 + (i * 91) % 1500, (i * 13) % 300];
            let (red, class) = ((i as u16) << 8, [2u8, 6, 9][i as usize % 3]);
            w.write_point(las::Point {
                x: p[0] as f64 * 0.01,
                y: p[1] as f64 * 0.01,
                z: p[2] as f64 * 0.01,
                color: Some(las::Color { red, green: 0x8000, blue: 0xff00 }),
                classification: las::point::Classification::new(class).unwrap(),
                gps_time: Some(0.0),
                return_number: 1,
                number_of_returns: 1,
                ..Default::default()
            })
            .unwrap();
            want.insert(p, (rgba((red >> 8) as u8, 0x80, 0xff), class_color(class)));
        }
        w.close().unwrap();
        let out = dir.path().join("ds");
        let opts = crate::convert::ConvertOptions { threads: 1, max_leaf_points: 300, ..Default::default() };
        crate::convert::convert(&[las_path], &out, &opts).unwrap();
        let ds = Dataset::open(&out).unwrap();
        let scale = ColorScale::for_dataset(&ds);
        assert_eq!(scale.rgb_shift, 8, "16-bit colour");
        let mut seen = 0;
        for n in &ds.nodes {
            let rgb = decode(&ds, n.key, ColorMode::Rgb, &scale, false).unwrap();
            let class = decode(&ds, n.key, ColorMode::Classification, &scale, true).unwrap();
            assert!(rgb.tags.is_empty());
            assert_eq!(class.tags.len(), n.points as usize);
            for (t, c) in class.tags.iter().zip(&class.colors) {
                assert_eq!(class_color((t & 0xff) as u8), *c, "the tag's class is the colour's");
            }
            assert_eq!(rgb.positions, class.positions);
            assert_eq!(rgb.positions.len(), n.points as usize);
            let rgb_block = n.blocks[ds.metadata.attribute_index(AttributeKind::Rgb).unwrap()].1;
            assert_eq!(rgb.bytes_read, n.blocks[0].1 + rgb_block, "positions and RGB only");
            for (k, p) in rgb.positions.iter().enumerate() {
                let world: [i64; 3] =
                    std::array::from_fn(|a| ((rgb.origin[a] + f64::from(p[a])) / 0.01).round() as i64);
                let (c, cl) = want.get(&world).unwrap_or_else(|| panic!("{world:?} in {} is no input point", n.key));
                assert_eq!((rgb.colors[k], class.colors[k]), (*c, *cl), "{world:?}");
                seen += 1;
            }
        }
        assert_eq!(seen, want.len());
    }
}
