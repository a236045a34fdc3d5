//! `hierarchy.bin`: one fixed-size little-endian record per node, breadth first.
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0  | 1 | level |
//! | 1  | 1 | child mask (bit d set: child `d` exists; d = x·4 + y·2 + z) |
//! | 2  | 2 | reserved, 0 |
//! | 4  | 4 | x (cell index at this level) |
//! | 8  | 4 | y |
//! | 12 | 4 | z |
//! | 16 | 4 | point count |
//! | 20 | 4 | reserved, 0 |
//! | 24 + 16·i | 8 | byte offset in `octree.bin` of attribute `i`'s block |
//! | 32 + 16·i | 8 | byte size of that block |
//!
//! Attributes are numbered as in `metadata.json`. The record size is
//! `24 + 16 × attributes` and is also stated in the metadata.

use super::NodeKey;

/// Size of the fixed part of a record, before the per-attribute blocks.
pub const RECORD_HEADER_SIZE: usize = 24;

/// One node's entry in the hierarchy.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeRecord {
    pub key: NodeKey,
    pub child_mask: u8,
    pub points: u32,
    /// (offset, size) in `octree.bin` per stored attribute.
    pub blocks: Vec<(u64, u64)>,
}

impl NodeRecord {
    pub fn record_size(attributes: usize) -> usize {
        RECORD_HEADER_SIZE + 16 * attributes
    }

    pub fn write_to(&self, out: &mut Vec<u8>) {
        out.push(self.key.level);
        out.push(self.child_mask);
        out.extend_from_slice(&[0, 0]);
        for v in [self.key.x, self.key.y, self.key.z, self.points, 0] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for &(offset, size) in &self.blocks {
            out.extend_from_slice(&offset.to_le_bytes());
            out.extend_from_slice(&size.to_le_bytes());
        }
    }

    /// Parses one record of `attributes` blocks; `bytes` must be exactly one record long.
    pub fn read_from(bytes: &[u8], attributes: usize) -> NodeRecord {
        debug_assert_eq!(bytes.len(), Self::record_size(attributes));
        let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
        let u64_at = |o: usize| u64::from_le_bytes(bytes[o..o + 8].try_into().unwrap());
        NodeRecord {
            key: NodeKey { level: bytes[0], x: u32_at(4), y: u32_at(8), z: u32_at(12) },
            child_mask: bytes[1],
            points: u32_at(16),
            blocks: (0..attributes).map(|i| (u64_at(24 + 16 * i), u64_at(32 + 16 * i))).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn record_round_trip() {
        let r = NodeRecord {
            key: NodeKey { level: 3, x: 7, y: 1, z: 4 },
            child_mask: 0b1010_0001,
            points: 12345,
            blocks: vec![(0, 12 * 12345), (u64::MAX - 5, 2)],
        };
        let mut bytes = Vec::new();
        r.write_to(&mut bytes);
        assert_eq!(bytes.len(), NodeRecord::record_size(2));
        assert_eq!(NodeRecord::read_from(&bytes, 2), r);
    }
}
