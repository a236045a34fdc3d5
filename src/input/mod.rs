//! Reading LAS 1.0–1.4 and LAZ input, in batches of raw point records.
//!
//! Every input is opened through [`InputFile::open`], which checks the header
//! against the file before a single point is read (signature, scale, point
//! format, LAZ compressor, whether the point data fits in the file), so a bad
//! tile is rejected with one line naming the file and the problem instead of
//! failing half-way through a conversion. Points are then read in batches into
//! a reused [`las::PointData`] slab: memory stays flat for any file size, and
//! LAZ chunks are decompressed in parallel by the `laz` crate.
//!
//! What is legal but suspicious (a LAS 1.4 legacy point count that disagrees
//! with the 64-bit count, bytes after the declared points that nothing
//! explains) is read the way laspy and PDAL read it and reported in
//! [`InputFile::warnings`].

use crate::dataset::source::{ByteSource, SourceReader};
use las::{point::Format, PointData, PointDataBuilder, Reader, Transform, Vector, Vlr};
use std::fs::File;
use std::io::{self, BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// LASzip VLR identity (user id and record id), as in the LASzip spec.
const LASZIP_USER_ID: &str = "laszip encoded";
const LASZIP_RECORD_ID: u16 = 22204;

/// Bytes of the legacy (32-bit) point count in every LAS header.
const LEGACY_COUNT: std::ops::Range<u64> = 107..111;

/// Why an input file cannot be used. Every message names the file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum InputError {
    #[error("cannot open {}: {source}", path.display())]
    Open { path: PathBuf, source: std::io::Error },
    #[error("{}: not a LAS/LAZ file (signature {signature:?}, expected \"LASF\")", path.display())]
    NotLas { path: PathBuf, signature: String },
    #[error("{}: invalid LAS header: {reason}", path.display())]
    Header { path: PathBuf, reason: String },
    #[error("{}: invalid {axis} scale {} (must be finite and > 0)", path.display(), crate::progress::number(*scale))]
    Scale { path: PathBuf, axis: char, scale: f64 },
    #[error("{}: invalid {axis} offset {} (must be finite)", path.display(), crate::progress::number(*offset))]
    Offset { path: PathBuf, axis: char, offset: f64 },
    #[error("{}: unsupported point format {format} (LAS knows 0–10)", path.display())]
    PointFormat { path: PathBuf, format: u8 },
    #[error(
        "{}: truncated or wrong point count: the header says {expected} points \
         ({need} bytes of point data) but only {have} bytes follow the header",
        path.display()
    )]
    Truncated { path: PathBuf, expected: u64, need: u64, have: u64 },
    #[error(
        "{}: the header's point record length is {record_len} bytes (point format {format} and extra bytes), \
         but the point data holds exactly {points} records of {found} bytes: the record length or the extra-bytes \
         description is wrong",
        path.display()
    )]
    RecordLength { path: PathBuf, record_len: u16, format: u8, points: u64, found: u64 },
    #[error(
        "{}: wrong point count: the header says {expected} points but the point data holds {found}",
        path.display()
    )]
    CountMismatch { path: PathBuf, expected: u64, found: u64 },
    #[error("{}: compressed point format but no LASzip VLR", path.display())]
    MissingLaszipVlr { path: PathBuf },
    #[error(
        "{}: unsupported LAZ compressor {compressor} (supported: 2 pointwise-chunked, 3 layered-chunked)",
        path.display()
    )]
    LazCompressor { path: PathBuf, compressor: u16 },
    #[error("{}: unreadable LASzip VLR: {reason}", path.display())]
    LazVlr { path: PathBuf, reason: String },
    #[error("{}: cannot decode points from index {at}: {reason}", path.display())]
    Decode { path: PathBuf, at: u64, reason: String },
    #[error("{}: {source}", path.display())]
    Las { path: PathBuf, source: las::Error },
    /// An input at a URL that cannot be read (the message names the URL).
    #[error(transparent)]
    Remote(#[from] crate::remote::RemoteError),
}

/// Bytes a request of a remote input's point data asks for: few requests,
/// each long enough that its round trip is small beside its transfer.
const REMOTE_READ_AHEAD: u64 = 8 << 20;

/// Where an input's bytes are: the file at its path, or an object at its URL.
#[derive(Clone)]
struct InputSource(Option<Arc<ByteSource>>);

impl std::fmt::Debug for InputSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_some() { "remote" } else { "local" })
    }
}

/// A (min, max) box in world coordinates.
pub type WorldBox = ([f64; 3], [f64; 3]);

/// An input file whose header has been checked against its contents.
#[derive(Debug, Clone)]
pub struct InputFile {
    pub path: PathBuf,
    pub header: las::Header,
    /// Point format number 0–10.
    pub format_id: u8,
    /// Bytes per point record (base format plus extra bytes).
    pub record_len: usize,
    pub compressed: bool,
    /// Legal but suspicious things about the file, one line each, naming it.
    pub warnings: Vec<String>,
    /// Whether the legacy point count is hidden from the `las` crate, which
    /// would otherwise read only that many points (see [`CountPatch`]).
    override_legacy_count: bool,
    /// The file's length in bytes.
    pub bytes: u64,
    source: InputSource,
}

impl InputFile {
    /// Opens and validates `path`. Nothing is read past the headers and VLRs,
    /// except for LAZ, where the chunk table is checked against the point count.
    /// A `path` that is a URL (`s3://bucket/tile.laz`, `https://…`) is read
    /// by range requests through the store of its server or bucket.
    pub fn open(path: &Path) -> Result<InputFile, InputError> {
        if !crate::remote::is_url(path) {
            return InputFile::open_from(path, || File::open(path));
        }
        let url = path.to_string_lossy();
        let store = crate::remote::shared_store(&url)?;
        let source = Arc::new(ByteSource::remote(&store, &url)?);
        let input = InputFile::open_from(path, || Ok(SourceReader::new(&*source)))?;
        Ok(InputFile { source: InputSource(Some(source)), ..input })
    }

    /// [`InputFile::open`] of the bytes `open` reads (a remote COPC file's),
    /// `path` naming them in errors; `open` is called once for each pass over the headers.
    pub fn open_from<R: Read + Seek>(path: &Path, open: impl Fn() -> io::Result<R>) -> Result<InputFile, InputError> {
        let p = || path.to_path_buf();
        let mut file = open().map_err(|source| InputError::Open { path: p(), source })?;
        let file_len = file.seek(SeekFrom::End(0)).map_err(|source| InputError::Open { path: p(), source })?;
        file.seek(SeekFrom::Start(0)).map_err(|source| InputError::Open { path: p(), source })?;
        let mut sig = [0u8; 4];
        let short = match file.read_exact(&mut sig) {
            Ok(()) => false,
            Err(e) if e.kind() == io::ErrorKind::UnexpectedEof => true,
            // A read that failed (a remote object's server) is no wrong signature.
            Err(source) => return Err(InputError::Open { path: p(), source }),
        };
        if short || &sig != b"LASF" {
            let signature = String::from_utf8_lossy(&sig[..(file_len.min(4) as usize)]).into_owned();
            return Err(InputError::NotLas { path: p(), signature });
        }
        file.seek(SeekFrom::Start(0)).map_err(|source| InputError::Open { path: p(), source })?;
        let raw = las::raw::Header::read_from(BufReader::new(&mut file)).map_err(|e| {
            let reason = match &e {
                las::Error::Io(io) if io.kind() == std::io::ErrorKind::UnexpectedEof => {
                    format!("the file ends inside its header ({file_len} bytes; a LAS header takes at least 227)")
                }
                _ => e.to_string(),
            };
            InputError::Header { path: p(), reason }
        })?;
        let format_byte = raw.point_data_record_format;
        let compressed = format_byte & 0x80 != 0 || format_byte & 0x40 != 0;
        let format_id = format_byte & 0x3f;
        if format_id > 10 {
            return Err(InputError::PointFormat { path: p(), format: format_id });
        }
        let scales = [raw.x_scale_factor, raw.y_scale_factor, raw.z_scale_factor];
        let offsets = [raw.x_offset, raw.y_offset, raw.z_offset];
        let mut warnings = Vec::new();
        for (i, axis) in ['x', 'y', 'z'].into_iter().enumerate() {
            if !(scales[i].is_finite() && scales[i] > 0.0) {
                return Err(InputError::Scale { path: p(), axis, scale: scales[i] });
            }
            if !offsets[i].is_finite() {
                return Err(InputError::Offset { path: p(), axis, offset: offsets[i] });
            }
            // Legal, and lossless here (points stay integers), but every
            // reader that computes `raw × scale + offset` in f64 sees
            // neighbouring points at one coordinate.
            let gap = ulp(offsets[i].abs());
            if gap > scales[i] {
                warnings.push(format!(
                    "{}: {axis} offset {:e} is so large that f64 coordinates near it are {gap:e} apart, \
                     more than the scale {:e}: neighbouring points collapse to one coordinate",
                    path.display(),
                    offsets[i],
                    scales[i]
                ));
            }
        }
        let base_len = Format::new(format_id).map(|f| f.len()).unwrap_or(0);
        if raw.point_data_record_length < base_len {
            return Err(InputError::Header {
                path: p(),
                reason: format!(
                    "point record length {} is shorter than point format {format_id} needs ({base_len})",
                    raw.point_data_record_length
                ),
            });
        }
        let (points, override_legacy_count) = point_count(path, &raw, &mut warnings);
        let record_len = usize::from(raw.point_data_record_length);
        let start = u64::from(raw.offset_to_point_data);
        if start > file_len {
            return Err(InputError::Header {
                path: p(),
                reason: format!("offset to point data {start} lies past the end of the file ({file_len} bytes)"),
            });
        }
        let data_end = match raw.evlr {
            Some(e) if e.number_of_evlrs > 0 && e.start_of_first_evlr >= start => e.start_of_first_evlr.min(file_len),
            _ => file_len,
        };
        if !compressed {
            let need = points * record_len as u64;
            let have = data_end - start;
            if have < need {
                // Exactly `points` records of another length: the record length is what is wrong.
                if points > 0 && have % points == 0 && have / points >= base_len as u64 {
                    return Err(InputError::RecordLength {
                        path: p(),
                        record_len: record_len as u16,
                        format: format_id,
                        points,
                        found: have / points,
                    });
                }
                return Err(InputError::Truncated { path: p(), expected: points, need, have });
            }
            // Bytes after the declared points are legal (LAS 1.3 waveform
            // packets, padding); they are not points. Say so unless the
            // header explains them.
            let points_end = start + need;
            let unexplained_end = match raw.start_of_waveform_data_packet_record {
                Some(w) if w >= points_end && w <= data_end => w,
                _ => data_end,
            };
            let trailing = unexplained_end - points_end;
            if trailing > 0 {
                warnings.push(format!(
                    "{}: {trailing} bytes follow the {points} points the header declares (room for {} more records); \
                     they are not read",
                    path.display(),
                    trailing / record_len.max(1) as u64
                ));
            }
        }

        file.seek(SeekFrom::Start(0)).map_err(|source| InputError::Open { path: p(), source })?;
        let header = las::Header::new(CountPatch::new(BufReader::new(&mut file), override_legacy_count))
            .map_err(|source| InputError::Las { path: p(), source })?;
        if compressed {
            let table = open().map_err(|source| InputError::Open { path: p(), source })?;
            check_laz(path, table, &header, file_len, start, points)?;
        }
        Ok(InputFile {
            path: path.to_path_buf(),
            header,
            format_id,
            record_len,
            compressed,
            warnings,
            override_legacy_count,
            bytes: file_len,
            source: InputSource(None),
        })
    }

    /// Bytes that hold the file's public header: LAS 1.4's 375, or the whole of a smaller file.
    pub fn header_len(&self) -> usize {
        self.bytes.min(375) as usize
    }

    /// The file's first `len` bytes (its header and VLRs).
    pub fn read_prefix(&self, len: usize) -> Result<Vec<u8>, InputError> {
        let mut buf = vec![0; len];
        match &self.source.0 {
            None => File::open(&self.path).and_then(|mut f| f.read_exact(&mut buf)),
            Some(source) => SourceReader::new(&**source).read_exact(&mut buf),
        }
        .map_err(|source| InputError::Open { path: self.path.clone(), source })?;
        Ok(buf)
    }

    pub fn points(&self) -> u64 {
        self.header.number_of_points()
    }

    pub fn format(&self) -> Format {
        let mut f = *self.header.point_format();
        f.is_compressed = false;
        f
    }

    pub fn transforms(&self) -> &Vector<Transform> {
        self.header.transforms()
    }

    /// VLRs and EVLRs that describe the data, without the LASzip VLR (which
    /// describes only this file's compression).
    pub fn descriptive_vlrs(&self) -> impl Iterator<Item = (&Vlr, bool)> {
        let v = self.header.vlrs().iter().map(|v| (v, false));
        let e = self.header.evlrs().iter().map(|v| (v, true));
        v.chain(e).filter(|(v, _)| !is_laszip_vlr(v))
    }

    /// Opens a batch reader positioned at the first point.
    pub fn reader(&self) -> Result<BatchReader<'_>, InputError> {
        let read: Box<dyn ReadSeek> = match &self.source.0 {
            None => {
                let file =
                    File::open(&self.path).map_err(|source| InputError::Open { path: self.path.clone(), source })?;
                Box::new(BufReader::with_capacity(1 << 20, file))
            }
            Some(source) => Box::new(SourceReader::with_read_ahead(source.clone(), REMOTE_READ_AHEAD)),
        };
        let read = CountPatch::new(read, self.override_legacy_count);
        let reader = Reader::new(read).map_err(|e| InputError::Decode {
            path: self.path.clone(),
            at: 0,
            reason: decode_reason(e),
        })?;
        Ok(BatchReader { input: self, reader, next: 0 })
    }

    /// A point-data slab of this file's layout, to be filled by [`BatchReader::fill`].
    pub fn new_batch(&self) -> PointData {
        PointDataBuilder::new().for_header(&self.header).build()
    }

    /// Reads every point and returns the tight bounds of the points themselves
    /// (not the header's), in world units. `None` for an empty file.
    pub fn tight_bounds(&self) -> Result<Option<WorldBox>, InputError> {
        let mut reader = self.reader()?;
        let mut batch = self.new_batch();
        let mut lo = [i32::MAX; 3];
        let mut hi = [i32::MIN; 3];
        while reader.fill(&mut batch, 1 << 20)?.is_some() {
            for rec in batch.raw_bytes().chunks_exact(batch.record_len()) {
                for a in 0..3 {
                    let v = i32::from_le_bytes(rec[a * 4..a * 4 + 4].try_into().unwrap());
                    lo[a] = lo[a].min(v);
                    hi[a] = hi[a].max(v);
                }
            }
        }
        if self.points() == 0 {
            return Ok(None);
        }
        let t = self.transforms();
        let ts = [t.x, t.y, t.z];
        Ok(Some((std::array::from_fn(|a| ts[a].direct(lo[a])), std::array::from_fn(|a| ts[a].direct(hi[a])))))
    }
}

/// The number of points to read, and whether the legacy count must be hidden
/// from the `las` crate to read them.
///
/// LAS 1.4 has two counts. The 64-bit one is the count (laspy and PDAL read
/// it); the legacy field may be 0 (more than 2^32 points, or no backward
/// compatibility) or should agree. When they disagree the 64-bit count wins,
/// unless it is 0 and the legacy one is not (a writer that filled only the
/// old field): a point is never dropped by trusting the smaller number.
fn point_count(path: &Path, raw: &las::raw::Header, warnings: &mut Vec<String>) -> (u64, bool) {
    let legacy = u64::from(raw.number_of_point_records);
    let Some(large) = raw.large_file.map(|l| l.number_of_point_records) else { return (legacy, false) };
    if legacy == 0 || legacy == large {
        return (large, false);
    }
    let (points, ignored, override_legacy) = if large > 0 { (large, legacy, true) } else { (legacy, large, false) };
    warnings.push(format!(
        "{}: the header's legacy point count ({legacy}) disagrees with its 64-bit count ({large}); \
         reading {points} points, not {ignored}",
        path.display()
    ));
    (points, override_legacy)
}

/// A LAS file as the `las` crate should see it: with the legacy point count
/// read as 0 when the 64-bit count is the one to use.
///
/// The crate counts points by the legacy field whenever it is non-zero (its
/// reader would stop after 500 of 1,000 points); a zero legacy count is legal
/// in LAS 1.4 and makes it use the 64-bit count for the header, the end of the
/// point data and both readers.
struct CountPatch<R> {
    inner: R,
    pos: u64,
    hide_legacy: bool,
}

impl<R: Seek> CountPatch<R> {
    fn new(mut inner: R, hide_legacy: bool) -> CountPatch<R> {
        let pos = if hide_legacy { inner.stream_position().unwrap_or(0) } else { 0 };
        CountPatch { inner, pos, hide_legacy }
    }
}

impl<R: Read> Read for CountPatch<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let n = self.inner.read(buf)?;
        if self.hide_legacy {
            let end = self.pos + n as u64;
            for at in LEGACY_COUNT.start.max(self.pos)..LEGACY_COUNT.end.min(end) {
                buf[(at - self.pos) as usize] = 0;
            }
            self.pos = end;
        }
        Ok(n)
    }
}

impl<R: Seek> Seek for CountPatch<R> {
    fn seek(&mut self, to: SeekFrom) -> io::Result<u64> {
        let pos = self.inner.seek(to)?;
        self.pos = pos;
        Ok(pos)
    }
}

/// The distance from finite `x ≥ 0` to the next larger f64.
fn ulp(x: f64) -> f64 {
    f64::from_bits(x.to_bits() + 1) - x
}

fn is_laszip_vlr(v: &Vlr) -> bool {
    v.user_id == LASZIP_USER_ID && v.record_id == LASZIP_RECORD_ID
}

/// Checks the LASzip VLR and, for fixed-size chunks, that the chunk table
/// agrees with the header's point count.
fn check_laz(
    path: &Path,
    mut file: impl Read + Seek,
    header: &las::Header,
    file_len: u64,
    start: u64,
    points: u64,
) -> Result<(), InputError> {
    let p = || path.to_path_buf();
    let vlr =
        header.vlrs().iter().find(|v| is_laszip_vlr(v)).ok_or_else(|| InputError::MissingLaszipVlr { path: p() })?;
    if vlr.data.len() < 2 {
        return Err(InputError::LazVlr { path: p(), reason: "record shorter than 2 bytes".into() });
    }
    let compressor = u16::from_le_bytes([vlr.data[0], vlr.data[1]]);
    if compressor != 2 && compressor != 3 {
        return Err(InputError::LazCompressor { path: p(), compressor });
    }
    let laz_vlr =
        laz::LazVlr::from_buffer(&vlr.data).map_err(|e| InputError::LazVlr { path: p(), reason: e.to_string() })?;
    if points == 0 {
        return Ok(());
    }
    if start + 8 > file_len {
        return Err(InputError::Truncated {
            path: p(),
            expected: points,
            need: 8,
            have: file_len.saturating_sub(start),
        });
    }
    file.seek(SeekFrom::Start(start)).map_err(|source| InputError::Open { path: p(), source })?;
    let table = match laz::laszip::ChunkTable::read_from(BufReader::new(&mut file), &laz_vlr) {
        Ok(t) => t,
        // Writers may omit the chunk table; then the decoder finds the truth.
        Err(_) => return Ok(()),
    };
    if !laz_vlr.uses_variable_size_chunks() {
        let chunk = u64::from(laz_vlr.chunk_size());
        let chunks = table.len() as u64;
        let last_bytes = table.as_ref().last().map(|c| c.byte_count).unwrap_or(0);
        let fits = chunks * chunk >= points && (chunks - 1) * chunk < points;
        if !fits {
            return Err(InputError::CountMismatch {
                path: p(),
                expected: points,
                found: chunks.saturating_sub(1) * chunk + if last_bytes > 0 { 1 } else { 0 },
            });
        }
    } else {
        let found: u64 = table.as_ref().iter().map(|c| c.point_count).sum();
        if found != points {
            return Err(InputError::CountMismatch { path: p(), expected: points, found });
        }
    }
    Ok(())
}

/// What the `las` reader reads from: a buffered file or a remote object's reader.
trait ReadSeek: Read + Seek + Send + Sync {}
impl<T: Read + Seek + Send + Sync> ReadSeek for T {}

/// Sequential reader over one input file's point records.
pub struct BatchReader<'a> {
    input: &'a InputFile,
    reader: Reader,
    next: u64,
}

impl BatchReader<'_> {
    /// Fills `batch` with up to `max` points; returns the index of the first
    /// point read, or `None` when the file is exhausted.
    pub fn fill(&mut self, batch: &mut PointData, max: u64) -> Result<Option<u64>, InputError> {
        let total = self.input.points();
        if self.next >= total {
            return Ok(None);
        }
        let at = self.next;
        let n = self.reader.fill_points(max.min(total - at), batch).map_err(|e| InputError::Decode {
            path: self.input.path.clone(),
            at,
            reason: decode_reason(e),
        })?;
        if n == 0 {
            return Err(InputError::CountMismatch { path: self.input.path.clone(), expected: total, found: at });
        }
        self.next += n;
        Ok(Some(at))
    }
}

/// A readable reason for a decoding failure; running out of data is the usual one.
fn decode_reason(e: las::Error) -> String {
    let eof = |io: &std::io::Error| io.kind() == std::io::ErrorKind::UnexpectedEof;
    match &e {
        las::Error::Io(io) if eof(io) => "the point data ends early (truncated file or wrong point count)".into(),
        las::Error::LasZipError(laz::LasZipError::IoError(io)) if eof(io) => {
            "the compressed data ends early (truncated file or wrong point count)".into()
        }
        _ => e.to_string(),
    }
}

/// Expands folders into the LAS/LAZ files they hold (sorted, not recursive)
/// and keeps files as given. A URL ending in `/` is a folder of an object
/// store (`s3://bucket/tiles/`), listed.
pub fn expand_inputs(paths: &[PathBuf]) -> Result<Vec<PathBuf>, InputError> {
    let mut out = Vec::new();
    for path in paths {
        let url = path.to_string_lossy();
        if crate::remote::is_url(path) && url.ends_with('/') {
            let (objects, _) = crate::remote::shared_store(&url)?.list(&url)?;
            let mut found: Vec<PathBuf> = objects
                .iter()
                .filter(|o| is_laz_path(Path::new(&o.name)) || is_las_path(Path::new(&o.name)))
                .map(|o| PathBuf::from(format!("{url}{}", o.name)))
                .collect();
            found.sort();
            out.extend(found);
        } else if path.is_dir() {
            let entries = std::fs::read_dir(path).map_err(|source| InputError::Open { path: path.clone(), source })?;
            let mut found: Vec<PathBuf> = entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.extension()
                        .and_then(|e| e.to_str())
                        .is_some_and(|e| e.eq_ignore_ascii_case("las") || e.eq_ignore_ascii_case("laz"))
                })
                .collect();
            found.sort();
            out.extend(found);
        } else {
            out.push(path.clone());
        }
    }
    Ok(out)
}

/// Whether a path names an uncompressed LAS file, by extension.
pub fn is_las_path(path: &Path) -> bool {
    path.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("las"))
}

/// Whether a path names a LAZ file, by extension.
pub fn is_laz_path(path: &Path) -> bool {
    path.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("laz"))
}
