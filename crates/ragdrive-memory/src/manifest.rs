//! The MANIFEST file: the single commit point of a memory. It names the segment and
//! embedding files that make up the current state; replacing it (atomically) is what
//! makes an append or a re-embedding visible. Layout in docs/memory-format.md.

use std::io::Read;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::codec::{check_magic, check_version, crc32, ByteReader, ByteWriter};
use crate::embfile;
use crate::entry::FrameGeometry;
use crate::error::{MemoryError, Result};
use ragdrive_core::atomic::write_atomic;

pub(crate) const MANIFEST_NAME: &str = "MANIFEST";
const MAGIC: &[u8; 8] = b"RDMEMMAN";
/// magic, version u32, body length u64, body CRC32 u32.
const PREAMBLE_LEN: usize = 8 + 4 + 8 + 4;
/// A manifest is small (a few hundred bytes per segment); anything larger is not ours.
const MAX_BODY_LEN: u64 = 256 << 20;
/// The widest embedding or retriever input a memory may have (values per row); real ones
/// are a few thousand.
pub(crate) const MAX_DIM: u32 = 1 << 20;
/// The most bytes one entry's frames may take (e.g. 8 x 224 x 224 x 3 is 1.2 MB).
pub(crate) const MAX_FRAME_BYTES: u64 = 1 << 30;

/// Properties shared by every entry of a memory, fixed at creation (the embedding part
/// changes only through `Memory::replace_embeddings`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MemoryHeader {
    /// Width D of the hybrid embeddings.
    pub embedding_dim: u32,
    /// Width of the raw retriever input (video embedding width + 28).
    pub retrieval_input_dim: u32,
    /// Identifies the retriever weights that produced the embeddings.
    pub retriever_fingerprint: String,
    /// Identifies the video tower + projector; keys the encoded-video cache.
    pub model_fingerprint: String,
    /// Geometry of every entry's stored frames.
    pub frames: FrameGeometry,
}

impl MemoryHeader {
    pub(crate) fn validate(&self) -> std::result::Result<(), String> {
        for (name, dim) in [("embedding_dim", self.embedding_dim), ("retrieval_input_dim", self.retrieval_input_dim)] {
            if dim == 0 || dim > MAX_DIM {
                return Err(format!("{name} must be between 1 and {MAX_DIM}, not {dim}"));
            }
        }
        let g = self.frames;
        if g.t == 0 || g.h == 0 || g.w == 0 {
            return Err(format!("frame geometry {g:?} has a zero dimension"));
        }
        if g.byte_len() > MAX_FRAME_BYTES {
            return Err(format!("frame geometry {g:?} takes more than {MAX_FRAME_BYTES} bytes per entry"));
        }
        Ok(())
    }
}

/// One immutable segment (a data file) and its current embedding file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SegmentRef {
    pub data_file: String,
    pub data_len: u64,
    pub rows: u64,
    pub embeddings_file: String,
    pub embeddings_len: u64,
    /// Rows superseded by a later entry with the same id (ascending, unique).
    pub dead_rows: Vec<u64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Manifest {
    /// Increases by one with every commit; new file names embed it, so a commit never
    /// writes over a file the previous manifest references.
    pub generation: u64,
    pub header: MemoryHeader,
    pub segments: Vec<SegmentRef>,
}

impl Manifest {
    pub(crate) fn write(&self, dir: &Path) -> Result<()> {
        let body = serde_json::to_vec_pretty(self).expect("manifest serialises");
        let mut w = ByteWriter::default();
        w.buf.extend_from_slice(MAGIC);
        w.u32(crate::FORMAT_VERSION);
        w.u64(body.len() as u64);
        w.u32(crc32(&body));
        w.buf.extend_from_slice(&body);
        Ok(write_atomic(&dir.join(MANIFEST_NAME), &w.buf)?)
    }

    pub(crate) fn read(dir: &Path) -> Result<Manifest> {
        let path = dir.join(MANIFEST_NAME);
        let file = std::fs::File::open(&path).map_err(|e| MemoryError::io(&path, e))?;
        // A larger file is refused below; reading one byte more than the largest valid
        // manifest is enough to see that, and never reads a huge file.
        let mut bytes = Vec::new();
        file.take(PREAMBLE_LEN as u64 + MAX_BODY_LEN + 1)
            .read_to_end(&mut bytes)
            .map_err(|e| MemoryError::io(&path, e))?;
        check_magic(&path, &bytes, MAGIC, "manifest")?;
        if bytes.len() < PREAMBLE_LEN {
            return Err(MemoryError::truncated(
                &path,
                format!("{} bytes, the preamble alone is {PREAMBLE_LEN}", bytes.len()),
            ));
        }
        let mut r = ByteReader::new(&bytes[8..PREAMBLE_LEN], &path, "manifest preamble");
        check_version(&path, r.u32()?, "manifest")?;
        let body_len = r.u64()?;
        let body_crc = r.u32()?;
        if body_len > MAX_BODY_LEN {
            return Err(MemoryError::corrupt(&path, format!("body length {body_len} is implausible")));
        }
        let body = &bytes[PREAMBLE_LEN..];
        if (body.len() as u64) < body_len {
            return Err(MemoryError::truncated(&path, format!("body has {} of its {body_len} bytes", body.len())));
        }
        if body.len() as u64 > body_len {
            return Err(MemoryError::corrupt(
                &path,
                format!("{} bytes follow the {body_len}-byte body", body.len() as u64 - body_len),
            ));
        }
        if crc32(body) != body_crc {
            return Err(MemoryError::corrupt(&path, "body checksum mismatch"));
        }
        let manifest: Manifest = serde_json::from_slice(body)
            .map_err(|e| MemoryError::corrupt(&path, format!("body does not parse: {e}")))?;
        manifest.validate().map_err(|detail| MemoryError::corrupt(&path, detail))?;
        Ok(manifest)
    }

    fn validate(&self) -> std::result::Result<(), String> {
        self.header.validate()?;
        for seg in &self.segments {
            for name in [&seg.data_file, &seg.embeddings_file] {
                if !is_plain_file_name(name) {
                    return Err(format!("segment file name {name:?} is not a plain file name"));
                }
            }
            // Every file a commit writes is numbered by that commit's generation, so a
            // listed file numbered above the manifest's own generation means the manifest
            // was rolled back or edited; a writer trusting it would reuse live names.
            for (name, number) in [
                (&seg.data_file, file_generation(&seg.data_file, ".data")),
                (&seg.embeddings_file, file_generation(&seg.embeddings_file, "")),
            ] {
                match number {
                    Some(n) if n <= self.generation => {}
                    Some(n) => {
                        return Err(format!(
                            "generation {} is lower than that of the file it lists, {name} ({n}); \
                             the manifest was rolled back or edited",
                            self.generation
                        ))
                    }
                    None => return Err(format!("segment file name {name:?} is not one a writer makes")),
                }
            }
            if Some(seg.embeddings_len) != embfile::file_len(seg.rows, self.header.embedding_dim) {
                return Err(format!(
                    "segment {}: embeddings_len {} does not fit {} rows of {} values",
                    seg.data_file, seg.embeddings_len, seg.rows, self.header.embedding_dim
                ));
            }
            let ascending = seg.dead_rows.windows(2).all(|w| w[0] < w[1]);
            if !ascending || seg.dead_rows.last().is_some_and(|&r| r >= seg.rows) {
                return Err(format!(
                    "segment {}: dead rows are not ascending row numbers below {}",
                    seg.data_file, seg.rows
                ));
            }
        }
        Ok(())
    }
}

/// The commit number in a segment file name: `N` of `seg-N.data`, `G` of `seg-N.emb-G`
/// (`suffix` is `.data` for data files, empty for embedding files).
fn file_generation(name: &str, suffix: &str) -> Option<u64> {
    let stem = name.strip_prefix("seg-")?;
    let digits = if suffix.is_empty() { stem.split_once(".emb-")?.1 } else { stem.strip_suffix(suffix)? };
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    digits.parse().ok()
}

/// File names written by this crate: ASCII letters, digits, '-', '.', not starting with '.'.
fn is_plain_file_name(name: &str) -> bool {
    !name.is_empty()
        && !name.starts_with('.')
        && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '.')
}
