//! Where a dataset's bytes come from: one [`ByteSource`] per file, a local
//! file or an object at a URL, behind the same positioned reads.
//!
//! A local file is read with `pread`, as it always was: no buffering, no
//! copy, a truncated file an `UnexpectedEof` for the read that finds it. A
//! remote object ([`crate::remote`]) is read by range requests, a node's
//! blocks coalesced into one ([`ByteSource::read_ranges`]). [`SourceReader`]
//! gives the `Read + Seek` the LAS header parser needs over either.

use crate::remote::{RemoteError, RemoteObject, RemoteStore};
use std::fs::File;
use std::io::{self, Read, Seek, SeekFrom};
use std::ops::{Deref, Range};
use std::os::unix::fs::FileExt;
use std::path::Path;
use std::sync::Arc;

/// Why a read of a [`ByteSource`] failed.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    #[error(transparent)]
    Io(#[from] io::Error),
    #[error(transparent)]
    Remote(#[from] RemoteError),
}

/// One file of a dataset, local or remote.
pub enum ByteSource {
    Local { file: File, len: u64 },
    Remote(RemoteObject),
}

impl ByteSource {
    /// Opens the local file at `path`.
    pub fn local(path: &Path) -> io::Result<ByteSource> {
        let file = File::open(path)?;
        let len = file.metadata()?.len();
        Ok(ByteSource::Local { file, len })
    }

    /// Opens the object at `url` through `store`.
    pub fn remote(store: &Arc<RemoteStore>, url: &str) -> Result<ByteSource, RemoteError> {
        store.open(url).map(ByteSource::Remote)
    }

    pub fn len(&self) -> u64 {
        match self {
            ByteSource::Local { len, .. } => *len,
            ByteSource::Remote(o) => o.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Fills `buf` from `offset`; past the end is an `UnexpectedEof`, as `pread` says it.
    pub fn read_exact_at(&self, buf: &mut [u8], offset: u64) -> Result<(), SourceError> {
        match self {
            ByteSource::Local { file, .. } => Ok(file.read_exact_at(buf, offset)?),
            ByteSource::Remote(o) => {
                if offset.checked_add(buf.len() as u64).is_none_or(|end| end > o.len()) {
                    return Err(io::Error::from(io::ErrorKind::UnexpectedEof).into());
                }
                Ok(o.read_exact_at(buf, offset)?)
            }
        }
    }

    /// The bytes of each range, in order: one positioned read each from a
    /// local file, as few requests as the ranges' neighbourhood allows from
    /// a remote one.
    pub fn read_ranges(&self, ranges: &[Range<u64>]) -> Result<Vec<Vec<u8>>, SourceError> {
        match self {
            ByteSource::Remote(o) if ranges.iter().all(|r| r.end <= o.len()) => Ok(o.read_ranges(ranges)?),
            _ => ranges
                .iter()
                .map(|r| {
                    let mut buf = vec![0; (r.end - r.start) as usize];
                    self.read_exact_at(&mut buf, r.start).map(|()| buf)
                })
                .collect(),
        }
    }

    /// The whole file.
    pub fn read_all(&self) -> Result<Vec<u8>, SourceError> {
        let mut buf = vec![0; self.len() as usize];
        self.read_exact_at(&mut buf, 0)?;
        Ok(buf)
    }

    /// The remote object, if this is one.
    pub fn remote_object(&self) -> Option<&RemoteObject> {
        match self {
            ByteSource::Remote(o) => Some(o),
            ByteSource::Local { .. } => None,
        }
    }
}

/// Bytes read per request by a [`SourceReader`]: a LAS header and its VLRs
/// in one go.
const READ_AHEAD: u64 = 64 << 10;

/// `Read + Seek` over a [`ByteSource`] (borrowed, or shared with an `Arc`),
/// reading ahead [`READ_AHEAD`] bytes at a time (a remote header is a few
/// requests, not one per field).
pub struct SourceReader<S: Deref<Target = ByteSource>> {
    source: S,
    pos: u64,
    /// The bytes from `buf_at`.
    buf: Vec<u8>,
    buf_at: u64,
    read_ahead: u64,
}

impl<S: Deref<Target = ByteSource>> SourceReader<S> {
    pub fn new(source: S) -> SourceReader<S> {
        SourceReader::with_read_ahead(source, READ_AHEAD)
    }

    /// A reader fetching at least `read_ahead` bytes a request: a remote
    /// input's points are read through in requests of megabytes.
    pub fn with_read_ahead(source: S, read_ahead: u64) -> SourceReader<S> {
        SourceReader { source, pos: 0, buf: Vec::new(), buf_at: 0, read_ahead }
    }
}

impl<S: Deref<Target = ByteSource>> Read for SourceReader<S> {
    fn read(&mut self, out: &mut [u8]) -> io::Result<usize> {
        let len = self.source.len();
        if self.pos >= len || out.is_empty() {
            return Ok(0);
        }
        let buffered = self.buf_at..self.buf_at + self.buf.len() as u64;
        if !buffered.contains(&self.pos) {
            let end = (self.pos + self.read_ahead.max(out.len() as u64)).min(len);
            let mut buf = vec![0; (end - self.pos) as usize];
            self.source.read_exact_at(&mut buf, self.pos).map_err(|e| match e {
                SourceError::Io(e) => e,
                SourceError::Remote(e) => io::Error::other(e),
            })?;
            (self.buf, self.buf_at) = (buf, self.pos);
        }
        let from = (self.pos - self.buf_at) as usize;
        let n = out.len().min(self.buf.len() - from);
        out[..n].copy_from_slice(&self.buf[from..from + n]);
        self.pos += n as u64;
        Ok(n)
    }
}

impl<S: Deref<Target = ByteSource>> Seek for SourceReader<S> {
    fn seek(&mut self, to: SeekFrom) -> io::Result<u64> {
        let pos = match to {
            SeekFrom::Start(p) => Some(p),
            SeekFrom::End(d) => self.source.len().checked_add_signed(d),
            SeekFrom::Current(d) => self.pos.checked_add_signed(d),
        };
        self.pos = pos.ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "seek before the start"))?;
        Ok(self.pos)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reader_reads_and_seeks_like_the_file() {
        let mut tmp = tempfile::NamedTempFile::new().unwrap();
        let bytes: Vec<u8> = (0..200_000u32).map(|i| (i % 251) as u8).collect();
        std::io::Write::write_all(&mut tmp, &bytes).unwrap();
        let source = ByteSource::local(tmp.path()).unwrap();
        let mut r = SourceReader::new(&source);
        r.seek(SeekFrom::Start(70_000)).unwrap();
        let mut got = vec![0; 100_000];
        r.read_exact(&mut got).unwrap();
        assert_eq!(got, bytes[70_000..170_000]);
        r.seek(SeekFrom::End(-10)).unwrap();
        let mut tail = Vec::new();
        r.read_to_end(&mut tail).unwrap();
        assert_eq!(tail, bytes[bytes.len() - 10..]);
        let ranges = source.read_ranges(&[5..9, 0..3]).unwrap();
        assert_eq!(ranges, vec![bytes[5..9].to_vec(), bytes[0..3].to_vec()]);
        let mut past = [0; 4];
        let e = source.read_exact_at(&mut past, bytes.len() as u64 - 2).unwrap_err();
        assert!(matches!(e, SourceError::Io(e) if e.kind() == io::ErrorKind::UnexpectedEof));
    }
}
