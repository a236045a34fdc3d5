//! Where a distributed conversion keeps its plan, its parts and its dataset:
//! a path here (or on a shared file system), or a URL of object storage
//! (`s3://bucket/work/part-3`), for a cluster that shares no file system.
//!
//! A [`Place`] is one file or folder at either; what is read through it is
//! read the same way, so the merge takes any mix of local and remote parts.
//! Writing to object storage has no staging folder to rename: see
//! `distributed` for the marker objects that make a part or a dataset
//! complete or absent there.

use super::ConvertError;
use crate::remote::{self, RemoteStore, RemoteWriter};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Bytes read or written at a time when a file passes through this machine.
const PIECE: usize = 8 << 20;

/// A file or folder, local or in object storage.
#[derive(Clone)]
pub enum Place {
    Local(PathBuf),
    Remote { store: Arc<RemoteStore>, url: String },
}

impl Place {
    /// The place `path` names: a URL (`scheme://…`) is an object or a folder of objects.
    pub fn new(path: &Path) -> Result<Place, ConvertError> {
        if !remote::is_url(path) {
            return Ok(Place::Local(path.to_path_buf()));
        }
        let url = path.to_string_lossy().trim_end_matches('/').to_string();
        Ok(Place::Remote { store: remote::shared_store(&url)?, url })
    }

    /// The place `path` names, as somewhere to write: an http(s) URL is refused (read only).
    pub fn for_output(path: &Path) -> Result<Place, ConvertError> {
        let place = Place::new(path)?;
        if let Place::Remote { store, url } = &place {
            store.check_writable(url)?;
        }
        Ok(place)
    }

    /// The place of `name` inside this folder.
    pub fn join(&self, name: &str) -> Place {
        match self {
            Place::Local(p) => Place::Local(p.join(name)),
            Place::Remote { store, url } => Place::Remote { store: store.clone(), url: remote::join(url, name) },
        }
    }

    /// The path or URL, as messages name it.
    pub fn path(&self) -> PathBuf {
        match self {
            Place::Local(p) => p.clone(),
            Place::Remote { url, .. } => PathBuf::from(url),
        }
    }

    /// The file's length, `None` where there is none.
    pub fn size(&self) -> Result<Option<u64>, ConvertError> {
        match self {
            Place::Local(p) => match std::fs::metadata(p) {
                Ok(m) if m.is_file() => Ok(Some(m.len())),
                Ok(_) => Ok(None),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
                Err(e) => Err(ConvertError::input(p, e)),
            },
            Place::Remote { store, url } => Ok(store.head(url)?.map(|o| o.size)),
        }
    }

    /// The whole file, `None` where there is none.
    pub fn read(&self) -> Result<Option<Vec<u8>>, ConvertError> {
        match self {
            Place::Local(p) => match std::fs::read(p) {
                Ok(bytes) => Ok(Some(bytes)),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
                Err(e) => Err(ConvertError::input(p, e)),
            },
            Place::Remote { store, url } => match store.open(url) {
                Ok(object) => Ok(Some(object.read_all()?)),
                Err(remote::RemoteError::NotFound { .. }) => Ok(None),
                Err(e) => Err(e.into()),
            },
        }
    }

    /// Reads the file whole in pieces, handing each to `each`; returns the
    /// CRC-32 of it all and its length. A remote object is read as the one
    /// version opened.
    pub fn read_pieces(&self, each: impl FnMut(&[u8]) -> Result<(), ConvertError>) -> Result<(u32, u64), ConvertError> {
        self.read_pieces_from(0, each)
    }

    /// [`Place::read_pieces`] of the bytes from `start` on; the CRC-32 and length of those.
    pub fn read_pieces_from(
        &self,
        start: u64,
        mut each: impl FnMut(&[u8]) -> Result<(), ConvertError>,
    ) -> Result<(u32, u64), ConvertError> {
        let mut crc = crc32fast::Hasher::new();
        let mut len = 0u64;
        let mut buf = vec![0u8; PIECE];
        match self {
            Place::Local(p) => {
                let mut file = std::fs::File::open(p).map_err(|e| ConvertError::input(p, e))?;
                file.seek(SeekFrom::Start(start)).map_err(|e| ConvertError::input(p, e))?;
                loop {
                    let n = file.read(&mut buf).map_err(|e| ConvertError::input(p, e))?;
                    if n == 0 {
                        break;
                    }
                    crc.update(&buf[..n]);
                    len += n as u64;
                    each(&buf[..n])?;
                }
            }
            Place::Remote { store, url } => {
                let object = store.open(url)?;
                while start + len < object.len() {
                    let n = (object.len() - start - len).min(PIECE as u64) as usize;
                    object.read_exact_at(&mut buf[..n], start + len)?;
                    crc.update(&buf[..n]);
                    len += n as u64;
                    each(&buf[..n])?;
                }
            }
        }
        Ok((crc.finalize(), len))
    }

    /// Writes `bytes` as this file: a local one as `fs::write` does, an object in one request.
    pub fn write(&self, bytes: Vec<u8>) -> Result<(), ConvertError> {
        match self {
            Place::Local(p) => std::fs::write(p, bytes).map_err(|e| ConvertError::output(p, e)),
            Place::Remote { store, url } => Ok(store.put(url, bytes)?),
        }
    }

    /// Removes this object (a local file is never removed through a place).
    pub fn delete_object(&self) -> Result<(), ConvertError> {
        match self {
            Place::Local(_) => Ok(()),
            Place::Remote { store, url } => Ok(store.delete(url)?),
        }
    }

    /// The names of the objects in this folder of object storage, with
    /// their sub-folders' objects as `folder/name`; `None` for a local place.
    pub fn list_objects(&self) -> Result<Option<Vec<(String, std::time::SystemTime)>>, ConvertError> {
        let Place::Remote { store, url } = self else { return Ok(None) };
        let (objects, folders) = store.list(url)?;
        let mut names: Vec<_> = objects.into_iter().map(|o| (o.name, o.modified)).collect();
        for folder in folders {
            let (inner, _) = store.list(&remote::join(url, &folder))?;
            names.extend(inner.into_iter().map(|o| (format!("{folder}/{}", o.name), o.modified)));
        }
        names.sort();
        Ok(Some(names))
    }

    /// Uploads the local file `from` as this object: in one request when
    /// small, else in parts. Its length.
    pub fn upload(&self, from: &Path) -> Result<u64, ConvertError> {
        let Place::Remote { .. } = self else { unreachable!("uploads go to object storage") };
        let len = std::fs::metadata(from).map_err(|e| ConvertError::input(from, e))?.len();
        if len <= PIECE as u64 {
            self.write(std::fs::read(from).map_err(|e| ConvertError::input(from, e))?)?;
            return Ok(len);
        }
        let mut writer = self.writer(len)?;
        Place::Local(from.to_path_buf()).read_pieces(|piece| writer.write(piece))?;
        writer.finish()
    }

    /// A multipart upload to this object of about `expected_len` bytes.
    pub fn writer(&self, expected_len: u64) -> Result<PlaceWriter, ConvertError> {
        let Place::Remote { store, url } = self else { unreachable!("uploads go to object storage") };
        Ok(PlaceWriter(store.writer(url, expected_len)?))
    }
}

/// An upload in parts, fed piece by piece.
pub struct PlaceWriter(RemoteWriter);

impl PlaceWriter {
    pub fn write(&mut self, piece: &[u8]) -> Result<(), ConvertError> {
        self.0.write_all(piece).map_err(|e| ConvertError::output(Path::new(self.0.url()), e))
    }

    /// Completes the object; its length.
    pub fn finish(self) -> Result<u64, ConvertError> {
        Ok(self.0.finish()?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_local_place_reads_in_pieces_and_tells_absent_from_present() {
        let dir = tempfile::tempdir().unwrap();
        let place = Place::new(dir.path()).unwrap();
        let file = place.join("blocks.bin");
        assert_eq!(file.size().unwrap(), None);
        assert_eq!(file.read().unwrap(), None);
        let bytes: Vec<u8> = (0..(PIECE + 12_345)).map(|i| (i % 253) as u8).collect();
        file.write(bytes.clone()).unwrap();
        assert_eq!(file.size().unwrap(), Some(bytes.len() as u64));
        let mut pieces = Vec::new();
        let (crc, len) = file
            .read_pieces(|p| {
                pieces.push(p.to_vec());
                Ok(())
            })
            .unwrap();
        assert_eq!((crc, len), (crc32fast::hash(&bytes), bytes.len() as u64));
        assert_eq!(pieces.len(), 2, "two pieces");
        assert_eq!(pieces.concat(), bytes);
        assert_eq!(place.size().unwrap(), None, "a folder is no file");
        assert_eq!(place.list_objects().unwrap(), None, "a local folder lists no objects");
    }

    #[test]
    fn a_web_server_is_no_place_to_write() {
        for url in ["http://host/ds", "HTTPS://host/ds"] {
            let e = Place::for_output(Path::new(url)).err().unwrap().to_string();
            assert!(e.contains(url) && e.contains("read only"), "{e}");
        }
    }
}
