//! The folder an analysis writes its results into.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// An output folder, created on opening, that remembers the files written into it.
#[derive(Debug)]
pub(crate) struct OutputDir {
    dir: PathBuf,
    written: Vec<PathBuf>,
}

impl OutputDir {
    /// Creates the folder (and its parents) if needed.
    pub(crate) fn create(dir: &Path) -> Result<Self> {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        Ok(OutputDir {
            dir: dir.to_owned(),
            written: Vec::new(),
        })
    }

    /// Writes `text` into the file `name` of the folder.
    pub(crate) fn write(&mut self, name: &str, text: &str) -> Result<()> {
        let path = self.dir.join(name);
        std::fs::write(&path, text).map_err(|e| Error::io(&path, e))?;
        self.written.push(path);
        Ok(())
    }

    /// The files written, in order.
    pub(crate) fn finish(self) -> Vec<PathBuf> {
        self.written
    }
}
