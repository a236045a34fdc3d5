//! The output schema: one LAS point format, scale and offset for all input tiles,
//! and the adapter that turns each tile's records into it.
//!
//! Tiles that already share the schema's format are copied byte for byte (the
//! fast path, and the usual case). Tiles of another format go through the `las`
//! crate's point model once (`las::Point`), which converts between legacy and
//! extended fields. Coordinates are re-quantised onto the output lattice; with
//! equal scale and offset that is the identity, so positions stay lossless.

use super::ConvertError;
use crate::dataset::{record_layout, AttributeKind, FieldLayout};
use crate::las::InputFile;
use las::point::Format;
use las::Transform;

/// The common record layout of a conversion.
#[derive(Debug, Clone)]
pub struct Schema {
    pub format_id: u8,
    pub format: Format,
    pub extra_bytes: usize,
    pub record_len: usize,
    /// All fields of the format.
    pub layout: Vec<FieldLayout>,
    /// Fields stored in the dataset, position first.
    pub stored: Vec<FieldLayout>,
    pub scale: [f64; 3],
    pub offset: [f64; 3],
    pub las_version: (u8, u8),
    /// Warnings for the user (dropped extra bytes, merged formats).
    pub notes: Vec<String>,
}

fn format_from_flags(extended: bool, gps: bool, color: bool, nir: bool, wave: bool) -> u8 {
    if extended || nir {
        match (color || nir, nir, wave) {
            (false, _, false) => 6,
            (true, false, false) => 7,
            (true, true, false) => 8,
            (false, _, true) => 9,
            (true, _, true) => 10,
        }
    } else {
        match (gps || wave, color, wave) {
            (false, false, _) => 0,
            (true, false, false) => 1,
            (false, true, _) => 2,
            (true, true, false) => 3,
            (true, false, true) => 4,
            (true, true, true) => 5,
        }
    }
}

impl Schema {
    /// The schema for `inputs`, storing `wanted` attributes (`None`: all the inputs have).
    pub fn for_inputs(inputs: &[InputFile], wanted: Option<&[AttributeKind]>) -> Result<Schema, ConvertError> {
        let mut notes = Vec::new();
        let formats: Vec<Format> = inputs.iter().map(|f| f.format()).collect();
        let any = |f: fn(&Format) -> bool| formats.iter().any(f);
        let format_id = if formats.windows(2).all(|w| w[0].to_u8().ok() == w[1].to_u8().ok()) && !formats.is_empty() {
            inputs[0].format_id
        } else {
            let id = format_from_flags(
                any(|f| f.is_extended),
                any(|f| f.has_gps_time),
                any(|f| f.has_color),
                any(|f| f.has_nir),
                any(|f| f.has_waveform),
            );
            notes.push(format!("inputs have different point formats; all are converted to point format {id}"));
            id
        };
        // Extra bytes are kept only if every tile describes them identically.
        let eb = |f: &InputFile| {
            let vlr =
                f.header.all_vlrs().find(|v| v.user_id == "LASF_Spec" && v.record_id == 4).map(|v| v.data.clone());
            (f.format().extra_bytes, vlr)
        };
        let first_eb = inputs.first().map(eb).unwrap_or((0, None));
        let extra_bytes = if inputs.iter().all(|f| eb(f) == first_eb) {
            usize::from(first_eb.0)
        } else {
            notes.push("inputs describe their extra bytes differently; extra bytes are dropped".into());
            0
        };
        let mut format = Format::new(format_id).expect("format ids 0–10 are valid");
        format.extra_bytes = extra_bytes as u16;
        let layout = record_layout(format_id, extra_bytes);
        let stored: Vec<FieldLayout> = layout
            .iter()
            .copied()
            .filter(|f| f.kind == AttributeKind::Position || wanted.is_none_or(|w| w.contains(&f.kind)))
            .collect();
        if let Some(w) = wanted {
            for k in w {
                if !layout.iter().any(|f| f.kind == *k) {
                    notes.push(format!("attribute {} is not in point format {format_id}; skipped", k.name()));
                }
            }
        }
        // The finest scale of all tiles keeps every tile's points on the lattice.
        let t = |f: &InputFile| {
            let t = f.transforms();
            [t.x, t.y, t.z]
        };
        let first = inputs.first().map(t).unwrap_or([Transform { scale: 0.001, offset: 0.0 }; 3]);
        let scale: [f64; 3] =
            std::array::from_fn(|a| inputs.iter().map(|f| t(f)[a].scale).fold(first[a].scale, f64::min));
        let offset: [f64; 3] = std::array::from_fn(|a| first[a].offset);
        if inputs.iter().any(|f| t(f).iter().zip(&first).any(|(x, y)| x != y)) {
            notes.push(format!("inputs have different scales or offsets; the dataset uses scale {scale:?}"));
        }
        let las_version = inputs
            .iter()
            .map(|f| {
                let v = f.header.version();
                (v.major, v.minor)
            })
            .max()
            .unwrap_or((1, 4));
        let las_version = if format_id >= 6 { las_version.max((1, 4)) } else { las_version.max((1, 2)) };
        Ok(Schema {
            format_id,
            format,
            extra_bytes,
            record_len: usize::from(format.len()),
            layout,
            stored,
            scale,
            offset,
            las_version,
            notes,
        })
    }

    /// The adapter for one input tile.
    pub fn adapter(&self, input: &InputFile) -> Adapter {
        let t = input.transforms();
        let tr = [t.x, t.y, t.z];
        let identity = (0..3).all(|a| tr[a].scale == self.scale[a] && tr[a].offset == self.offset[a]);
        Adapter {
            copy: input.format_id == self.format_id && input.record_len == self.record_len,
            identity,
            transforms: *t,
            in_format: input.format(),
            out_format: self.format,
            scale: self.scale,
            offset: self.offset,
        }
    }
}

/// Turns one tile's raw records into the schema's records and lattice.
#[derive(Debug, Clone)]
pub struct Adapter {
    copy: bool,
    identity: bool,
    transforms: las::Vector<Transform>,
    in_format: Format,
    out_format: Format,
    scale: [f64; 3],
    offset: [f64; 3],
}

impl Adapter {
    /// Output lattice coordinates of a raw input record.
    #[inline]
    pub fn units(&self, rec: &[u8]) -> [i64; 3] {
        let raw: [i32; 3] = std::array::from_fn(|a| i32::from_le_bytes(rec[a * 4..a * 4 + 4].try_into().unwrap()));
        if self.identity {
            return raw.map(i64::from);
        }
        let t = [self.transforms.x, self.transforms.y, self.transforms.z];
        std::array::from_fn(|a| ((t[a].direct(raw[a]) - self.offset[a]) / self.scale[a]).round() as i64)
    }

    /// Writes the schema's record for `rec` into `out` (its XYZ slot is left for the caller).
    pub fn record(&self, rec: &[u8], out: &mut [u8]) -> Result<(), las::Error> {
        if self.copy {
            out.copy_from_slice(rec);
            return Ok(());
        }
        let raw = las::raw::Point::read_from(rec, &self.in_format)?;
        let mut point = las::Point::new(raw, &self.transforms);
        point.extra_bytes.resize(usize::from(self.out_format.extra_bytes), 0);
        if !self.out_format.has_gps_time {
            point.gps_time = None;
        } else if point.gps_time.is_none() {
            point.gps_time = Some(0.0);
        }
        if !self.out_format.has_color {
            point.color = None;
        } else if point.color.is_none() {
            point.color = Some(las::Color::default());
        }
        if !self.out_format.has_nir {
            point.nir = None;
        } else if point.nir.is_none() {
            point.nir = Some(0);
        }
        if !self.out_format.has_waveform {
            point.waveform = None;
        } else if point.waveform.is_none() {
            point.waveform = Some(las::raw::point::Waveform::default());
        }
        let raw = point.into_raw(&self.transforms)?;
        let mut cursor = std::io::Cursor::new(out);
        raw.write_to(&mut cursor, &self.out_format)
    }
}
