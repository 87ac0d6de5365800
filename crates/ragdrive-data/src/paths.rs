//! Lexical path helpers for manifests, whose paths are stored relative to the manifest.

use anyhow::{Context, Result};
use std::path::{Component, Path, PathBuf};

/// Makes `path` absolute (against the current directory) and removes `.` and `..`
/// components lexically, without touching the file system (symlinks are not resolved).
pub fn absolute_normalised(path: &Path) -> Result<PathBuf> {
    let absolute = std::path::absolute(path).with_context(|| format!("cannot make {} absolute", path.display()))?;
    let mut out = PathBuf::new();
    for component in absolute.components() {
        match component {
            Component::CurDir => {}
            Component::ParentDir => {
                out.pop();
            }
            other => out.push(other.as_os_str()),
        }
    }
    Ok(out)
}

/// The path that leads from directory `base` to `target`, e.g. `../videos/a.mov`.
/// Both are first made absolute; on Windows, paths on different drives stay absolute.
pub fn relative_to(target: &Path, base: &Path) -> Result<PathBuf> {
    let target = absolute_normalised(target)?;
    let base = absolute_normalised(base)?;
    let target_parts: Vec<_> = target.components().collect();
    let base_parts: Vec<_> = base.components().collect();
    let common = target_parts.iter().zip(&base_parts).take_while(|(a, b)| a == b).count();
    if common == 0 {
        return Ok(target);
    }
    let mut out = PathBuf::new();
    for _ in common..base_parts.len() {
        out.push("..");
    }
    for part in &target_parts[common..] {
        out.push(part.as_os_str());
    }
    Ok(out)
}

/// The directory holding `file` (`.` for a bare file name).
pub fn parent_dir(file: &Path) -> &Path {
    match file.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_paths_go_up_and_down() {
        assert_eq!(
            relative_to(Path::new("/data/videos/a.mov"), Path::new("/data/out")).unwrap(),
            PathBuf::from("../videos/a.mov")
        );
        assert_eq!(
            relative_to(Path::new("/data/out/frames/0.png"), Path::new("/data/out/")).unwrap(),
            PathBuf::from("frames/0.png")
        );
        assert_eq!(relative_to(Path::new("/data/./x/../a.png"), Path::new("/data")).unwrap(), PathBuf::from("a.png"));
    }
}
