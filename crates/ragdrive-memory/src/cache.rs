//! Cache of encoded example videos (the projected video-token rows the LLM consumes),
//! so that an entry used as an in-context example is encoded once per model.
//!
//! Layout: `MEM/cache/<fnv64(fingerprint)>/<fnv64(id)>.video`, one file per entry (format
//! in docs/memory-format.md). Each file also stores the id and fingerprint it belongs to, so a hash
//! collision or a stale file reads as a miss. A `put` under a new model fingerprint
//! deletes the directories of every other fingerprint: the cache holds one model's
//! encodings at a time. The cache is derived data: a missing, foreign or corrupt file is
//! a miss (and is deleted), never an error.

use std::fs;
use std::path::{Path, PathBuf};

use crate::codec::{check_magic, check_version, crc32, f32s_from_le, f32s_to_le, ByteReader, ByteWriter};
use crate::error::{MemoryError, Result};
use ragdrive_core::atomic::write_atomic;
use ragdrive_core::fnv::fnv1a64;

const MAGIC: &[u8; 8] = b"RDMEMVID";
const CACHE_DIR: &str = "cache";

/// One cached encoding: `rows` x `width` f32, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct CachedVideo {
    pub rows: u32,
    pub width: u32,
    pub data: Vec<f32>,
}

pub struct VideoCache {
    root: PathBuf,
}

impl VideoCache {
    /// The cache of the memory in `memory_dir` (nothing is created until `put`).
    pub fn new(memory_dir: &Path) -> VideoCache {
        VideoCache { root: memory_dir.join(CACHE_DIR) }
    }

    /// The cached encoding of `id` under model `fingerprint`, if there is a valid one.
    pub fn get(&self, id: &str, fingerprint: &str) -> Option<CachedVideo> {
        let path = self.file_path(id, fingerprint);
        let bytes = fs::read(&path).ok()?;
        match decode(&path, &bytes, id, fingerprint) {
            Ok(video) => video,
            Err(_) => {
                let _ = fs::remove_file(&path);
                None
            }
        }
    }

    /// Stores an encoding atomically; drops the encodings of other fingerprints.
    pub fn put(&self, id: &str, fingerprint: &str, rows: u32, width: u32, data: &[f32]) -> Result<()> {
        if data.len() != rows as usize * width as usize {
            return Err(MemoryError::InvalidArgument(format!(
                "video cache entry {id:?}: {} values given for {rows} x {width}",
                data.len()
            )));
        }
        let fp_dir = self.root.join(hash_name(fingerprint));
        self.drop_other_fingerprints(&fp_dir)?;
        fs::create_dir_all(&fp_dir).map_err(|e| MemoryError::io(&fp_dir, e))?;
        let payload = f32s_to_le(data);
        let mut w = ByteWriter::default();
        w.buf.extend_from_slice(MAGIC);
        w.u32(crate::FORMAT_VERSION);
        w.u32(rows);
        w.u32(width);
        w.str(id);
        w.str(fingerprint);
        w.u32(crc32(&payload));
        let header_crc = crc32(&w.buf);
        w.u32(header_crc);
        w.buf.extend_from_slice(&payload);
        Ok(write_atomic(&self.file_path(id, fingerprint), &w.buf)?)
    }

    /// Removes every cached encoding.
    pub fn clear(&self) -> Result<()> {
        match fs::remove_dir_all(&self.root) {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(e) => Err(MemoryError::io(&self.root, e)),
        }
    }

    /// Total bytes of cache files.
    pub fn disk_bytes(&self) -> u64 {
        let Ok(dirs) = fs::read_dir(&self.root) else {
            return 0;
        };
        dirs.flatten()
            .filter_map(|d| fs::read_dir(d.path()).ok())
            .flat_map(|files| files.flatten())
            .filter_map(|f| f.metadata().ok())
            .map(|m| m.len())
            .sum()
    }

    fn file_path(&self, id: &str, fingerprint: &str) -> PathBuf {
        self.root.join(hash_name(fingerprint)).join(format!("{}.video", hash_name(id)))
    }

    fn drop_other_fingerprints(&self, keep: &Path) -> Result<()> {
        let Ok(listing) = fs::read_dir(&self.root) else {
            return Ok(());
        };
        for item in listing.flatten() {
            let path = item.path();
            if path != keep && path.is_dir() {
                fs::remove_dir_all(&path).map_err(|e| MemoryError::io(&path, e))?;
            }
        }
        Ok(())
    }
}

/// Decodes a cache file; `Ok(None)` when it belongs to another id or fingerprint.
fn decode(path: &Path, bytes: &[u8], id: &str, fingerprint: &str) -> Result<Option<CachedVideo>> {
    check_magic(path, bytes, MAGIC, "video cache")?;
    let mut r = ByteReader::new(&bytes[8..], path, "video cache file");
    check_version(path, r.u32()?, "video cache")?;
    let rows = r.u32()?;
    let width = r.u32()?;
    let stored_id = r.str()?;
    let stored_fp = r.str()?;
    let payload_crc = r.u32()?;
    let header_len = 8 + r.position();
    let header_crc = r.u32()?;
    if crc32(&bytes[..header_len]) != header_crc {
        return Err(MemoryError::corrupt(path, "header checksum mismatch"));
    }
    let values = (rows as usize).checked_mul(width as usize);
    let payload = r.take(values.and_then(|n| n.checked_mul(4)).unwrap_or(usize::MAX))?;
    if !r.is_at_end() || crc32(payload) != payload_crc {
        return Err(MemoryError::corrupt(path, "payload checksum or length mismatch"));
    }
    if stored_id != id || stored_fp != fingerprint {
        return Ok(None);
    }
    Ok(Some(CachedVideo { rows, width, data: f32s_from_le(payload) }))
}

/// 64-bit FNV-1a of `s` as 16 hex digits: a stable, file-system-safe name.
fn hash_name(s: &str) -> String {
    format!("{:016x}", fnv1a64(s.as_bytes()))
}
