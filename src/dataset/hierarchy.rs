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
//! | 24 + 16·A + 4·i | 4 | version 2: CRC-32 (IEEE) of attribute `i`'s block |
//!
//! Attributes are numbered as in `metadata.json`; `A` is their number. The
//! record size is `24 + 20 × A` in version 2 (`24 + 16 × A` in version 1,
//! which has no checksums) and is also stated in the metadata. The checksums
//! are per block, not per node, so a reader that decodes two attributes of a
//! node verifies exactly the bytes it reads.

use super::NodeKey;

/// Size of the fixed part of a record, before the per-attribute blocks.
pub const RECORD_HEADER_SIZE: usize = 24;

/// CRC-32 (IEEE) of a block, as version 2 records store it.
pub fn block_checksum(bytes: &[u8]) -> u32 {
    crc32fast::hash(bytes)
}

/// One node's entry in the hierarchy.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeRecord {
    pub key: NodeKey,
    pub child_mask: u8,
    pub points: u32,
    /// (offset, size) in `octree.bin` per stored attribute.
    pub blocks: Vec<(u64, u64)>,
    /// CRC-32 per block ([`block_checksum`]); empty in version 1 datasets.
    pub checksums: Vec<u32>,
}

impl NodeRecord {
    /// Record size of `attributes` blocks, with or without checksums (version 2 or 1).
    pub fn record_size(attributes: usize, checksums: bool) -> usize {
        RECORD_HEADER_SIZE + attributes * if checksums { 20 } else { 16 }
    }

    /// Appends the record; with checksums when the record has them (version 2).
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
        for crc in &self.checksums {
            out.extend_from_slice(&crc.to_le_bytes());
        }
    }

    /// Parses one record of `attributes` blocks; `bytes` must be exactly one
    /// record long ([`NodeRecord::record_size`]).
    pub fn read_from(bytes: &[u8], attributes: usize, checksums: bool) -> NodeRecord {
        debug_assert_eq!(bytes.len(), Self::record_size(attributes, checksums));
        let u32_at = |o: usize| u32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]);
        let u64_at = |o: usize| u64::from(u32_at(o)) | u64::from(u32_at(o + 4)) << 32;
        let sums = RECORD_HEADER_SIZE + 16 * attributes;
        NodeRecord {
            key: NodeKey { level: bytes[0], x: u32_at(4), y: u32_at(8), z: u32_at(12) },
            child_mask: bytes[1],
            points: u32_at(16),
            blocks: (0..attributes).map(|i| (u64_at(24 + 16 * i), u64_at(32 + 16 * i))).collect(),
            checksums: if checksums { (0..attributes).map(|i| u32_at(sums + 4 * i)).collect() } else { Vec::new() },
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
            checksums: vec![0xdead_beef, 7],
        };
        let mut bytes = Vec::new();
        r.write_to(&mut bytes);
        assert_eq!(bytes.len(), NodeRecord::record_size(2, true));
        assert_eq!(NodeRecord::read_from(&bytes, 2, true), r);
    }

    #[test]
    fn version_1_records_have_no_checksums() {
        let r = NodeRecord {
            key: NodeKey { level: 1, x: 1, y: 0, z: 1 },
            child_mask: 0,
            points: 3,
            blocks: vec![(36, 36)],
            checksums: Vec::new(),
        };
        let mut bytes = Vec::new();
        r.write_to(&mut bytes);
        assert_eq!(bytes.len(), NodeRecord::record_size(1, false));
        assert_eq!(NodeRecord::read_from(&bytes, 1, false), r);
    }

    #[test]
    fn checksum_is_crc32_ieee() {
        assert_eq!(block_checksum(b"123456789"), 0xcbf4_3926);
        assert_eq!(block_checksum(&[]), 0);
    }
}
