//! Crash-safe file writes: data goes to a temporary file in the destination's directory,
//! is fsynced, renamed over the destination, and the directory is fsynced. A crash or a
//! full disk at any point leaves either the old file or the complete new one, and a
//! failed or abandoned write leaves no temporary file behind.

use std::fmt;
use std::fs::{self, File, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Prefix of every temporary file [`AtomicFile`] creates. Such a file is never the
/// destination of anything, so a directory's owner may delete any it finds.
pub const TMP_PREFIX: &str = ".tmp-";

static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// An I/O failure and the file it happened to.
#[derive(Debug)]
pub struct WriteError {
    pub path: PathBuf,
    pub source: io::Error,
}

impl WriteError {
    fn new(path: &Path, source: io::Error) -> Self {
        Self { path: path.to_path_buf(), source }
    }
}

impl fmt::Display for WriteError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "cannot write {}: {}", self.path.display(), self.source)
    }
}

impl std::error::Error for WriteError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.source)
    }
}

/// A temporary file that becomes its destination on [`AtomicFile::persist`] and is
/// deleted if dropped before that.
pub struct AtomicFile {
    path: PathBuf,
    dest: PathBuf,
    writer: Option<BufWriter<File>>,
    /// Set once the rename succeeded; until then `Drop` deletes the temporary file.
    renamed: bool,
}

impl AtomicFile {
    /// Creates `.tmp-<name>.<pid>.<n>` beside `dest`.
    pub fn create(dest: &Path) -> Result<AtomicFile, WriteError> {
        let name = dest.file_name().ok_or_else(|| {
            WriteError::new(dest, io::Error::new(io::ErrorKind::InvalidInput, "the path names no file"))
        })?;
        let unique = TMP_COUNTER.fetch_add(1, Ordering::Relaxed);
        let path =
            parent_dir(dest).join(format!("{TMP_PREFIX}{}.{}.{unique}", name.to_string_lossy(), std::process::id()));
        let file =
            OpenOptions::new().write(true).create_new(true).open(&path).map_err(|e| WriteError::new(&path, e))?;
        Ok(AtomicFile {
            path,
            dest: dest.to_path_buf(),
            writer: Some(BufWriter::with_capacity(1 << 20, file)),
            renamed: false,
        })
    }

    pub fn write_all(&mut self, bytes: &[u8]) -> Result<(), WriteError> {
        let writer = self.writer.as_mut().expect("AtomicFile used after persist");
        writer.write_all(bytes).map_err(|e| WriteError::new(&self.path, e))
    }

    /// Flushes, fsyncs, renames onto the destination and fsyncs the directory.
    pub fn persist(mut self) -> Result<(), WriteError> {
        let writer = self.writer.take().expect("AtomicFile persisted twice");
        let file = writer.into_inner().map_err(|e| WriteError::new(&self.path, e.into_error()))?;
        file.sync_all().map_err(|e| WriteError::new(&self.path, e))?;
        drop(file);
        fs::rename(&self.path, &self.dest).map_err(|e| WriteError::new(&self.dest, e))?;
        self.renamed = true;
        sync_dir(parent_dir(&self.dest))
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if !self.renamed {
            // The write failed or was abandoned: nothing may see it. Close first.
            drop(self.writer.take());
            let _ = fs::remove_file(&self.path);
        }
    }
}

/// Writes `bytes` to `dest` atomically.
pub fn write_atomic(dest: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    let mut file = AtomicFile::create(dest)?;
    file.write_all(bytes)?;
    file.persist()
}

/// Fsyncs a directory so that renames and creations inside it are durable.
pub fn sync_dir(dir: &Path) -> Result<(), WriteError> {
    File::open(dir).and_then(|d| d.sync_all()).map_err(|e| WriteError::new(dir, e))
}

/// The directory a path's file lives in (`.` for a bare file name).
pub fn parent_dir(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replaces_content_and_leaves_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out.jsonl");
        write_atomic(&target, b"old").unwrap();
        write_atomic(&target, b"new").unwrap();
        assert_eq!(fs::read(&target).unwrap(), b"new");
        let names: Vec<_> = fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 1, "left files behind: {names:?}");
    }

    #[test]
    fn abandoned_write_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("x");
        let mut f = AtomicFile::create(&target).unwrap();
        f.write_all(b"partial").unwrap();
        drop(f);
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn missing_directory_is_an_error_naming_the_file() {
        let err = write_atomic(Path::new("/nonexistent-dir-ragdrive/x.jsonl"), b"x").unwrap_err();
        assert!(err.to_string().contains("nonexistent-dir-ragdrive"), "{err}");
    }
}
