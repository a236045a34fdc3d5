//! Decoding LAZ once: the count pass spills decoded records to a plain LAS file.
//!
//! LAZ decoding is the slowest part of converting compressed input (about
//! 1–3 M points/s per core), and the converter reads its input twice (count,
//! then distribute). So while counting, each batch of a LAZ tile is also
//! written, decoded, into `decoded-N.las` in the staging folder, at the
//! batch's own offset; the distribute pass then reads that file instead of
//! decoding again. The spill's header is the tile's own, with the
//! compression bit cleared and its EVLRs dropped (they follow the points in
//! the original and are kept from there). It costs the tile's uncompressed
//! size on disk until the distribute pass ends.

use super::ConvertError;
use crate::input::InputFile;
use std::fs::File;
use std::io::Write;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};

/// Byte offsets in a LAS header (LAS 1.4 R15, table 3).
const POINT_FORMAT_AT: usize = 104;
const EVLR_START_AT: usize = 235;
const EVLR_END: usize = 247;

/// An open spill file receiving a tile's decoded records.
pub struct Spill {
    pub path: PathBuf,
    file: File,
    data_start: u64,
    record_len: u64,
}

impl Spill {
    /// Creates the spill for `input` in `dir`, writing its header.
    pub fn create(input: &InputFile, dir: &Path, index: usize) -> Result<Spill, ConvertError> {
        let path = dir.join(format!("decoded-{index:04}.las"));
        let raw = las::raw::Header::read_from(&input.read_prefix(input.header_len())?[..])
            .map_err(|source| crate::input::InputError::Las { path: input.path.clone(), source })?;
        let data_start = u64::from(raw.offset_to_point_data);
        let mut header = input.read_prefix(data_start as usize)?;
        header[POINT_FORMAT_AT] &= 0x3f;
        if header.len() >= EVLR_END && raw.version.minor >= 4 {
            header[EVLR_START_AT..EVLR_END].fill(0);
        }
        let mut file = File::create(&path).map_err(|e| ConvertError::output(&path, e))?;
        file.write_all(&header).map_err(|e| ConvertError::output(&path, e))?;
        Ok(Spill { path, file, data_start, record_len: input.record_len as u64 })
    }

    /// Writes decoded records starting at point `first`.
    pub fn write(&self, first: u64, records: &[u8]) -> Result<(), ConvertError> {
        self.file
            .write_all_at(records, self.data_start + first * self.record_len)
            .map_err(|e| ConvertError::output(&self.path, e))
    }

    /// Opens the finished spill as an input.
    pub fn reopen(&self) -> Result<InputFile, ConvertError> {
        Ok(InputFile::open(&self.path)?)
    }
}
