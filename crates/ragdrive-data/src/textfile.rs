//! Reading the text files the crate parses (manifests, clip files, BDD-X CSV and info
//! JSON): UTF-8, with an optional byte order mark at the start, which editors on Windows
//! write and JSON and CSV parsers would otherwise take for content.

use anyhow::{Context, Result};
use std::path::Path;

/// The UTF-8 byte order mark.
const BOM: &[u8] = b"\xef\xbb\xbf";

/// `bytes` without a leading UTF-8 byte order mark.
pub fn strip_bom(bytes: &[u8]) -> &[u8] {
    bytes.strip_prefix(BOM).unwrap_or(bytes)
}

/// The whole file as UTF-8 text, a leading byte order mark removed; `what` names the
/// kind of file in errors ("manifest", "info file").
pub fn read_text(path: &Path, what: &str) -> Result<String> {
    let mut bytes = std::fs::read(path).with_context(|| format!("cannot read {what} {}", path.display()))?;
    if bytes.starts_with(BOM) {
        bytes.drain(..BOM.len());
    }
    String::from_utf8(bytes).map_err(|e| {
        anyhow::anyhow!(
            "{what} {} is not UTF-8 text (invalid byte at offset {})",
            path.display(),
            e.utf8_error().valid_up_to()
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_leading_bom_is_dropped_and_only_there() {
        assert_eq!(strip_bom(b"\xef\xbb\xbf{}"), b"{}");
        assert_eq!(strip_bom(b"{}\xef\xbb\xbf"), b"{}\xef\xbb\xbf");
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.jsonl");
        std::fs::write(&path, b"\xef\xbb\xbfab").unwrap();
        assert_eq!(read_text(&path, "manifest").unwrap(), "ab");
        std::fs::write(&path, b"ab\xff").unwrap();
        let err = read_text(&path, "manifest").unwrap_err().to_string();
        assert!(err.contains("m.jsonl is not UTF-8") && err.contains("offset 2"), "{err}");
    }
}
