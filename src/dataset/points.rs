//! Full-resolution points with every attribute decoded: what `pick` prints,
//! `profile` writes and a survey tool shows.
//!
//! Each point of a dataset is stored in exactly one node, so a walk over every
//! node that may hold a passing point ([`PointFilter::node_may_pass`]) visits
//! each passing point once, with no LOD sampling. Coordinates are the exact
//! f64 of the lattice point, `units × scale + offset`.

use super::filter::{class_of, returns_of, PointFilter};
use super::las_write::{region_may_meet, Region};
use super::{AttributeKind, Dataset, DatasetError, Metadata, NodeData, NodeKey};
use serde::Serialize;
use std::collections::VecDeque;

/// One point, decoded; attributes the dataset does not store are absent.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SurveyPoint {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub intensity: Option<u16>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub classification: Option<u8>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub return_number: Option<u8>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub number_of_returns: Option<u8>,
    /// Degrees (formats 0–5 store whole degrees, 6–10 steps of 0.006°).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scan_angle: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub user_data: Option<u8>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub point_source_id: Option<u16>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gps_time: Option<f64>,
    /// Red, green, blue as stored (16 bits in LAS).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rgb: Option<[u16; 3]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nir: Option<u16>,
    /// The extra bytes, as lowercase hex.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub extra_bytes: Option<String>,
    /// The node that stores the point and its index there: `LEVEL-X-Y-Z:INDEX`.
    pub id: String,
}

/// One node's points as read with every attribute (in the metadata's order).
pub struct NodePoints<'a> {
    m: &'a Metadata,
    key: NodeKey,
    data: &'a NodeData,
    base: [i64; 3],
    class: Option<usize>,
    returns: Option<usize>,
}

impl<'a> NodePoints<'a> {
    /// `data` must hold every stored attribute ([`Dataset::read_node`] with `0..attributes.len()`).
    pub fn new(m: &'a Metadata, key: NodeKey, data: &'a NodeData) -> NodePoints<'a> {
        let base = std::array::from_fn(|a| m.grid.min_units[a] + data.base[a]);
        let (class, returns) =
            (m.attribute_index(AttributeKind::Classification), m.attribute_index(AttributeKind::Returns));
        NodePoints { m, key, data, base, class, returns }
    }

    pub fn len(&self) -> usize {
        self.data.positions.len() / 12
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The lattice coordinate (units of the scale from the offset) of point `i`.
    pub fn units(&self, i: usize) -> [i64; 3] {
        let p = &self.data.positions[i * 12..i * 12 + 12];
        std::array::from_fn(|a| self.base[a] + i64::from(u32::from_le_bytes(p[a * 4..a * 4 + 4].try_into().unwrap())))
    }

    /// The exact world position of point `i`.
    pub fn world(&self, i: usize) -> [f64; 3] {
        let (u, g) = (self.units(i), &self.m.grid);
        std::array::from_fn(|a| u[a] as f64 * g.scale[a] + g.offset[a])
    }

    fn field(&self, attribute: usize, i: usize) -> &[u8] {
        let size = self.m.attributes[attribute].size;
        &self.data.blocks[attribute][i * size..(i + 1) * size]
    }

    pub fn class(&self, i: usize) -> Option<u8> {
        self.class.map(|a| class_of(self.m.point_format, self.field(a, i)[0]))
    }

    pub fn returns(&self, i: usize) -> Option<(u8, u8)> {
        self.returns.map(|a| returns_of(self.m.point_format, self.field(a, i)[0]))
    }

    pub fn keeps(&self, filter: &PointFilter, i: usize) -> bool {
        filter.keeps(self.world(i), self.class(i), self.returns(i))
    }

    /// Point `i` with every stored attribute decoded.
    pub fn point(&self, i: usize) -> SurveyPoint {
        let [x, y, z] = self.world(i);
        let k = self.key;
        let mut p = SurveyPoint {
            x,
            y,
            z,
            intensity: None,
            classification: self.class(i),
            return_number: None,
            number_of_returns: None,
            scan_angle: None,
            user_data: None,
            point_source_id: None,
            gps_time: None,
            rgb: None,
            nir: None,
            extra_bytes: None,
            id: format!("{}-{}-{}-{}:{i}", k.level, k.x, k.y, k.z),
        };
        if let Some((n, of)) = self.returns(i) {
            (p.return_number, p.number_of_returns) = (Some(n), Some(of));
        }
        let u16_at = |b: &[u8], o: usize| u16::from_le_bytes([b[o], b[o + 1]]);
        for (a, attr) in self.m.attributes.iter().enumerate() {
            let b = self.field(a, i);
            match attr.name {
                AttributeKind::Intensity => p.intensity = Some(u16_at(b, 0)),
                AttributeKind::ScanAngle if b.len() == 1 => p.scan_angle = Some(f64::from(b[0] as i8)),
                AttributeKind::ScanAngle => p.scan_angle = Some(f64::from(i16::from_le_bytes([b[0], b[1]])) * 0.006),
                AttributeKind::UserData => p.user_data = Some(b[0]),
                AttributeKind::PointSourceId => p.point_source_id = Some(u16_at(b, 0)),
                AttributeKind::GpsTime => p.gps_time = Some(f64::from_le_bytes(b[..8].try_into().unwrap())),
                AttributeKind::Rgb => p.rgb = Some([u16_at(b, 0), u16_at(b, 2), u16_at(b, 4)]),
                AttributeKind::Nir => p.nir = Some(u16_at(b, 0)),
                AttributeKind::ExtraBytes => p.extra_bytes = Some(super::hex(b)),
                _ => {}
            }
        }
        p
    }
}

/// Calls `visit` with each node that may hold a point `filter` keeps (by its
/// box), read with every stored attribute, in breadth-first order.
pub fn for_each_node_points<E: From<DatasetError>>(
    ds: &Dataset,
    filter: &PointFilter,
    visit: impl FnMut(&NodePoints) -> Result<(), E>,
) -> Result<(), E> {
    for_each_node_points_in(ds, filter, None, visit)
}

/// [`for_each_node_points`] skipping also the nodes that cannot meet `region`
/// (the points in a node visited still need testing against it).
pub fn for_each_node_points_in<E: From<DatasetError>>(
    ds: &Dataset,
    filter: &PointFilter,
    region: Option<&dyn Region>,
    mut visit: impl FnMut(&NodePoints) -> Result<(), E>,
) -> Result<(), E> {
    let m = &ds.metadata;
    let all: Vec<usize> = (0..m.attributes.len()).collect();
    let mut data = NodeData::default();
    let mut queue: VecDeque<NodeKey> = ds.root().map(|r| r.key).into_iter().collect();
    while let Some(key) = queue.pop_front() {
        let Some(node) = ds.node(key) else { continue };
        queue.extend(Dataset::children(node));
        // COPC writers may put a point a few lattice steps outside its node's box.
        let (min, max) = m.grid.node_bounds(key);
        if node.points == 0
            || !filter.node_may_pass(min, max, m.grid.scale)
            || !region_may_meet(region, min, max, m.grid.scale)
        {
            continue;
        }
        ds.read_node(node, &all, &mut data)?;
        visit(&NodePoints::new(m, key, &data))?;
    }
    Ok(())
}

/// Reads point `index` of node `key` with every attribute.
pub fn read_point(ds: &Dataset, key: NodeKey, index: usize) -> Result<Option<SurveyPoint>, DatasetError> {
    let Some(node) = ds.lookup(key) else { return Ok(None) };
    let all: Vec<usize> = (0..ds.metadata.attributes.len()).collect();
    let mut data = NodeData::default();
    ds.read_node(&node, &all, &mut data)?;
    let points = NodePoints::new(&ds.metadata, key, &data);
    Ok((index < points.len()).then(|| points.point(index)))
}
