//! Crash-safe file writes: data goes to a temporary file in the destination's directory,
//! is fsynced, renamed over the destination, and the directory is fsynced. A crash or a
//! full disk at any point leaves either the old file or the complete new one.

use std::fs::{self, File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{MemoryError, Result};

/// Prefix of every temporary file this crate creates; such files are never referenced
/// by a manifest and are removed by the next writer (see `Memory` garbage collection).
pub(crate) const TMP_PREFIX: &str = ".tmp-";

static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// A temporary file that becomes `dest` on [`TempFile::persist`] and is deleted if
/// dropped before that.
pub(crate) struct TempFile {
    path: PathBuf,
    dest: PathBuf,
    writer: Option<BufWriter<File>>,
    /// Set once the rename succeeded; until then `Drop` deletes the temporary file.
    renamed: bool,
}

impl TempFile {
    pub(crate) fn create(dest: &Path) -> Result<TempFile> {
        let dir = parent_dir(dest);
        let name = dest.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let unique = TMP_COUNTER.fetch_add(1, Ordering::Relaxed);
        let path = dir.join(format!("{TMP_PREFIX}{name}.{}.{unique}", std::process::id()));
        let file =
            OpenOptions::new().write(true).create_new(true).open(&path).map_err(|e| MemoryError::io(&path, e))?;
        Ok(TempFile {
            path,
            dest: dest.to_path_buf(),
            writer: Some(BufWriter::with_capacity(1 << 20, file)),
            renamed: false,
        })
    }

    pub(crate) fn write_all(&mut self, bytes: &[u8]) -> Result<()> {
        let writer = self.writer.as_mut().expect("TempFile used after persist");
        writer.write_all(bytes).map_err(|e| MemoryError::io(&self.path, e))
    }

    /// Flushes, fsyncs, renames onto the destination and fsyncs the directory.
    pub(crate) fn persist(mut self) -> Result<()> {
        let writer = self.writer.take().expect("TempFile persisted twice");
        let file = writer.into_inner().map_err(|e| MemoryError::io(&self.path, e.into_error()))?;
        file.sync_all().map_err(|e| MemoryError::io(&self.path, e))?;
        drop(file);
        fs::rename(&self.path, &self.dest).map_err(|e| MemoryError::io(&self.dest, e))?;
        self.renamed = true;
        sync_dir(parent_dir(&self.dest))
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        if !self.renamed {
            // The write failed or was abandoned: nothing may see it. Close first.
            drop(self.writer.take());
            let _ = fs::remove_file(&self.path);
        }
    }
}

/// Writes `bytes` to `dest` atomically.
pub(crate) fn write_file_atomic(dest: &Path, bytes: &[u8]) -> Result<()> {
    let mut tmp = TempFile::create(dest)?;
    tmp.write_all(bytes)?;
    tmp.persist()
}

/// Fsyncs a directory so that renames and creations inside it are durable.
pub(crate) fn sync_dir(dir: &Path) -> Result<()> {
    File::open(dir).and_then(|d| d.sync_all()).map_err(|e| MemoryError::io(dir, e))
}

fn parent_dir(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}
