//! Opening a dataset: metadata and hierarchy in memory, node blocks memory-mapped.
//!
//! `octree.bin` is mapped, not read: a reader touches only the pages of the
//! nodes and attributes it asks for, which is what lets the streaming loader
//! decode just what a view needs.

use super::{
    AttributeKind, Metadata, NodeKey, NodeRecord, FORMAT_NAME, FORMAT_VERSION, HIERARCHY_FILE, METADATA_FILE,
    OCTREE_FILE,
};
use memmap2::Mmap;
use std::collections::HashMap;
use std::fs::File;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DatasetError {
    #[error("{}: not a pointao dataset (no {METADATA_FILE})", path.display())]
    NotADataset { path: PathBuf },
    #[error("cannot read {}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{}: invalid metadata: {reason}", path.display())]
    Metadata { path: PathBuf, reason: String },
    #[error("{}: corrupt dataset: {reason}", path.display())]
    Corrupt { path: PathBuf, reason: String },
}

/// A node of an opened dataset.
pub type Node = NodeRecord;

/// An opened dataset.
pub struct Dataset {
    pub path: PathBuf,
    pub metadata: Metadata,
    /// Breadth-first, as stored.
    pub nodes: Vec<Node>,
    index: HashMap<NodeKey, usize>,
    octree: Option<Mmap>,
}

impl Dataset {
    pub fn open(path: &Path) -> Result<Dataset, DatasetError> {
        let p = || path.to_path_buf();
        let meta_path = path.join(METADATA_FILE);
        if !meta_path.is_file() {
            return Err(DatasetError::NotADataset { path: p() });
        }
        let io = |f: &Path| {
            let f = f.to_path_buf();
            move |source| DatasetError::Io { path: f, source }
        };
        let text = std::fs::read_to_string(&meta_path).map_err(io(&meta_path))?;
        let metadata: Metadata = serde_json::from_str(&text)
            .map_err(|e| DatasetError::Metadata { path: meta_path.clone(), reason: e.to_string() })?;
        if metadata.format != FORMAT_NAME || metadata.version != FORMAT_VERSION {
            return Err(DatasetError::Metadata {
                path: meta_path,
                reason: format!(
                    "format {} version {} (this build reads {FORMAT_NAME} version {FORMAT_VERSION})",
                    metadata.format, metadata.version
                ),
            });
        }
        let corrupt = |reason: String| DatasetError::Corrupt { path: p(), reason };
        let attrs = metadata.attributes.len();
        let rec = NodeRecord::record_size(attrs);
        if metadata.hierarchy_record_size != rec {
            return Err(corrupt(format!("hierarchy record size {} != {rec}", metadata.hierarchy_record_size)));
        }
        let hier_path = path.join(HIERARCHY_FILE);
        let hier = std::fs::read(&hier_path).map_err(io(&hier_path))?;
        if hier.len() as u64 != metadata.nodes * rec as u64 {
            return Err(corrupt(format!(
                "{HIERARCHY_FILE} has {} bytes, expected {} nodes",
                hier.len(),
                metadata.nodes
            )));
        }
        let nodes: Vec<Node> = hier.chunks_exact(rec).map(|b| NodeRecord::read_from(b, attrs)).collect();
        let oct_path = path.join(OCTREE_FILE);
        let file = File::open(&oct_path).map_err(io(&oct_path))?;
        let len = file.metadata().map_err(io(&oct_path))?.len();
        if len != metadata.octree_bytes {
            return Err(corrupt(format!("{OCTREE_FILE} has {len} bytes, metadata says {}", metadata.octree_bytes)));
        }
        // An empty file cannot be mapped on every platform, and needs no mapping.
        // SAFETY: the file is opened read-only; a dataset is immutable once renamed into place.
        let octree = if len > 0 { Some(unsafe { Mmap::map(&file) }.map_err(io(&oct_path))?) } else { None };
        let mut index = HashMap::with_capacity(nodes.len());
        for (i, n) in nodes.iter().enumerate() {
            for (a, &(off, size)) in n.blocks.iter().enumerate() {
                let expect = metadata.attributes[a].size as u64 * u64::from(n.points);
                if size != expect || off.checked_add(size).is_none_or(|end| end > len) {
                    return Err(corrupt(format!("node {:?} attribute {a}: block {off}+{size} is invalid", n.key)));
                }
            }
            if index.insert(n.key, i).is_some() {
                return Err(corrupt(format!("node {:?} appears twice", n.key)));
            }
        }
        Ok(Dataset { path: path.to_path_buf(), metadata, nodes, index, octree })
    }

    pub fn node(&self, key: NodeKey) -> Option<&Node> {
        self.index.get(&key).map(|&i| &self.nodes[i])
    }

    pub fn root(&self) -> Option<&Node> {
        self.node(NodeKey::ROOT)
    }

    /// The raw bytes of one attribute block of a node, straight from the mapping.
    pub fn block(&self, node: &Node, attribute: usize) -> &[u8] {
        let (off, size) = node.blocks[attribute];
        match &self.octree {
            Some(map) => &map[off as usize..(off + size) as usize],
            None => &[],
        }
    }

    /// The block of `kind`, if the dataset stores it.
    pub fn attribute(&self, node: &Node, kind: AttributeKind) -> Option<&[u8]> {
        self.metadata.attribute_index(kind).map(|i| self.block(node, i))
    }

    /// Positions of a node's points as lattice coordinates relative to the cube's minimum corner.
    pub fn cube_relative_units(&self, node: &Node) -> Vec<[u64; 3]> {
        let base = self.metadata.grid.node_min_rel3(node.key);
        self.block(node, 0)
            .chunks_exact(12)
            .map(|p| {
                std::array::from_fn(|a| {
                    base[a] + u64::from(u32::from_le_bytes(p[a * 4..a * 4 + 4].try_into().unwrap()))
                })
            })
            .collect()
    }

    /// Absolute lattice coordinates (`world = units × scale + offset`) of a node's points.
    pub fn units(&self, node: &Node) -> Vec<[i64; 3]> {
        let min = self.metadata.grid.min_units;
        self.cube_relative_units(node).into_iter().map(|r| std::array::from_fn(|a| min[a] + r[a] as i64)).collect()
    }

    /// World positions (f64) of a node's points.
    pub fn world_positions(&self, node: &Node) -> Vec<[f64; 3]> {
        let g = &self.metadata.grid;
        self.units(node).into_iter().map(|u| std::array::from_fn(|a| u[a] as f64 * g.scale[a] + g.offset[a])).collect()
    }

    /// Keys of the existing children of a node.
    pub fn children(node: &Node) -> impl Iterator<Item = NodeKey> {
        let (key, mask) = (node.key, node.child_mask);
        (0..8u8).filter(move |d| mask >> d & 1 == 1).map(move |d| key.child(d))
    }
}
