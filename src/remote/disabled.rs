//! [`RemoteStore`] and [`RemoteObject`] in a build without the `remote`
//! feature: connecting refuses the URL in one line naming the feature, so
//! neither type can ever exist, and their methods are unreachable by type.

use super::{ObjectInfo, RemoteError, RemoteOptions, RemoteTotals};
use std::ops::Range;
use std::sync::Arc;

/// Never constructed: this build reads no URL.
#[derive(Debug)]
pub enum RemoteStore {}

/// Never constructed: this build reads no URL.
#[derive(Debug)]
pub enum RemoteObject {}

impl RemoteStore {
    pub fn connect(url: &str, _options: &RemoteOptions) -> Result<Arc<RemoteStore>, RemoteError> {
        Err(RemoteError::Disabled { url: url.to_string() })
    }

    pub fn open(self: &Arc<Self>, _url: &str) -> Result<RemoteObject, RemoteError> {
        match **self {}
    }

    pub fn totals(&self) -> RemoteTotals {
        match *self {}
    }

    pub fn check_writable(&self, _url: &str) -> Result<(), RemoteError> {
        match *self {}
    }

    pub fn head(&self, _url: &str) -> Result<Option<ObjectInfo>, RemoteError> {
        match *self {}
    }

    pub fn list(&self, _url: &str) -> Result<(Vec<ObjectInfo>, Vec<String>), RemoteError> {
        match *self {}
    }

    pub fn put(&self, _url: &str, _bytes: Vec<u8>) -> Result<(), RemoteError> {
        match *self {}
    }

    pub fn delete(&self, _url: &str) -> Result<(), RemoteError> {
        match *self {}
    }

    pub fn writer(self: &Arc<Self>, _url: &str, _expected_len: u64) -> Result<RemoteWriter, RemoteError> {
        match **self {}
    }
}

/// Never constructed: this build writes no URL.
#[derive(Debug)]
pub enum RemoteWriter {}

impl RemoteWriter {
    pub fn finish(self) -> Result<u64, RemoteError> {
        match self {}
    }

    pub fn url(&self) -> &str {
        match *self {}
    }
}

impl std::io::Write for RemoteWriter {
    fn write(&mut self, _buf: &[u8]) -> std::io::Result<usize> {
        match *self {}
    }

    fn flush(&mut self) -> std::io::Result<()> {
        match *self {}
    }
}

impl RemoteObject {
    pub fn len(&self) -> u64 {
        match *self {}
    }

    pub fn is_empty(&self) -> bool {
        match *self {}
    }

    pub fn url(&self) -> &str {
        match *self {}
    }

    pub fn store(&self) -> &Arc<RemoteStore> {
        match *self {}
    }

    pub fn read_exact_at(&self, _buf: &mut [u8], _offset: u64) -> Result<(), RemoteError> {
        match *self {}
    }

    pub fn read_ranges(&self, _ranges: &[Range<u64>]) -> Result<Vec<Vec<u8>>, RemoteError> {
        match *self {}
    }

    pub fn read_all(&self) -> Result<Vec<u8>, RemoteError> {
        match *self {}
    }
}
