//! Listing the frame images of a directory in natural name order.

use anyhow::{bail, Context, Result};
use std::cmp::Ordering;
use std::path::{Path, PathBuf};

/// File extensions (lower case) taken as frames.
const FRAME_EXTENSIONS: [&str; 4] = ["png", "jpg", "jpeg", "webp"];

/// Whether `path` has a PNG/JPEG/WebP extension (case-insensitive).
pub fn is_frame_file(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| FRAME_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

/// The PNG/JPEG/WebP files directly inside `dir`, in natural order (`f2.png` before
/// `f10.png`). Other files and subdirectories are ignored; a directory without frames
/// is an error.
pub fn list_frame_dir(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir).with_context(|| format!("cannot read frame directory {}", dir.display()))?;
    let mut frames = Vec::new();
    for entry in entries {
        let entry = entry.with_context(|| format!("cannot read frame directory {}", dir.display()))?;
        let path = entry.path();
        if path.is_file() && is_frame_file(&path) {
            frames.push(path);
        }
    }
    if frames.is_empty() {
        bail!(
            "frame directory {} holds no frames (files ending in {})",
            dir.display(),
            FRAME_EXTENSIONS.map(|e| format!(".{e}")).join(", ")
        );
    }
    frames.sort_by(|a, b| natural_cmp(&file_name(a), &file_name(b)));
    Ok(frames)
}

fn file_name(path: &Path) -> String {
    path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
}

/// Natural order: runs of ASCII digits compare as numbers, other runs as text; equal
/// keys (e.g. `01` vs `1`) fall back to plain string order so the order is total.
pub fn natural_cmp(a: &str, b: &str) -> Ordering {
    let (ka, kb) = (chunks(a), chunks(b));
    for (ca, cb) in ka.iter().zip(&kb) {
        let ord = match (ca, cb) {
            (Chunk::Number(x), Chunk::Number(y)) => {
                let (x, y) = (x.trim_start_matches('0'), y.trim_start_matches('0'));
                x.len().cmp(&y.len()).then_with(|| x.cmp(y))
            }
            (Chunk::Text(x), Chunk::Text(y)) => x.cmp(y),
            (Chunk::Number(_), Chunk::Text(_)) => Ordering::Less,
            (Chunk::Text(_), Chunk::Number(_)) => Ordering::Greater,
        };
        if ord != Ordering::Equal {
            return ord;
        }
    }
    ka.len().cmp(&kb.len()).then_with(|| a.cmp(b))
}

enum Chunk<'a> {
    Number(&'a str),
    Text(&'a str),
}

fn chunks(s: &str) -> Vec<Chunk<'_>> {
    let mut out = Vec::new();
    let bytes = s.as_bytes();
    let mut start = 0;
    while start < bytes.len() {
        let digit = bytes[start].is_ascii_digit();
        let mut end = start + 1;
        while end < bytes.len() && bytes[end].is_ascii_digit() == digit {
            end += 1;
        }
        // Digit runs are ASCII, so these are char boundaries.
        let piece = &s[start..end];
        out.push(if digit { Chunk::Number(piece) } else { Chunk::Text(piece) });
        start = end;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn natural_order_compares_numbers_by_value() {
        let mut names = vec!["f10.png", "f2.png", "f1.png", "f02.png", "g.png", "f0.png"];
        names.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(names, ["f0.png", "f1.png", "f02.png", "f2.png", "f10.png", "g.png"]);
    }

    #[test]
    fn directory_listing_skips_non_frames_and_rejects_empty_directories() {
        let dir = tempfile::tempdir().unwrap();
        for name in ["10.png", "9.JPG", "notes.txt", "1.jpeg"] {
            std::fs::write(dir.path().join(name), b"").unwrap();
        }
        std::fs::create_dir(dir.path().join("5.png")).unwrap();
        let names: Vec<_> = list_frame_dir(dir.path()).unwrap().iter().map(|p| file_name(p)).collect();
        assert_eq!(names, ["1.jpeg", "9.JPG", "10.png"]);
        let empty = tempfile::tempdir().unwrap();
        let err = format!("{:#}", list_frame_dir(empty.path()).unwrap_err());
        assert!(err.contains("holds no frames"), "{err}");
    }
}
