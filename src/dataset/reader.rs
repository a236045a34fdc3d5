//! Opening a dataset: metadata and hierarchy in memory, checked; node blocks
//! read on demand with positioned reads.
//!
//! `octree.bin` is not mapped: a block is read with `pread` into the
//! caller's buffer, so a reader still touches only the nodes and attributes
//! it asks for, and a file truncated or replaced while open is an error for
//! the node being read, not a SIGBUS that kills the process. Each block read
//! from a version 2 or 3 dataset is checked against its CRC-32 (several
//! GB/s), so random bytes in `octree.bin` are an error naming the node,
//! never wrong points; version 3 blocks are then decoded ([`codec`]) into
//! exactly the node's points, or refused with what is wrong.

use super::check::{self, Corruption, Part};
use super::codec;
use super::{
    AttributeKind, Metadata, NodeKey, NodeRecord, FORMAT_NAME, FORMAT_VERSION, HIERARCHY_FILE, METADATA_FILE,
    OCTREE_FILE, OLDEST_FORMAT_VERSION,
};
use std::collections::HashMap;
use std::fs::File;
use std::os::unix::fs::FileExt;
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
    #[error(
        "{}: format {format:?} version {version}; this build reads {FORMAT_NAME} versions \
         {OLDEST_FORMAT_VERSION} to {FORMAT_VERSION} (convert the sources again)",
        path.display()
    )]
    Version { path: PathBuf, format: String, version: u32 },
    #[error("{}: corrupt: {problem}", path.display())]
    Corrupt { path: PathBuf, problem: Corruption },
    #[error("{}: no {key} in the hierarchy", path.display())]
    UnknownNode { path: PathBuf, key: NodeKey },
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
    octree: File,
}

impl Dataset {
    /// Opens `path` and cross-checks its three files ([`check`]); nothing of
    /// `octree.bin` is read yet.
    pub fn open(path: &Path) -> Result<Dataset, DatasetError> {
        let meta_path = path.join(METADATA_FILE);
        if !meta_path.is_file() {
            return Err(DatasetError::NotADataset { path: path.to_path_buf() });
        }
        let io = |f: &Path| {
            let f = f.to_path_buf();
            move |source| DatasetError::Io { path: f, source }
        };
        let corrupt = |f: &Path, problem| DatasetError::Corrupt { path: f.to_path_buf(), problem };
        let text = std::fs::read_to_string(&meta_path).map_err(io(&meta_path))?;
        let metadata: Metadata = serde_json::from_str(&text)
            .map_err(|e| DatasetError::Metadata { path: meta_path.clone(), reason: e.to_string() })?;
        if metadata.format != FORMAT_NAME || !(OLDEST_FORMAT_VERSION..=FORMAT_VERSION).contains(&metadata.version) {
            return Err(DatasetError::Version { path: meta_path, format: metadata.format, version: metadata.version });
        }
        check::metadata(&metadata).map_err(|p| corrupt(&meta_path, p))?;

        let hier_path = path.join(HIERARCHY_FILE);
        let hier = std::fs::read(&hier_path).map_err(io(&hier_path))?;
        let (attrs, rec) = (metadata.attributes.len(), metadata.hierarchy_record_size);
        if metadata.nodes.checked_mul(rec as u64) != Some(hier.len() as u64) {
            let problem =
                Corruption::HierarchyLength { bytes: hier.len() as u64, nodes: metadata.nodes, record_size: rec };
            return Err(corrupt(&hier_path, problem));
        }
        let checksums = metadata.has_checksums();
        let nodes: Vec<Node> = hier.chunks_exact(rec).map(|b| NodeRecord::read_from(b, attrs, checksums)).collect();
        let mut index = HashMap::with_capacity(nodes.len());
        for (i, n) in nodes.iter().enumerate() {
            if index.insert(n.key, i).is_some() {
                return Err(corrupt(&hier_path, Corruption::DuplicateNode { key: n.key }));
            }
        }

        let oct_path = path.join(OCTREE_FILE);
        let octree = File::open(&oct_path).map_err(io(&oct_path))?;
        let len = octree.metadata().map_err(io(&oct_path))?.len();
        if len != metadata.octree_bytes {
            return Err(corrupt(&oct_path, Corruption::OctreeLength { found: len, expected: metadata.octree_bytes }));
        }
        check::hierarchy(&metadata, &nodes, &index, len).map_err(|(part, p)| {
            let file = match part {
                Part::Hierarchy => &hier_path,
                Part::Octree => &oct_path,
            };
            corrupt(file, p)
        })?;
        Ok(Dataset { path: path.to_path_buf(), metadata, nodes, index, octree })
    }

    pub fn node(&self, key: NodeKey) -> Option<&Node> {
        self.index.get(&key).map(|&i| &self.nodes[i])
    }

    /// The node of `key`, or an error naming the dataset and the key.
    pub fn require(&self, key: NodeKey) -> Result<&Node, DatasetError> {
        self.node(key).ok_or_else(|| DatasetError::UnknownNode { path: self.path.clone(), key })
    }

    pub fn root(&self) -> Option<&Node> {
        self.node(NodeKey::ROOT)
    }

    fn octree_error(&self, problem: Corruption) -> DatasetError {
        DatasetError::Corrupt { path: self.path.join(OCTREE_FILE), problem }
    }

    /// Reads one attribute block of a node into `buf` (replacing its
    /// contents), checks the stored bytes against their checksum and, in a
    /// compressed dataset, decodes them (to exactly the node's points);
    /// returns how many bytes were read from `octree.bin`.
    pub fn read_block_into(&self, node: &Node, attribute: usize, buf: &mut Vec<u8>) -> Result<u64, DatasetError> {
        if !self.metadata.is_compressed() {
            self.read_stored(node, attribute, buf)?;
            return Ok(buf.len() as u64);
        }
        STORED.with_borrow_mut(|stored| {
            self.read_stored(node, attribute, stored)?;
            let (offset, size) = node.blocks[attribute];
            let at = &self.metadata.attributes[attribute];
            codec::decode_block(stored, node.points as usize, at.size, buf).map_err(|problem| {
                let (key, attribute, end) = (node.key, at.name.name(), offset + size);
                self.octree_error(Corruption::Decode { key, attribute, offset, end, problem })
            })?;
            Ok(size)
        })
    }

    /// Reads the stored bytes of a block into `buf` and checks them against their checksum.
    fn read_stored(&self, node: &Node, attribute: usize, buf: &mut Vec<u8>) -> Result<(), DatasetError> {
        let (offset, size) = node.blocks[attribute];
        let name = self.metadata.attributes[attribute].name.name();
        let (key, end) = (node.key, offset + size);
        buf.clear();
        buf.resize(size as usize, 0);
        self.octree.read_exact_at(buf, offset).map_err(|source| match source.kind() {
            std::io::ErrorKind::UnexpectedEof => {
                self.octree_error(Corruption::Truncated { key, attribute: name, offset, end })
            }
            _ => DatasetError::Io { path: self.path.join(OCTREE_FILE), source },
        })?;
        if let Some(&stored) = node.checksums.get(attribute) {
            let computed = super::block_checksum(buf);
            if computed != stored {
                let problem = Corruption::Checksum { key, attribute: name, offset, end, computed, stored };
                return Err(self.octree_error(problem));
            }
        }
        Ok(())
    }

    /// One attribute block of a node, checked.
    pub fn read_block(&self, node: &Node, attribute: usize) -> Result<Vec<u8>, DatasetError> {
        let mut buf = Vec::new();
        self.read_block_into(node, attribute, &mut buf)?;
        Ok(buf)
    }

    /// The block of `kind`, if the dataset stores it.
    pub fn read_attribute(&self, node: &Node, kind: AttributeKind) -> Result<Option<Vec<u8>>, DatasetError> {
        self.metadata.attribute_index(kind).map(|i| self.read_block(node, i)).transpose()
    }

    /// Reads a node's position block into `buf` and checks that every point
    /// lies inside the node (which is all a version 1 dataset can check);
    /// returns the bytes read from `octree.bin`.
    pub fn read_positions_into(&self, node: &Node, buf: &mut Vec<u8>) -> Result<u64, DatasetError> {
        let read = self.read_block_into(node, 0, buf)?;
        let g = &self.metadata.grid;
        let idx = [node.key.x, node.key.y, node.key.z];
        let extent: [u64; 3] = std::array::from_fn(|a| {
            g.node_min_rel(a, idx[a] + 1, node.key.level) - g.node_min_rel(a, idx[a], node.key.level)
        });
        for (index, p) in buf.chunks_exact(12).enumerate() {
            for a in 0..3 {
                let value = u32_at(p, 4 * a);
                if u64::from(value) >= extent[a] {
                    let axis = ['x', 'y', 'z'][a];
                    let problem = Corruption::PointOutsideNode { key: node.key, index, axis, value, extent: extent[a] };
                    return Err(self.octree_error(problem));
                }
            }
        }
        Ok(read)
    }

    /// Reads every block of every node, in file order, checking checksums and positions.
    pub fn verify(&self) -> Result<(), DatasetError> {
        let mut order: Vec<(u64, usize, usize)> = (0..self.nodes.len())
            .flat_map(|n| (0..self.metadata.attributes.len()).map(move |a| (n, a)))
            .map(|(n, a)| (self.nodes[n].blocks[a].0, n, a))
            .collect();
        order.sort_unstable();
        let mut buf = Vec::new();
        for (_, n, a) in order {
            match a {
                0 => self.read_positions_into(&self.nodes[n], &mut buf)?,
                _ => self.read_block_into(&self.nodes[n], a, &mut buf)?,
            };
        }
        Ok(())
    }

    /// Positions of a node's points as lattice coordinates relative to the cube's minimum corner.
    pub fn cube_relative_units(&self, node: &Node) -> Result<Vec<[u64; 3]>, DatasetError> {
        let base = self.metadata.grid.node_min_rel3(node.key);
        let mut block = Vec::new();
        self.read_positions_into(node, &mut block)?;
        Ok(block.chunks_exact(12).map(|p| std::array::from_fn(|a| base[a] + u64::from(u32_at(p, 4 * a)))).collect())
    }

    /// Absolute lattice coordinates (`world = units × scale + offset`) of a node's points.
    pub fn units(&self, node: &Node) -> Result<Vec<[i64; 3]>, DatasetError> {
        let min = self.metadata.grid.min_units;
        let rel = self.cube_relative_units(node)?;
        Ok(rel.into_iter().map(|r| std::array::from_fn(|a| min[a] + r[a] as i64)).collect())
    }

    /// World positions (f64) of a node's points.
    pub fn world_positions(&self, node: &Node) -> Result<Vec<[f64; 3]>, DatasetError> {
        let g = &self.metadata.grid;
        let units = self.units(node)?;
        Ok(units.into_iter().map(|u| std::array::from_fn(|a| u[a] as f64 * g.scale[a] + g.offset[a])).collect())
    }

    /// Keys of the existing children of a node.
    pub fn children(node: &Node) -> impl Iterator<Item = NodeKey> {
        let (key, mask) = (node.key, node.child_mask);
        (0..8u8).filter(move |d| mask >> d & 1 == 1).map(move |d| key.child(d))
    }
}

thread_local! {
    /// The stored bytes of a compressed block, before decoding; reused block to block.
    static STORED: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// The little-endian u32 at `at` (callers hold whole 12-byte positions).
fn u32_at(bytes: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]])
}
