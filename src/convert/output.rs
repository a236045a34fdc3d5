//! Writing a dataset into a temporary folder and renaming it into place.

use super::ConvertError;
use crate::dataset::METADATA_FILE;
use std::path::{Path, PathBuf};

/// A temporary folder beside the output; removed on drop unless committed.
pub struct Staging {
    out: PathBuf,
    tmp: PathBuf,
    committed: bool,
}

impl Staging {
    /// Checks that `out` may be written (refusing to replace anything but a
    /// dataset, and a dataset only with `force`) and creates the temporary folder.
    pub fn prepare(out: &Path, force: bool) -> Result<Staging, ConvertError> {
        if out.exists() {
            if !force {
                return Err(ConvertError::OutputExists { path: out.to_path_buf() });
            }
            if !out.join(METADATA_FILE).is_file() {
                return Err(ConvertError::OutputNotADataset { path: out.to_path_buf() });
            }
        }
        let name = out.file_name().ok_or_else(|| {
            ConvertError::output(out, std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a folder name"))
        })?;
        let parent = match out.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::create_dir_all(&parent).map_err(|e| ConvertError::output(&parent, e))?;
        let tmp = parent.join(format!(".{}.pointao-tmp-{}", name.to_string_lossy(), std::process::id()));
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(|e| ConvertError::output(&tmp, e))?;
        }
        std::fs::create_dir(&tmp).map_err(|e| ConvertError::output(out, e))?;
        Ok(Staging { out: out.to_path_buf(), tmp, committed: false })
    }

    pub fn dir(&self) -> &Path {
        &self.tmp
    }

    /// Moves the finished dataset into place; an old one is removed only after that.
    pub fn commit(mut self) -> Result<(), ConvertError> {
        let old = self.tmp.with_extension("old");
        let had_old = self.out.exists();
        if had_old {
            std::fs::rename(&self.out, &old).map_err(|e| ConvertError::output(&self.out, e))?;
        }
        if let Err(e) = std::fs::rename(&self.tmp, &self.out) {
            if had_old {
                let _ = std::fs::rename(&old, &self.out);
            }
            return Err(ConvertError::output(&self.out, e));
        }
        self.committed = true;
        if had_old {
            let _ = std::fs::remove_dir_all(&old);
        }
        Ok(())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.tmp);
        }
    }
}
