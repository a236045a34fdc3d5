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
//!
//! # Pages (version 4)
//!
//! Versions 1 to 3 store all records in one breadth-first run, read whole at
//! open. Version 4 stores them in **pages** (as Potree 2's hierarchy chunks),
//! so a viewer reads the hierarchy of only the part of the scene it looks at.
//! A page holds the records of a subtree's top [`PAGE_LEVELS`] levels: the
//! page root (the subtree's root) and its descendants down to
//! `root.level + PAGE_LEVELS - 1`, breadth first. Each child of a node on the
//! page's bottom level is the root of a child page, which the page refers to:
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 4 | record count `n` |
//! | 4 | 4 | child page count `m` |
//! | 8 | `n × record size` | the records, as above (version 2 layout, with checksums) |
//! | 8 + n·r + 32·j | 32 | child page `j`: key (level u8, 3 bytes 0, x, y, z u32), byte offset (u64) in `hierarchy.bin`, byte size (u32), CRC-32 (u32) of the page's bytes |
//!
//! The root page's location (offset, size, CRC) is in `metadata.json`
//! (`hierarchy_pages`), so each page is checked against a CRC its parent
//! holds before anything in it is believed: a damaged page is an error for its
//! subtree alone. Pages are written children first, the root page last, so
//! the pages of a subtree lie together: merging datasets is a concatenation of
//! their subtrees' pages (offsets shifted) plus a new root page.

use super::NodeKey;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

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

/// Levels of the octree one hierarchy page holds (Potree 2 uses 4 too): a
/// few KB per page, and a view that needs level 12 reads four pages on its way.
pub const PAGE_LEVELS: u8 = 4;

/// Size of a page's header (record and child page counts).
pub const PAGE_HEADER_SIZE: usize = 8;

/// Size of one child page reference.
pub const PAGE_REF_SIZE: usize = 32;

/// Where one page lies in `hierarchy.bin`, and the CRC-32 of its bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct PageRef {
    pub offset: u64,
    pub size: u32,
    pub crc: u32,
}

impl PageRef {
    /// One past the page's last byte.
    pub fn end(&self) -> u64 {
        self.offset + u64::from(self.size)
    }
}

/// One page, parsed: its records (the page root first) and its child pages by root key.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Page {
    pub nodes: Vec<NodeRecord>,
    pub children: Vec<(NodeKey, PageRef)>,
}

/// The paged `hierarchy.bin` of `records` (every node of the dataset, each
/// with its checksums): the bytes, the root page and how many pages there
/// are. Child pages come before their parent, the root page last.
pub fn write_pages(records: &[NodeRecord]) -> (Vec<u8>, PageRef, u64) {
    let index: HashMap<NodeKey, usize> = records.iter().enumerate().map(|(i, r)| (r.key, i)).collect();
    let mut out = Vec::new();
    let mut pages = 0;
    let root = write_page(records, &index, NodeKey::ROOT, &mut out, &mut pages);
    (out, root, pages)
}

/// Writes the page rooted at `root` after its child pages; returns where it went.
fn write_page(
    records: &[NodeRecord],
    index: &HashMap<NodeKey, usize>,
    root: NodeKey,
    out: &mut Vec<u8>,
    pages: &mut u64,
) -> PageRef {
    let bottom = root.level + PAGE_LEVELS - 1;
    let mut members = Vec::new();
    let mut children = Vec::new();
    let mut level = vec![root];
    while !level.is_empty() {
        let mut next = Vec::new();
        for key in level {
            let Some(&i) = index.get(&key) else { continue };
            members.push(i);
            let mask = records[i].child_mask;
            for d in (0..8u8).filter(|d| mask >> d & 1 == 1) {
                if key.level == bottom {
                    children.push(key.child(d));
                } else {
                    next.push(key.child(d));
                }
            }
        }
        level = next;
    }
    let refs: Vec<(NodeKey, PageRef)> =
        children.into_iter().map(|c| (c, write_page(records, index, c, out, pages))).collect();
    let start = out.len();
    out.extend_from_slice(&(members.len() as u32).to_le_bytes());
    out.extend_from_slice(&(refs.len() as u32).to_le_bytes());
    for &i in &members {
        records[i].write_to(out);
    }
    for (key, r) in &refs {
        out.push(key.level);
        out.extend_from_slice(&[0, 0, 0]);
        for v in [key.x, key.y, key.z] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&r.offset.to_le_bytes());
        out.extend_from_slice(&r.size.to_le_bytes());
        out.extend_from_slice(&r.crc.to_le_bytes());
    }
    *pages += 1;
    PageRef { offset: start as u64, size: (out.len() - start) as u32, crc: crc32fast::hash(&out[start..]) }
}

/// Parses the page of `root` from its bytes, checked against `at` (its
/// length and CRC) and its own structure: the records are `root` and its
/// descendants on the page's levels, and the child pages sit one level
/// below. The error says what is wrong, for a message naming the page.
pub fn read_page(bytes: &[u8], at: &PageRef, root: NodeKey, attributes: usize) -> Result<Page, String> {
    if bytes.len() != at.size as usize {
        return Err(format!("{} bytes where its parent says {}", bytes.len(), at.size));
    }
    let crc = crc32fast::hash(bytes);
    if crc != at.crc {
        return Err(format!("CRC-32 {crc:08x}, but its parent says {:08x}", at.crc));
    }
    let rec = NodeRecord::record_size(attributes, true);
    let u32_at = |o: usize| u32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]);
    if bytes.len() < PAGE_HEADER_SIZE {
        return Err(format!("{} bytes, shorter than a page header", bytes.len()));
    }
    let (n, m) = (u32_at(0) as usize, u32_at(4) as usize);
    let expected = n.checked_mul(rec).and_then(|r| r.checked_add(m.checked_mul(PAGE_REF_SIZE)?)).map(|b| b + 8);
    if expected != Some(bytes.len()) {
        return Err(format!("{n} records and {m} child pages do not fill its {} bytes", bytes.len()));
    }
    let under_root = |k: NodeKey| root.contains(k);
    let nodes: Vec<NodeRecord> = (0..n)
        .map(|i| {
            let at = PAGE_HEADER_SIZE + i * rec;
            NodeRecord::read_from(&bytes[at..at + rec], attributes, true)
        })
        .collect();
    if nodes.first().map(|r| r.key) != Some(root) {
        return Err(format!("its first record is not {root}"));
    }
    if let Some(r) = nodes.iter().find(|r| r.key.level >= root.level + PAGE_LEVELS || !under_root(r.key)) {
        return Err(format!("{} does not belong on it", r.key));
    }
    let refs_at = PAGE_HEADER_SIZE + n * rec;
    let children = (0..m)
        .map(|j| {
            let o = refs_at + j * PAGE_REF_SIZE;
            let key = NodeKey { level: bytes[o], x: u32_at(o + 4), y: u32_at(o + 8), z: u32_at(o + 12) };
            let offset = u64::from(u32_at(o + 16)) | u64::from(u32_at(o + 20)) << 32;
            (key, PageRef { offset, size: u32_at(o + 24), crc: u32_at(o + 28) })
        })
        .collect::<Vec<_>>();
    if let Some((k, _)) = children.iter().find(|(k, _)| k.level != root.level + PAGE_LEVELS || !under_root(*k)) {
        return Err(format!("child page {k} does not belong under it"));
    }
    Ok(Page { nodes, children })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A full octree `depth` levels deep (every node has all 8 children).
    fn full_tree(depth: u8) -> Vec<NodeRecord> {
        let mut out = Vec::new();
        let mut level = vec![NodeKey::ROOT];
        for l in 0..depth {
            let mut next = Vec::new();
            for k in level {
                let mask = if l + 1 < depth { 0xff } else { 0 };
                out.push(NodeRecord { key: k, child_mask: mask, points: 1, blocks: vec![(0, 0)], checksums: vec![0] });
                if mask != 0 {
                    next.extend((0..8).map(|d| k.child(d)));
                }
            }
            level = next;
        }
        out
    }

    #[test]
    fn pages_hold_every_record_once_and_check_their_bytes() {
        let records = full_tree(6);
        let (bytes, root, pages) = write_pages(&records);
        assert_eq!(pages, 1 + 8 * 8 * 8 * 8, "a root page and one per level-4 node");
        assert_eq!(root.end(), bytes.len() as u64, "the root page comes last");
        let mut seen = Vec::new();
        let mut queue = vec![(NodeKey::ROOT, root)];
        while let Some((key, at)) = queue.pop() {
            let page = read_page(&bytes[at.offset as usize..at.end() as usize], &at, key, 1).unwrap();
            seen.extend(page.nodes);
            queue.extend(page.children);
        }
        assert_eq!(seen.len(), records.len());
        let mut damaged = bytes.clone();
        damaged[root.offset as usize + 9] ^= 1;
        let e = read_page(&damaged[root.offset as usize..], &root, NodeKey::ROOT, 1).unwrap_err();
        assert!(e.contains("CRC-32"), "{e}");
    }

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
