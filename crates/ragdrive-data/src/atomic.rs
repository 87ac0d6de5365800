//! Atomic file writes: the target either keeps its old content or gets the new one whole.

use anyhow::{Context, Result};
use std::fs;
use std::io::Write;
use std::path::Path;

/// Writes `bytes` to `path` atomically: a temporary file in the same directory is
/// written, fsynced and renamed over `path`, then the directory is fsynced (on Unix) so
/// the rename itself is durable.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let file_name =
        path.file_name().with_context(|| format!("cannot write {}: the path names no file", path.display()))?;
    let tmp_path = dir.join(format!(".{}.tmp-{}", file_name.to_string_lossy(), std::process::id()));
    let write_tmp = || -> Result<()> {
        let mut file = fs::File::create(&tmp_path)
            .with_context(|| format!("cannot create temporary file {}", tmp_path.display()))?;
        file.write_all(bytes).with_context(|| format!("cannot write {}", tmp_path.display()))?;
        file.sync_all().with_context(|| format!("cannot fsync {}", tmp_path.display()))?;
        fs::rename(&tmp_path, path)
            .with_context(|| format!("cannot rename {} to {}", tmp_path.display(), path.display()))
    };
    if let Err(e) = write_tmp() {
        // Best effort: a leftover temporary file is harmless but untidy.
        let _ = fs::remove_file(&tmp_path);
        return Err(e);
    }
    #[cfg(unix)]
    {
        let dir_handle =
            fs::File::open(dir).with_context(|| format!("cannot open directory {} to fsync it", dir.display()))?;
        dir_handle.sync_all().with_context(|| format!("cannot fsync directory {}", dir.display()))?;
    }
    Ok(())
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
    fn missing_directory_is_an_error_naming_the_file() {
        let err = write_atomic(Path::new("/nonexistent-dir-ragdrive/x.jsonl"), b"x").unwrap_err();
        assert!(format!("{err:#}").contains("nonexistent-dir-ragdrive"), "{err:#}");
    }
}
