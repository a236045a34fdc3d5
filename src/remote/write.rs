//! Writing to object storage (`s3://`, `gs://`, `az://`): what a
//! distributed conversion needs to keep its parts and its dataset in a
//! bucket when the cluster shares no file system (docs/distributed.md).
//!
//! Small objects (manifests, node records, metadata) go up in one request;
//! large ones (`octree.bin`) through a [`RemoteWriter`], a multipart upload
//! written like a file, with a few parts in flight at once. An object store
//! has no rename, so nothing here makes a set of objects appear at once: the
//! callers write a marker object last (a part's `part.json`, a dataset's
//! `metadata.json`), and a reader that finds no marker finds nothing.
//! An HTTP(S) server is read only here: writing to one is refused in one line.

use super::store::{object_path, Attempts, RemoteStore};
use super::{ObjectInfo, RemoteError};
use object_store::{
    GetOptions, ObjectStore, ObjectStoreExt, PutMultipartOptions, PutOptions, PutPayload, WriteMultipart,
};
use std::io;
use std::sync::Arc;

/// Smallest part of a multipart upload (S3 asks at least 5 MiB of every part but the last).
const MIN_PART: u64 = 8 << 20;
/// Most parts of one upload (S3's limit is 10,000): the part size grows with the object.
const MAX_PARTS: u64 = 9_000;
/// Parts uploading at once: the bytes a writer holds are about this many parts.
const IN_FLIGHT: usize = 4;

impl RemoteStore {
    /// The object path of `url`, refused where this store cannot write.
    fn writable(&self, url: &str) -> Result<object_store::path::Path, RemoteError> {
        let bad = |reason: &str| RemoteError::Url { url: url.to_string(), reason: reason.into() };
        if self.http {
            return Err(bad("an http(s) server is read only to pointao; write to s3://, gs:// or az://"));
        }
        match object_path(url)? {
            (path, None) => Ok(path),
            (_, Some(_)) => Err(bad("a query (?…) is kept only on http(s) URLs")),
        }
    }

    /// Refuses `url` where this store cannot write (an http(s) server, a URL
    /// with a query), before any work that would end in writing there.
    pub fn check_writable(&self, url: &str) -> Result<(), RemoteError> {
        self.writable(url).map(|_| ())
    }

    /// The size and age of the object at `url`, `None` where there is none.
    pub fn head(&self, url: &str) -> Result<Option<ObjectInfo>, RemoteError> {
        let (path, _) = object_path(url)?;
        let attempts = Attempts::default();
        let mut options = GetOptions::new().with_head(true);
        options.extensions.insert(attempts.clone());
        match self.run(url, &attempts, async { self.store.get_opts(&path, options).await.map(|r| r.meta) }) {
            Ok(meta) => Ok(Some(info(&meta))),
            Err(RemoteError::NotFound { .. }) => Ok(None),
            Err(e) => Err(e),
        }
    }

    /// The objects directly inside the folder at `url` (not in its sub-folders),
    /// and the names of its sub-folders.
    pub fn list(&self, url: &str) -> Result<(Vec<ObjectInfo>, Vec<String>), RemoteError> {
        if self.http {
            let reason = "an http(s) server lists no folders: name each file".into();
            return Err(RemoteError::Url { url: url.to_string(), reason });
        }
        let path = self.writable(url)?;
        let attempts = Attempts::default();
        let listed = self.run(url, &attempts, self.store.list_with_delimiter(Some(&path)))?;
        let folders = listed.common_prefixes.iter().filter_map(|p| p.filename().map(str::to_string)).collect();
        Ok((listed.objects.iter().map(info).collect(), folders))
    }

    /// Writes `bytes` as the object at `url`, in one request: whole or not at all.
    pub fn put(&self, url: &str, bytes: Vec<u8>) -> Result<(), RemoteError> {
        let path = self.writable(url)?;
        let attempts = Attempts::default();
        let mut options = PutOptions::default();
        options.extensions.insert(attempts.clone());
        self.run(url, &attempts, self.store.put_opts(&path, PutPayload::from(bytes), options)).map(|_| ())
    }

    /// Removes the object at `url` (none there is no error).
    pub fn delete(&self, url: &str) -> Result<(), RemoteError> {
        let path = self.writable(url)?;
        match self.run(url, &Attempts::default(), self.store.delete(&path)) {
            Ok(()) | Err(RemoteError::NotFound { .. }) => Ok(()),
            Err(e) => Err(e),
        }
    }

    /// A multipart upload to `url` of about `expected_len` bytes (which sets
    /// the part size, so that even a terabyte stays within the store's part
    /// limit). The object appears when [`RemoteWriter::finish`] succeeds; a
    /// writer dropped before is aborted and leaves nothing.
    pub fn writer(self: &Arc<Self>, url: &str, expected_len: u64) -> Result<RemoteWriter, RemoteError> {
        let path = self.writable(url)?;
        let attempts = Attempts::default();
        let mut options = PutMultipartOptions::default();
        options.extensions.insert(attempts.clone());
        let upload = self.run(url, &attempts, self.store.put_multipart_opts(&path, options))?;
        let part = MIN_PART.max(expected_len.div_ceil(MAX_PARTS).next_multiple_of(1 << 20));
        Ok(RemoteWriter {
            store: self.clone(),
            url: url.to_string(),
            upload: Some(WriteMultipart::new_with_chunk_size(upload, part as usize)),
            written: 0,
        })
    }
}

fn info(meta: &object_store::ObjectMeta) -> ObjectInfo {
    ObjectInfo {
        name: meta.location.filename().unwrap_or_default().to_string(),
        size: meta.size,
        modified: std::time::SystemTime::from(meta.last_modified),
    }
}

/// An object being uploaded in parts, written as a file is (`io::Write`).
pub struct RemoteWriter {
    store: Arc<RemoteStore>,
    url: String,
    upload: Option<WriteMultipart>,
    written: u64,
}

impl RemoteWriter {
    /// Uploads what is buffered and completes the object; its length.
    pub fn finish(mut self) -> Result<u64, RemoteError> {
        let upload = self.upload.take().expect("a writer is finished once");
        let attempts = Attempts::default();
        self.store.run(&self.url, &attempts, upload.finish())?;
        Ok(self.written)
    }

    pub fn url(&self) -> &str {
        &self.url
    }
}

impl io::Write for RemoteWriter {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let Some(upload) = self.upload.as_mut() else { return Err(io::Error::other("upload finished")) };
        // At most IN_FLIGHT parts uploading: the writer waits here, as a full disk queue makes a file write wait.
        let store = &self.store;
        store.run(&self.url, &Attempts::default(), upload.wait_for_capacity(IN_FLIGHT)).map_err(io::Error::other)?;
        // A full part starts its upload on the runtime.
        let _runtime = store.runtime.enter();
        upload.write(buf);
        self.written += buf.len() as u64;
        Ok(buf.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

impl Drop for RemoteWriter {
    /// An upload never finished is aborted: the parts sent are discarded, no object appears.
    fn drop(&mut self) {
        if let Some(upload) = self.upload.take() {
            let _ = self.store.runtime.block_on(upload.abort());
        }
    }
}
