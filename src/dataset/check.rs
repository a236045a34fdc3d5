//! Cross-checks of a dataset as it opens, so a damaged file is refused with
//! what is wrong instead of exporting too few points or moved ones.
//!
//! [`metadata`] checks the numbers every coordinate depends on (scale,
//! offset, the cube) and the attribute layout export relies on;
//! [`hierarchy`] checks the nodes against the metadata and `octree.bin`:
//! levels and cells inside the cube, every node inside its parent and named
//! by its child mask (so a walk from the root reaches every node), point
//! counts summing to the total, and blocks of the right size that tile
//! `octree.bin` without gaps or overlaps (compressed blocks: at most their
//! points' bytes plus the codec byte). Random bytes inside a block are
//! found by the block checksums when the block is read (see
//! [`super::Dataset::read_block`]), which costs no read at open.

use super::codec::CodecError;
use super::{record_layout, AttributeKind, Grid, Metadata, NodeKey, NodeRecord, MAX_LEVEL, PAGE_LEVELS};
use std::collections::HashMap;

/// What is wrong with a dataset; the error that carries it names the file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Corruption {
    #[error("{axis} scale {value} (must be finite and > 0)")]
    Scale { axis: char, value: f64 },
    #[error("{axis} offset {value} (must be finite)")]
    Offset { axis: char, value: f64 },
    #[error("cube edge {size} (must be finite and > 0)")]
    CubeSize { size: f64 },
    #[error("cube edge {size}, but {steps} steps of {scale} make {expected}")]
    CubeEdge { size: f64, steps: u64, scale: f64, expected: f64 },
    #[error("cube of {size_units:?} lattice steps with edge {size}: its scales {scale:?} give {expected:?} steps")]
    CubeSteps { size_units: [u64; 3], size: f64, scale: [f64; 3], expected: [u64; 3] },
    #[error("cube minimum {min_units:?} plus {size_units:?} steps leaves the 64-bit lattice")]
    CubeRange { min_units: [i64; 3], size_units: [u64; 3] },
    #[error("deepest level {max_level} (a cube of {size_units:?} steps has {expected})")]
    MaxLevel { max_level: u8, size_units: [u64; 3], expected: u8 },
    #[error("{axis} bounds {min}..{max} lie outside the octree cube {cube_min}..{cube_max}")]
    Bounds { axis: char, min: f64, max: f64, cube_min: f64, cube_max: f64 },
    #[error("point format {format} (LAS knows 0–10)")]
    PointFormat { format: u8 },
    #[error("no attributes (positions come first)")]
    NoAttributes,
    #[error("attribute {index} is {name}, not position")]
    FirstAttribute { index: usize, name: &'static str },
    #[error(
        "attribute {name}: {size} bytes at record offset {offset}, but point format {format} with {extra} extra \
         bytes has no such field"
    )]
    AttributeLayout { name: &'static str, size: usize, offset: usize, format: u8, extra: usize },
    #[error("{levels} levels: the cube has levels 0 to {max_level}")]
    Levels { levels: u32, max_level: u8 },
    #[error("hierarchy record size {found} bytes; version {version} with {attributes} attributes has {expected}")]
    RecordSize { found: usize, expected: usize, version: u32, attributes: usize },
    #[error("VLR {user_id} {record_id}: data is not hex")]
    VlrData { user_id: String, record_id: u16 },
    #[error("header GUID {guid:?} is not a GUID")]
    Guid { guid: String },
    #[error("creation date: day {day_of_year} of {year} is no day")]
    CreationDate { year: u16, day_of_year: u16 },
    #[error("{bytes} bytes: not {nodes} records of {record_size} bytes, as metadata.json says")]
    HierarchyLength { bytes: u64, nodes: u64, record_size: usize },
    #[error("no root node")]
    NoRoot,
    #[error("{key} lies below the dataset's {levels} levels")]
    NodeLevel { key: NodeKey, levels: u32 },
    #[error("{key} lies outside the cube (cells at level {level} run from 0 to {last})", level = key.level)]
    CellOutsideCube { key: NodeKey, last: u32 },
    #[error("{key} appears twice")]
    DuplicateNode { key: NodeKey },
    #[error("{key} has no parent node")]
    Orphan { key: NodeKey },
    #[error("{key} is missing from its parent's child mask {mask:08b}")]
    NotInParentMask { key: NodeKey, mask: u8 },
    #[error("{key} has child mask {mask:08b}, but its child {digit} is not in the hierarchy")]
    MissingChild { key: NodeKey, mask: u8, digit: u8 },
    #[error("the deepest node is at level {deepest}, but metadata.json says {levels} levels")]
    Deepest { deepest: u8, levels: u32 },
    #[error("the nodes hold {sum} points, metadata.json says {points}")]
    PointTotal { sum: u64, points: u64 },
    #[error("{key}: {attribute} block is {size} bytes, but {points} points take {expected}")]
    BlockSize { key: NodeKey, attribute: &'static str, size: u64, points: u32, expected: u64 },
    #[error(
        "{key}: compressed {attribute} block is {size} bytes for {points} points (at most {limit}, \
         and none for no points)"
    )]
    CompressedBlockSize { key: NodeKey, attribute: &'static str, size: u64, points: u32, limit: u64 },
    #[error("{key}: {attribute} block at {offset} (+{size} bytes) ends past octree.bin's {len} bytes")]
    BlockOutside { key: NodeKey, attribute: &'static str, offset: u64, size: u64, len: u64 },
    #[error("{key}: {attribute} block at {offset} overlaps or leaves a gap after the block that ends at {end}")]
    BlockOverlap { key: NodeKey, attribute: &'static str, offset: u64, end: u64 },
    #[error("the blocks end at byte {end}, but octree.bin has {len} bytes")]
    BlocksShort { end: u64, len: u64 },
    #[error("{found} bytes, but metadata.json says {expected}")]
    OctreeLength { found: u64, expected: u64 },
    #[error(
        "{key}: {attribute} block (bytes {offset}..{end}) does not match its checksum \
         (CRC-32 {computed:08x}, hierarchy.bin says {stored:08x})"
    )]
    Checksum { key: NodeKey, attribute: &'static str, offset: u64, end: u64, computed: u32, stored: u32 },
    #[error(
        "{key}: {attribute} block (bytes {offset}..{end}) lies past the end of the file (changed since it was opened?)"
    )]
    Truncated { key: NodeKey, attribute: &'static str, offset: u64, end: u64 },
    #[error("{key}: {attribute} block (bytes {offset}..{end}) does not decode: {problem}")]
    Decode { key: NodeKey, attribute: &'static str, offset: u64, end: u64, problem: CodecError },
    #[error("the page of {key} (bytes {offset}..{end}): {problem}")]
    Page { key: NodeKey, offset: u64, end: u64, problem: String },
    #[error("hierarchy pages: {problem}")]
    PageLayout { problem: String },
    #[error("{key}: point {index} has {axis} {value}, outside the node's {extent} lattice steps")]
    PointOutsideNode { key: NodeKey, index: usize, axis: char, value: u32, extent: u64 },
}

/// Which file a problem is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    Hierarchy,
    Octree,
}

const AXES: [char; 3] = ['x', 'y', 'z'];

/// The metadata's own numbers: lattice, cube, bounds, attributes, carried records.
pub fn metadata(m: &Metadata) -> Result<(), Corruption> {
    let g = &m.grid;
    for ((&axis, &scale), &offset) in AXES.iter().zip(&g.scale).zip(&g.offset) {
        if !(scale.is_finite() && scale > 0.0) {
            return Err(Corruption::Scale { axis, value: scale });
        }
        if !offset.is_finite() {
            return Err(Corruption::Offset { axis, value: offset });
        }
    }
    if !(g.size.is_finite() && g.size > 0.0) {
        return Err(Corruption::CubeSize { size: g.size });
    }
    let expected = cube_steps(g);
    if g.size_units != expected {
        return Err(Corruption::CubeSteps { size_units: g.size_units, size: g.size, scale: g.scale, expected });
    }
    if g.log2_units.is_some() && g.size != g.size_units[0] as f64 * g.scale[0] {
        let (steps, scale) = (g.size_units[0], g.scale[0]);
        return Err(Corruption::CubeEdge { size: g.size, steps, scale, expected: steps as f64 * scale });
    }
    if (0..3).any(|a| i64::try_from(g.size_units[a]).ok().and_then(|s| g.min_units[a].checked_add(s)).is_none()) {
        return Err(Corruption::CubeRange { min_units: g.min_units, size_units: g.size_units });
    }
    let min_steps = g.size_units.iter().copied().min().unwrap_or(1).max(1);
    let deepest = (63 - min_steps.leading_zeros() as u8).min(MAX_LEVEL);
    if g.max_level != deepest {
        return Err(Corruption::MaxLevel { max_level: g.max_level, size_units: g.size_units, expected: deepest });
    }
    if let Some(b) = m.bounds {
        let lo = g.min_world();
        for a in 0..3 {
            let hi = lo[a] + g.size_units[a] as f64 * g.scale[a];
            // Half a step of slack: bounds are f64 images of lattice points.
            let slack = 0.5 * g.scale[a];
            let inside = b.min[a] <= b.max[a] && b.min[a] >= lo[a] - slack && b.max[a] <= hi + slack;
            if !inside {
                let (min, max, cube_min, cube_max) = (b.min[a], b.max[a], lo[a], hi);
                return Err(Corruption::Bounds { axis: AXES[a], min, max, cube_min, cube_max });
            }
        }
    }
    if m.point_format > 10 {
        return Err(Corruption::PointFormat { format: m.point_format });
    }
    let first = m.attributes.first().ok_or(Corruption::NoAttributes)?;
    if first.name != AttributeKind::Position {
        return Err(Corruption::FirstAttribute { index: 0, name: first.name.name() });
    }
    let layout = record_layout(m.point_format, m.extra_bytes);
    for (i, at) in m.attributes.iter().enumerate() {
        let known = layout.iter().any(|f| f.kind == at.name && f.size == at.size && f.offset == at.record_offset);
        if !known {
            return Err(Corruption::AttributeLayout {
                name: at.name.name(),
                size: at.size,
                offset: at.record_offset,
                format: m.point_format,
                extra: m.extra_bytes,
            });
        }
        if i > 0 && at.name == AttributeKind::Position {
            return Err(Corruption::FirstAttribute { index: i, name: at.name.name() });
        }
    }
    if m.levels == 0 || m.levels > u32::from(g.max_level) + 1 {
        return Err(Corruption::Levels { levels: m.levels, max_level: g.max_level });
    }
    let expected = NodeRecord::record_size(m.attributes.len(), m.has_checksums());
    if m.hierarchy_record_size != expected {
        return Err(Corruption::RecordSize {
            found: m.hierarchy_record_size,
            expected,
            version: m.version,
            attributes: m.attributes.len(),
        });
    }
    match (m.is_paged(), &m.hierarchy_pages) {
        (true, None) => {
            return Err(Corruption::PageLayout { problem: "version 4 metadata has no hierarchy_pages".into() })
        }
        (false, Some(_)) => {
            let problem = format!("version {} has one flat hierarchy, but metadata.json names pages", m.version);
            return Err(Corruption::PageLayout { problem });
        }
        (true, Some(p)) if p.levels_per_page != PAGE_LEVELS => {
            let problem = format!("{} levels per page; this build reads pages of {PAGE_LEVELS}", p.levels_per_page);
            return Err(Corruption::PageLayout { problem });
        }
        (true, Some(p)) if p.root.end() != p.bytes => {
            let problem = format!("the root page ends at byte {}, not at the end ({})", p.root.end(), p.bytes);
            return Err(Corruption::PageLayout { problem });
        }
        _ => {}
    }
    if let Some(v) = m.vlrs.iter().find(|v| v.data().is_none()) {
        return Err(Corruption::VlrData { user_id: v.user_id.clone(), record_id: v.record_id });
    }
    if let Some(h) = &m.header {
        if h.guid().is_none() {
            return Err(Corruption::Guid { guid: h.guid.clone() });
        }
        if let (Some(c), None) = (h.creation, h.date()) {
            return Err(Corruption::CreationDate { year: c.year, day_of_year: c.day_of_year });
        }
    }
    Ok(())
}

/// The lattice steps of the cube, as [`Grid::new`] derives them from its edge and scales.
fn cube_steps(g: &Grid) -> [u64; 3] {
    match g.log2_units {
        Some(k) if k < 64 && g.scale[0] == g.scale[1] && g.scale[1] == g.scale[2] => [1u64 << k; 3],
        Some(_) => [0; 3],
        None => std::array::from_fn(|a| ((g.size / g.scale[a]).ceil() as u64).max(1)),
    }
}

/// One node on its own against the metadata and an `octree.bin` of
/// `octree_len` bytes: its level and cell inside the cube, its blocks of the
/// right size inside the file. What a page read on demand can check.
pub fn node(m: &Metadata, n: &NodeRecord, octree_len: u64) -> Result<(), (Part, Corruption)> {
    let h = |c| (Part::Hierarchy, c);
    let key = n.key;
    if u32::from(key.level) >= m.levels {
        return Err(h(Corruption::NodeLevel { key, levels: m.levels }));
    }
    let last = (1u32 << key.level) - 1;
    if key.x > last || key.y > last || key.z > last {
        return Err(h(Corruption::CellOutsideCube { key, last }));
    }
    for (at, &(offset, size)) in m.attributes.iter().zip(&n.blocks) {
        let expected = at.size as u64 * u64::from(n.points);
        let attribute = at.name.name();
        // A compressed block is never larger than its points plus the codec byte (the writer stores it raw then).
        let limit = if expected == 0 { 0 } else { expected + 1 };
        if m.is_compressed() && (size > limit || (size == 0) != (expected == 0)) {
            let points = n.points;
            return Err(h(Corruption::CompressedBlockSize { key, attribute, size, points, limit }));
        }
        if !m.is_compressed() && size != expected {
            return Err(h(Corruption::BlockSize { key, attribute, size, points: n.points, expected }));
        }
        if offset.checked_add(size).is_none_or(|end| end > octree_len) {
            return Err(h(Corruption::BlockOutside { key, attribute, offset, size, len: octree_len }));
        }
    }
    Ok(())
}

/// The nodes against the metadata and an `octree.bin` of `octree_len` bytes;
/// `index` maps each key to its node. Returns the file the problem is in.
pub fn hierarchy(
    m: &Metadata,
    nodes: &[NodeRecord],
    index: &HashMap<NodeKey, usize>,
    octree_len: u64,
) -> Result<(), (Part, Corruption)> {
    let h = |c| (Part::Hierarchy, c);
    if !index.contains_key(&NodeKey::ROOT) {
        return Err(h(Corruption::NoRoot));
    }
    // Each node on its own first, so a damaged record is named rather than its neighbours.
    for n in nodes {
        node(m, n, octree_len)?;
    }
    let mut sum = 0u64;
    let mut deepest = 0u8;
    for n in nodes {
        let key = n.key;
        if let Some(parent) = key.parent() {
            let p = index.get(&parent).map(|&i| &nodes[i]).ok_or_else(|| h(Corruption::Orphan { key }))?;
            if p.child_mask >> key.digit() & 1 == 0 {
                return Err(h(Corruption::NotInParentMask { key, mask: p.child_mask }));
            }
        }
        if let Some(digit) = (0..8u8).find(|&d| n.child_mask >> d & 1 == 1 && !index.contains_key(&key.child(d))) {
            return Err(h(Corruption::MissingChild { key, mask: n.child_mask, digit }));
        }
        sum += u64::from(n.points);
        deepest = deepest.max(key.level);
    }
    if u32::from(deepest) + 1 != m.levels {
        return Err(h(Corruption::Deepest { deepest, levels: m.levels }));
    }
    if sum != m.points {
        return Err(h(Corruption::PointTotal { sum, points: m.points }));
    }
    // The blocks tile octree.bin: a changed offset that still lies inside the
    // file makes two blocks overlap or leaves a gap.
    let mut blocks: Vec<(u64, u64, NodeKey, usize)> = nodes
        .iter()
        .flat_map(|n| n.blocks.iter().enumerate().map(move |(a, &(o, s))| (o, s, n.key, a)))
        .filter(|b| b.1 > 0)
        .collect();
    blocks.sort_unstable();
    let mut end = 0u64;
    for (offset, size, key, a) in blocks {
        if offset != end {
            return Err(h(Corruption::BlockOverlap { key, attribute: m.attributes[a].name.name(), offset, end }));
        }
        end = offset + size;
    }
    if end != octree_len {
        return Err((Part::Octree, Corruption::BlocksShort { end, len: octree_len }));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The cube check compares exactly, so it must agree with [`Grid::new`]
    /// for any scales and extents, or it would refuse a sound dataset.
    #[test]
    fn cube_steps_match_what_grid_new_derives() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let scales = [1e-8, 1.77e-9, 0.001, 0.003, 0.01, 0.025, 0.1, 1.0 / 3.0];
        for i in 0..20_000 {
            let scale: [f64; 3] = std::array::from_fn(|_| scales[next() as usize % scales.len()]);
            let scale = if i % 4 == 0 { [scale[0]; 3] } else { scale };
            let lo: [i64; 3] = std::array::from_fn(|_| (next() % 2_000_000) as i64 - 1_000_000);
            let hi: [i64; 3] = std::array::from_fn(|a| lo[a] + (next() % (1 << (next() % 32))) as i64);
            let g = Grid::new(scale, [0.0; 3], lo, hi);
            assert_eq!(cube_steps(&g), g.size_units, "scale {scale:?} extent {lo:?}..{hi:?}");
        }
    }
}
