//! The attributes a dataset can store, and where each lives in a LAS record.
//!
//! A dataset keeps the LAS fields of its points byte for byte (lossless), but
//! splits them per attribute (structure of arrays), so a reader that colours
//! by intensity never touches RGB. This table is the single place that knows
//! the LAS 1.4 record layouts of point formats 0–10.

use super::codec::{Content, Filter};
use serde::{Deserialize, Serialize};

/// One stored attribute kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum AttributeKind {
    /// 3 × u32: x, y, z in units of the scale, relative to the node's minimum corner.
    Position,
    Intensity,
    /// Return number and number of returns; formats 6–10 add the flags byte
    /// (classification flags, scanner channel, scan direction, edge of flight line).
    Returns,
    /// Formats 0–5: class in the low 5 bits, synthetic/key-point/withheld flags above.
    Classification,
    /// Formats 0–5: i8 degrees; formats 6–10: i16 in 0.006° steps.
    ScanAngle,
    UserData,
    PointSourceId,
    GpsTime,
    /// 3 × u16: red, green, blue.
    Rgb,
    Nir,
    /// Wave packet descriptor (29 bytes).
    Waveform,
    /// Bytes past the standard fields, described by the Extra Bytes VLR.
    ExtraBytes,
}

impl AttributeKind {
    pub const ALL: [AttributeKind; 12] = [
        AttributeKind::Position,
        AttributeKind::Intensity,
        AttributeKind::Returns,
        AttributeKind::Classification,
        AttributeKind::ScanAngle,
        AttributeKind::UserData,
        AttributeKind::PointSourceId,
        AttributeKind::GpsTime,
        AttributeKind::Rgb,
        AttributeKind::Nir,
        AttributeKind::Waveform,
        AttributeKind::ExtraBytes,
    ];

    pub fn name(self) -> &'static str {
        match self {
            AttributeKind::Position => "position",
            AttributeKind::Intensity => "intensity",
            AttributeKind::Returns => "returns",
            AttributeKind::Classification => "classification",
            AttributeKind::ScanAngle => "scan_angle",
            AttributeKind::UserData => "user_data",
            AttributeKind::PointSourceId => "point_source_id",
            AttributeKind::GpsTime => "gps_time",
            AttributeKind::Rgb => "rgb",
            AttributeKind::Nir => "nir",
            AttributeKind::Waveform => "waveform",
            AttributeKind::ExtraBytes => "extra_bytes",
        }
    }

    /// How a block of this attribute (`size` bytes a point) is compressed in
    /// version 3: numbers that change slowly between neighbouring points are
    /// delta-coded, colour channels predicted from each other, flags and
    /// codes (returns, classes, user data, source IDs, waveform, extra
    /// bytes) only shuffled into byte planes.
    pub fn content(self, size: usize) -> Content {
        Content::Values(match self {
            AttributeKind::Position => return Content::Positions,
            AttributeKind::Intensity | AttributeKind::Nir => Filter::Delta2,
            AttributeKind::ScanAngle if size == 1 => Filter::Delta1,
            AttributeKind::ScanAngle => Filter::Delta2,
            AttributeKind::GpsTime => Filter::Delta8,
            AttributeKind::Rgb => Filter::Channels,
            AttributeKind::Returns
            | AttributeKind::Classification
            | AttributeKind::UserData
            | AttributeKind::PointSourceId
            | AttributeKind::Waveform
            | AttributeKind::ExtraBytes => Filter::None,
        })
    }

    pub fn from_name(name: &str) -> Option<AttributeKind> {
        let name = name.trim().to_ascii_lowercase();
        let alias = match name.as_str() {
            "xyz" | "positions" => "position",
            "color" | "colour" | "rgb" => "rgb",
            "class" | "classes" => "classification",
            "extra" | "extrabytes" => "extra_bytes",
            "time" | "gpstime" => "gps_time",
            other => other,
        };
        Self::ALL.into_iter().find(|k| k.name() == alias)
    }
}

/// Where an attribute sits in a record: byte offset and size, and its element type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct FieldLayout {
    pub kind: AttributeKind,
    pub offset: usize,
    pub size: usize,
}

/// The fields of a LAS point format (0–10) with `extra` extra bytes, in record order.
/// `Position` covers bytes 0..12 (X, Y, Z as i32 in the file).
pub fn record_layout(format: u8, extra: usize) -> Vec<FieldLayout> {
    use AttributeKind::*;
    let mut fields: Vec<(AttributeKind, usize)> = Vec::new();
    let extended = format >= 6;
    fields.push((Position, 12));
    fields.push((Intensity, 2));
    if extended {
        fields.push((Returns, 2));
        fields.push((Classification, 1));
        fields.push((UserData, 1));
        fields.push((ScanAngle, 2));
        fields.push((PointSourceId, 2));
        fields.push((GpsTime, 8));
    } else {
        fields.push((Returns, 1));
        fields.push((Classification, 1));
        fields.push((ScanAngle, 1));
        fields.push((UserData, 1));
        fields.push((PointSourceId, 2));
        if matches!(format, 1 | 3 | 4 | 5) {
            fields.push((GpsTime, 8));
        }
    }
    if matches!(format, 2 | 3 | 5 | 7 | 8 | 10) {
        fields.push((Rgb, 6));
    }
    if matches!(format, 8 | 10) {
        fields.push((Nir, 2));
    }
    if matches!(format, 4 | 5 | 9 | 10) {
        fields.push((Waveform, 29));
    }
    if extra > 0 {
        fields.push((ExtraBytes, extra));
    }
    let mut offset = 0;
    fields
        .into_iter()
        .map(|(kind, size)| {
            let f = FieldLayout { kind, offset, size };
            offset += size;
            f
        })
        .collect()
}

/// Record length of a point format with `extra` extra bytes.
pub fn record_len(format: u8, extra: usize) -> usize {
    record_layout(format, extra).iter().map(|f| f.size).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layouts_match_las_record_lengths() {
        for format in 0..=10u8 {
            let las = las::point::Format::new(format).unwrap();
            assert_eq!(record_len(format, 0), usize::from(las.len()), "format {format}");
            assert_eq!(record_len(format, 5), usize::from(las.len()) + 5);
        }
    }

    #[test]
    fn names_round_trip() {
        for k in AttributeKind::ALL {
            assert_eq!(AttributeKind::from_name(k.name()), Some(k));
        }
        assert_eq!(AttributeKind::from_name("Colour"), Some(AttributeKind::Rgb));
        assert_eq!(AttributeKind::from_name("bogus"), None);
    }
}
