//! Fingerprints of model and retriever directories: what a memory's header records as
//! `model_fingerprint` / `retriever_fingerprint`, so that a query made with other weights
//! is refused. A 64-bit FNV-1a hash over the weight and config files' names, sizes and
//! contents (whole files up to 64 MiB; larger files by their first MiB, 64 windows of
//! 64 KiB spread evenly and their last 64 KiB), formatted `v1-<16 hex digits>`.
//! Retraining or re-exporting weights changes them; moving or copying a directory does not.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use ragdrive_core::fnv::Fnv1a64;

/// Fingerprint of a retriever directory (`retriever.json`, its weights file). A
/// model directory's is `ModelDir::fingerprint`, over the files it opened.
pub fn retriever_fingerprint(dir: &Path) -> Result<String> {
    use crate::models::retriever::{weights_path, CONFIG_FILE};
    files_fingerprint(&[dir.join(CONFIG_FILE), weights_path(dir)])
}

const FULL_HASH_LIMIT: u64 = 64 << 20;
const HEAD_BYTES: u64 = 1 << 20;
const WINDOW_BYTES: u64 = 64 << 10;
const WINDOWS: u64 = 64;

/// The fingerprint of `files` (in the given order; see the module doc).
pub fn files_fingerprint(files: &[PathBuf]) -> Result<String> {
    use std::io::{Read, Seek, SeekFrom};
    let mut h = Fnv1a64::new();
    for path in files {
        let mut file = std::fs::File::open(path).with_context(|| format!("fingerprinting {}", path.display()))?;
        let len = file.metadata().with_context(|| format!("fingerprinting {}", path.display()))?.len();
        h.update(path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default().as_bytes());
        h.update(&len.to_le_bytes());
        let mut read_at = |offset: u64, count: u64, h: &mut Fnv1a64| -> Result<()> {
            let mut buf = vec![0u8; count as usize];
            file.seek(SeekFrom::Start(offset))?;
            file.read_exact(&mut buf).with_context(|| format!("reading {}", path.display()))?;
            h.update(&buf);
            Ok(())
        };
        if len <= FULL_HASH_LIMIT {
            read_at(0, len, &mut h)?;
        } else {
            read_at(0, HEAD_BYTES, &mut h)?;
            let span = len - WINDOW_BYTES;
            for w in 0..WINDOWS {
                read_at(HEAD_BYTES.max(span / WINDOWS * w), WINDOW_BYTES, &mut h)?;
            }
            read_at(span, WINDOW_BYTES, &mut h)?;
        }
    }
    Ok(format!("v1-{:016x}", h.finish()))
}
