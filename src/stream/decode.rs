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

use super::colour::{class_color, rgba, ColorMode, ColorRange, ColorSpec, Legend, Ramp, ScalarRanges};
use super::colour_density::DensityIndex;
use crate::dataset::filter::{class_of, returns_of};
use crate::dataset::{AttributeKind, Dataset, DatasetError, Metadata, NodeData, NodeKey};
use glam::DVec3;
use std::sync::{Arc, OnceLock};

impl ColorMode {
    /// The mode actually used on `ds`: modes whose attribute is not stored fall back to elevation.
    pub fn resolve(self, ds: &Dataset) -> ColorMode {
        match self.attribute() {
            Some(a) if ds.metadata.attribute_index(a).is_none() => ColorMode::Elevation,
            _ => self,
        }
    }
}

impl ColorSpec {
    /// The spec actually used on `ds`: a mode whose attribute is not stored
    /// falls back to elevation, without the range given for the other mode.
    pub fn resolve(self, ds: &Dataset) -> ColorSpec {
        let mode = self.mode.resolve(ds);
        if mode == self.mode {
            self
        } else {
            ColorSpec { mode, ramp: self.ramp, range: None }
        }
    }
}

/// Points of the coarsest nodes [`ColorScale::for_dataset`] measures ranges over (a few nodes, a few ms).
pub const RANGE_SAMPLE_POINTS: usize = 50_000;

/// Dataset-wide colour scaling, measured once from the coarsest nodes (defaults
/// where they cannot be read: loading them then reports the error), and
/// the density index, built the first time a density view needs it.
#[derive(Debug, Clone)]
pub struct ColorScale {
    /// Right shift that brings stored RGB to 8 bits (8 for 16-bit colour, 0 for 8-bit).
    pub rgb_shift: u32,
    pub ranges: ScalarRanges,
    density: Arc<OnceLock<DensityIndex>>,
}

impl ColorScale {
    pub fn for_dataset(ds: &Dataset) -> ColorScale {
        let (z_min, z_max) = ds.metadata.bounds.map(|b| (b.min[2], b.max[2])).unwrap_or((0.0, 1.0));
        // The coarsest nodes, breadth-first, to at least RANGE_SAMPLE_POINTS: the root alone can be a handful
        // of points where a file's header bounds make the cube far larger than the scan.
        let mut sample = Vec::new();
        let mut points = 0;
        for n in &ds.nodes {
            if points >= RANGE_SAMPLE_POINTS {
                break;
            }
            points += n.points as usize;
            sample.push(n);
        }
        let block = |kind| -> Option<Vec<u8>> {
            let blocks: Vec<Vec<u8>> = sample.iter().map_while(|n| ds.read_attribute(n, kind).ok().flatten()).collect();
            (!blocks.is_empty()).then(|| blocks.concat())
        };
        let u16s = |kind| -> Vec<u16> {
            block(kind)
                .map(|b| b.chunks_exact(2).map(|c| u16::from_le_bytes([c[0], c[1]])).collect())
                .unwrap_or_default()
        };
        let extremes = |v: &mut dyn Iterator<Item = f64>| {
            let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| (lo.min(x), hi.max(x)));
            ColorRange::measured(lo, hi)
        };
        let rgb_shift = if u16s(AttributeKind::Rgb).iter().max().is_some_and(|&m| m <= 255) { 0 } else { 8 };
        let mut intensity = u16s(AttributeKind::Intensity);
        intensity.sort_unstable();
        let intensity_max = intensity.get(intensity.len().saturating_sub(1) * 99 / 100).copied().unwrap_or(65535);
        let format = ds.metadata.point_format;
        let returns_size =
            ds.metadata.attribute_index(AttributeKind::Returns).map_or(1, |i| ds.metadata.attributes[i].size);
        let most_returns = block(AttributeKind::Returns)
            .map(|b| b.chunks_exact(returns_size.max(1)).map(|c| returns_of(format, c[0]).1).max().unwrap_or(1))
            .unwrap_or(1);
        let gps = block(AttributeKind::GpsTime).unwrap_or_default();
        let ranges = ScalarRanges {
            elevation: ColorRange::measured(z_min, z_max),
            intensity: ColorRange::measured(0.0, f64::from(intensity_max.max(1))),
            // Integers: the range puts 1 and the most returns at the ramp's ends.
            return_number: ColorRange::measured(1.0, f64::from(most_returns.max(2))),
            source_id: extremes(&mut u16s(AttributeKind::PointSourceId).into_iter().map(f64::from)),
            gps_time: extremes(
                &mut gps
                    .chunks_exact(8)
                    .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
                    .filter(|t| t.is_finite()),
            ),
        };
        ColorScale { rgb_shift, ranges, density: Arc::default() }
    }

    /// The density index of `ds` (built on first use, then shared by every loader thread).
    pub fn density(&self, ds: &Dataset) -> &DensityIndex {
        self.density.get_or_init(|| DensityIndex::for_dataset(ds))
    }

    /// The range `spec` stretches its scalar over: the one it names, else the dataset's.
    pub fn range(&self, spec: &ColorSpec, ds: &Dataset) -> ColorRange {
        let r = &self.ranges;
        spec.range.unwrap_or(match spec.mode {
            ColorMode::Intensity => r.intensity,
            ColorMode::ReturnNumber => r.return_number,
            ColorMode::SourceId => r.source_id,
            ColorMode::GpsTime => r.gps_time,
            ColorMode::Density => self.density(ds).range,
            ColorMode::Elevation | ColorMode::Rgb | ColorMode::Classification => r.elevation,
        })
    }

    /// The legend of `spec` (resolved for `ds`): the ramp and its range, or
    /// for classification the classes `class_counts` counted over `counted`;
    /// `None` for RGB.
    pub fn legend(
        &self,
        spec: &ColorSpec,
        ds: &Dataset,
        class_counts: &[u64; 256],
        counted: &'static str,
    ) -> Option<Legend> {
        match spec.mode {
            ColorMode::Rgb => None,
            ColorMode::Classification => Some(Legend::classes(class_counts, counted)),
            mode => Some(Legend::Ramp {
                title: mode.name(),
                unit: mode.unit(),
                ramp: spec.ramp(),
                range: self.range(spec, ds),
                sqrt: mode == ColorMode::Intensity,
            }),
        }
    }
}

/// One node decoded for drawing.
#[derive(Debug, Clone)]
pub struct DecodedNode {
    pub key: NodeKey,
    pub spec: ColorSpec,
    /// World position of the node's minimum corner.
    pub origin: DVec3,
    /// Minimum point distance of the node's level, world units.
    pub spacing: f64,
    /// Offsets from `origin`, world units.
    pub positions: Vec<[f32; 3]>,
    /// RGBA8, red in the low byte.
    pub colors: Vec<u32>,
    /// Points per class, for a node decoded for classification (the legend's counts).
    pub class_counts: Option<Box<[u64; 256]>>,
    /// Each point's tag word (class, returns: [`crate::render::filter::PointTag`]) when asked for, else empty.
    pub tags: Vec<u32>,
    /// Bytes read from the dataset's blocks (as stored: compressed in version 3).
    pub bytes_read: u64,
}

/// Decodes `key` for `spec` (already resolved for the dataset), from one
/// read of the node ([`Dataset::read_node`]: a COPC chunk is decoded once),
/// with each point's tag word if `tags` (what the GPU's class and return filters read).
pub fn decode(
    ds: &Dataset,
    key: NodeKey,
    spec: impl Into<ColorSpec>,
    scale: &ColorScale,
    tags: bool,
) -> Result<DecodedNode, DatasetError> {
    let spec = spec.into();
    let node = &ds.require_loaded(key)?;
    let m = &ds.metadata;
    let g = &m.grid;
    let index = spec.mode.attribute().and_then(|a| m.attribute_index(a));
    let tagged = [AttributeKind::Classification, AttributeKind::Returns].map(|k| m.attribute_index(k).filter(|_| tags));
    let read: Vec<usize> = index.iter().chain(tagged.iter().flatten()).copied().collect();
    let mut data = NodeData::default();
    ds.read_node(node, &read, &mut data)?;
    let tags = tag_words(m, &mut data.blocks, tagged, data.positions.len() / 12);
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
    let (ramp, range) = (spec.ramp(), scale.range(&spec, ds));
    let through = |v: f64| ramp.rgba(range.t(v));
    let mut class_counts = None;
    let block = data.blocks.pop();
    let size = index.map_or(0, |i| m.attributes[i].size).max(1);
    let fields = || block.as_deref().unwrap_or_default().chunks_exact(size);
    let colors: Vec<u32> = match spec.mode {
        ColorMode::Rgb if block.is_some() => fields()
            .map(|c| {
                let ch = |i: usize| (u16::from_le_bytes([c[i], c[i + 1]]) >> scale.rgb_shift).min(255) as u8;
                rgba(ch(0), ch(2), ch(4))
            })
            .collect(),
        ColorMode::Intensity => {
            // The square root lifts dark returns, as intensity views have here since the first release.
            fields().map(|c| ramp.rgba(range.t(f64::from(u16::from_le_bytes([c[0], c[1]]))).sqrt())).collect()
        }
        ColorMode::Classification => {
            let mut counts = Box::new([0u64; 256]);
            let colors = fields()
                .map(|c| {
                    let class = class_of(m.point_format, c[0]);
                    counts[usize::from(class)] += 1;
                    class_color(class)
                })
                .collect();
            class_counts = Some(counts);
            colors
        }
        ColorMode::ReturnNumber => fields().map(|c| through(f64::from(returns_of(m.point_format, c[0]).0))).collect(),
        ColorMode::SourceId => fields().map(|c| through(f64::from(u16::from_le_bytes([c[0], c[1]])))).collect(),
        ColorMode::GpsTime => {
            fields().map(|c| through(f64::from_le_bytes(c[..8].try_into().expect("8 bytes")))).collect()
        }
        ColorMode::Density => {
            let index = scale.density(ds);
            positions.iter().map(|p| through(index.at(key, origin + DVec3::from(p.map(f64::from)), g))).collect()
        }
        // Elevation, and RGB where none is stored.
        _ => {
            let (ramp, range) =
                if spec.mode == ColorMode::Elevation { (ramp, range) } else { (Ramp::Classic, scale.ranges.elevation) };
            positions.iter().map(|p| ramp.rgba(range.t(origin.z + f64::from(p[2])))).collect()
        }
    };
    let bytes_read = data.bytes_read;
    Ok(DecodedNode {
        key,
        spec,
        origin,
        spacing: m.spacing(key.level),
        positions,
        colors,
        class_counts,
        tags,
        bytes_read,
    })
}
/// Takes the class and returns blocks off `blocks` (the last ones, where
/// `tagged` says their attributes were read) and turns them into the tag
/// words of the node's `points`; none where neither was read.
fn tag_words(m: &Metadata, blocks: &mut Vec<Vec<u8>>, tagged: [Option<usize>; 2], points: usize) -> Vec<u32> {
    use crate::render::filter::PointTag;
    let mut take = |attribute: Option<usize>| {
        let size = m.attributes[attribute?].size;
        Some((blocks.pop()?, size))
    };
    let returns = take(tagged[1]);
    let class = take(tagged[0]);
    if class.is_none() && returns.is_none() {
        return Vec::new();
    }
    let f = m.point_format;
    (0..points)
        .map(|i| {
            let c = class.as_ref().map(|(b, size)| class_of(f, b[i * size]));
            let r = returns.as_ref().map(|(b, size)| returns_of(f, b[i * size]));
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
