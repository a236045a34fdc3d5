//! `metadata.json`: everything needed to interpret the binary files.

use super::{AttributeKind, FieldLayout, Grid, PageRef};
use serde::{Deserialize, Serialize};

pub const FORMAT_NAME: &str = "pointao-octree";
/// The version this build writes: 2 adds a CRC-32 per node block to the
/// hierarchy records and the LAS header fields ([`HeaderFields`]); 3
/// compresses each block ([`super::codec`]); 4 stores the hierarchy in pages
/// ([`super::PAGE_LEVELS`] levels each) that a viewer reads on demand.
/// `convert --compression off` writes version 2, `--paging off` version 3.
pub const FORMAT_VERSION: u32 = 4;
/// The version of compressed datasets with one flat hierarchy (read whole).
pub const FLAT_FORMAT_VERSION: u32 = 3;
/// The version of uncompressed datasets.
pub const UNCOMPRESSED_FORMAT_VERSION: u32 = 2;
/// The oldest version this build opens (version 1: no checksums, no header fields).
pub const OLDEST_FORMAT_VERSION: u32 = 1;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Bounds {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

/// One stored attribute: its kind, bytes per point in its block, and where it
/// sits in a record of the dataset's LAS point format (for export).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct StoredAttribute {
    pub name: AttributeKind,
    /// Bytes per point in the node block.
    pub size: usize,
    /// Element type, for readers: `u32x3`, `u16`, `u16x3`, `u8`, `i8`, `i16`, `f64`, `bytes`.
    pub r#type: String,
    /// Byte offset of the field in a LAS record of `point_format`.
    pub record_offset: usize,
}

impl From<FieldLayout> for StoredAttribute {
    /// The attribute of one field of a LAS record, stored whole.
    fn from(f: FieldLayout) -> StoredAttribute {
        StoredAttribute {
            name: f.kind,
            size: f.size,
            r#type: type_name(f.kind, f.size).into(),
            record_offset: f.offset,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SourceFile {
    pub path: String,
    pub points: u64,
    pub point_format: u8,
    pub las_version: String,
    pub compressed: bool,
}

/// A VLR or EVLR carried from the input (CRS, extra-bytes description, …).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct StoredVlr {
    pub user_id: String,
    pub record_id: u16,
    pub description: String,
    pub extended: bool,
    /// The record's payload, as [`hex`] writes it.
    pub data_hex: String,
}

impl StoredVlr {
    /// The payload bytes; `None` when `data_hex` is not valid hex.
    pub fn data(&self) -> Option<Vec<u8>> {
        unhex(&self.data_hex)
    }
}

/// Lowercase hex of `bytes`, two digits a byte (how VLR payloads sit in JSON).
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The bytes of a [`hex`] string; `None` for an odd length or a non-hex digit.
pub fn unhex(s: &str) -> Option<Vec<u8>> {
    if s.len() % 2 != 0 {
        return None;
    }
    (0..s.len() / 2).map(|i| u8::from_str_radix(s.get(2 * i..2 * i + 2)?, 16).ok()).collect()
}

/// A LAS creation date: year and day of the year (1–366), as the header stores it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct CreationDate {
    pub year: u16,
    pub day_of_year: u16,
}

/// LAS header fields that carry meaning beyond the points, taken from the
/// sources at conversion so an export writes them again. From one source they
/// are its values; from several, a field all agree on is kept and any other
/// takes what the merge implies (see [`HeaderFields::merge`]).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct HeaderFields {
    /// The global encoding bits an export writes: 0 (standard GPS time rather
    /// than GPS week time), 3 (synthetic return numbers), 4 (WKT CRS).
    pub global_encoding: u16,
    pub file_source_id: u16,
    /// The project GUID, hyphenated (all zeros when the sources disagree).
    pub guid: String,
    /// The sources' creation date; `None` when they have none or disagree
    /// (an export then writes the day it runs).
    pub creation: Option<CreationDate>,
    /// The sources' system identifier; `MERGE` (as LAS 1.4 asks) when they disagree.
    pub system_identifier: String,
    /// The software that wrote the sources (an export names pointao instead).
    pub generating_software: String,
}

/// Global encoding bits kept: standard GPS time, synthetic return numbers, WKT CRS.
pub const GLOBAL_ENCODING_KEPT: u16 = 1 | 8 | 16;

impl HeaderFields {
    /// The fields of one header.
    pub fn of(h: &las::Header) -> HeaderFields {
        use chrono::Datelike;
        let mut encoding = 0;
        if h.gps_time_type().is_standard() {
            encoding |= 1;
        }
        if h.has_synthetic_return_numbers() {
            encoding |= 8;
        }
        if h.has_wkt_crs() {
            encoding |= 16;
        }
        HeaderFields {
            global_encoding: encoding,
            file_source_id: h.file_source_id(),
            guid: h.guid().hyphenated().to_string(),
            creation: h.date().and_then(|d| {
                Some(CreationDate { year: u16::try_from(d.year()).ok()?, day_of_year: d.ordinal() as u16 })
            }),
            system_identifier: h.system_identifier().to_string(),
            generating_software: h.generating_software().to_string(),
        }
    }

    /// The fields of several sources merged into one dataset: what all agree
    /// on is kept; otherwise the GPS time bit is cleared (GPS week time, the
    /// LAS default: the times are not converted), synthetic return numbers and
    /// WKT are set when any source has them, the file source ID and GUID are
    /// zero, the creation date is the day of the export, and the system
    /// identifier is `MERGE`.
    pub fn merge<'h>(headers: impl IntoIterator<Item = &'h las::Header>) -> Option<HeaderFields> {
        let mut all = headers.into_iter().map(HeaderFields::of);
        let mut m = all.next()?;
        for h in all {
            let gps = m.global_encoding & h.global_encoding & 1;
            m.global_encoding = gps | ((m.global_encoding | h.global_encoding) & (8 | 16));
            if m.file_source_id != h.file_source_id {
                m.file_source_id = 0;
            }
            if m.guid != h.guid {
                m.guid = uuid::Uuid::nil().hyphenated().to_string();
            }
            if m.creation != h.creation {
                m.creation = None;
            }
            if m.system_identifier != h.system_identifier {
                m.system_identifier = "MERGE".into();
            }
            if m.generating_software != h.generating_software {
                m.generating_software.clear();
            }
        }
        Some(m)
    }

    /// The GUID as bytes; `None` when it does not parse.
    pub fn guid(&self) -> Option<uuid::Uuid> {
        uuid::Uuid::parse_str(&self.guid).ok()
    }

    /// The creation date as a calendar date; `None` when it names no real day.
    pub fn date(&self) -> Option<chrono::NaiveDate> {
        self.creation.and_then(|c| chrono::NaiveDate::from_yo_opt(i32::from(c.year), u32::from(c.day_of_year)))
    }
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Crs {
    pub wkt: Option<String>,
    pub epsg: Option<u32>,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Settings {
    pub sampling: String,
    pub max_leaf_points: u32,
    pub max_chunk_points: u64,
    pub memory_limit: u64,
    pub threads: usize,
}

/// The paged hierarchy of a version 4 dataset ([`super::hierarchy`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct HierarchyPages {
    /// Octree levels per page.
    pub levels_per_page: u8,
    /// Number of pages.
    pub pages: u64,
    /// Size of `hierarchy.bin`.
    pub bytes: u64,
    /// The root page, which opening a dataset reads (the last in the file).
    pub root: PageRef,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metadata {
    pub format: String,
    pub version: u32,
    pub points: u64,
    /// Tight bounds of the points themselves.
    pub bounds: Option<Bounds>,
    /// The octree cube and its integer lattice.
    pub grid: Grid,
    /// Minimum point distance at the root; halves per level.
    pub root_spacing: f64,
    /// LAS point format the stored fields follow (0–10).
    pub point_format: u8,
    /// LAS version of the input (major.minor), used again on export.
    pub las_version: String,
    /// Extra bytes per point in the LAS records (whether or not stored).
    pub extra_bytes: usize,
    pub attributes: Vec<StoredAttribute>,
    pub nodes: u64,
    /// Number of levels (deepest level + 1).
    pub levels: u32,
    pub hierarchy_record_size: usize,
    /// Version 4: where the pages of `hierarchy.bin` are; absent before.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hierarchy_pages: Option<HierarchyPages>,
    pub octree_bytes: u64,
    pub sources: Vec<SourceFile>,
    pub crs: Option<Crs>,
    pub vlrs: Vec<StoredVlr>,
    /// The sources' header fields (version 2; absent in version 1 datasets).
    #[serde(default)]
    pub header: Option<HeaderFields>,
    pub settings: Settings,
}

impl Metadata {
    /// Whether the hierarchy records carry block checksums (version 2 on).
    pub fn has_checksums(&self) -> bool {
        self.version >= 2
    }

    /// Whether node blocks are compressed ([`super::codec`]; version 3 on).
    pub fn is_compressed(&self) -> bool {
        self.version >= 3
    }

    /// Whether the hierarchy is stored in pages (version 4 on).
    pub fn is_paged(&self) -> bool {
        self.version >= 4
    }

    /// Minimum point distance (world units) at `level`: the root spacing halved per level.
    pub fn spacing(&self, level: u8) -> f64 {
        self.root_spacing / f64::from(1u32 << level)
    }

    /// Index of an attribute in the node records, if stored.
    pub fn attribute_index(&self, kind: AttributeKind) -> Option<usize> {
        self.attributes.iter().position(|a| a.name == kind)
    }
}

/// Element type name of an attribute of `size` bytes in `format`.
pub fn type_name(kind: AttributeKind, size: usize) -> &'static str {
    match (kind, size) {
        (AttributeKind::Position, _) => "u32x3",
        (AttributeKind::Rgb, _) => "u16x3",
        (AttributeKind::GpsTime, _) => "f64",
        (AttributeKind::ScanAngle, 1) => "i8",
        (AttributeKind::ScanAngle, _) => "i16",
        (AttributeKind::Intensity | AttributeKind::PointSourceId | AttributeKind::Nir, _) => "u16",
        (AttributeKind::Returns, 2) => "u8x2",
        (AttributeKind::Returns | AttributeKind::Classification | AttributeKind::UserData, _) => "u8",
        (AttributeKind::Waveform | AttributeKind::ExtraBytes, _) => "bytes",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hex_round_trips_and_refuses_broken_text() {
        let bytes = [0u8, 1, 0xab, 0xff];
        assert_eq!(hex(&bytes), "0001abff");
        assert_eq!(unhex("0001abff").as_deref(), Some(&bytes[..]));
        assert_eq!(unhex("0001a"), None);
        assert_eq!(unhex("zz"), None);
    }

    #[test]
    fn merged_header_fields_keep_what_all_agree_on() {
        let mut a = las::Builder::from((1, 4));
        a.gps_time_type = las::GpsTimeType::Standard;
        a.file_source_id = 7;
        a.system_identifier = "ALS80".into();
        a.date = chrono::NaiveDate::from_yo_opt(2021, 45);
        let mut b = a.clone();
        let (ha, hb) = (a.into_header().unwrap(), b.clone().into_header().unwrap());
        assert_eq!(HeaderFields::merge([&ha, &hb]), Some(HeaderFields::of(&ha)));
        b.gps_time_type = las::GpsTimeType::Week;
        b.file_source_id = 8;
        b.system_identifier = "ALS70".into();
        b.has_synthetic_return_numbers = true;
        let hb = b.into_header().unwrap();
        let m = HeaderFields::merge([&ha, &hb]).unwrap();
        assert_eq!((m.global_encoding, m.file_source_id, m.system_identifier.as_str()), (8, 0, "MERGE"));
        assert_eq!(m.date(), chrono::NaiveDate::from_yo_opt(2021, 45));
    }
}
