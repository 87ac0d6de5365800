//! Embedding files: the `[rows, dim]` f32 hybrid embeddings of one segment, stored apart
//! from the segment so that re-embedding after retriever training rewrites only these.
//! Layout in docs/memory-format.md.

use std::io::Read;
use std::path::Path;

use crate::codec::{check_magic, check_version, crc32, f32s_from_le, f32s_to_le, ByteReader, ByteWriter};
use crate::error::{MemoryError, Result};
use ragdrive_core::atomic::AtomicFile;

const MAGIC: &[u8; 8] = b"RDMEMEMB";
/// magic, version u32, dim u32, rows u64, payload CRC32 u32, header CRC32 u32.
const HEADER_LEN: usize = 8 + 4 + 4 + 8 + 4 + 4;

/// The length of the embedding file of `rows` x `dim` values, `None` where no file can
/// be that long.
pub(crate) fn file_len(rows: u64, dim: u32) -> Option<u64> {
    rows.checked_mul(dim as u64)?.checked_mul(4)?.checked_add(HEADER_LEN as u64)
}

/// Writes `values` (`rows * dim`, row-major) durably to `dest`; returns the file length.
pub(crate) fn write(dest: &Path, dim: u32, values: &[f32]) -> Result<u64> {
    let payload = f32s_to_le(values);
    let mut h = ByteWriter::default();
    h.buf.extend_from_slice(MAGIC);
    h.u32(crate::FORMAT_VERSION);
    h.u32(dim);
    h.u64((values.len() / dim as usize) as u64);
    h.u32(crc32(&payload));
    let header_crc = crc32(&h.buf);
    h.u32(header_crc);
    let mut tmp = AtomicFile::create(dest)?;
    tmp.write_all(&h.buf)?;
    tmp.write_all(&payload)?;
    tmp.persist()?;
    Ok((HEADER_LEN + payload.len()) as u64)
}

/// Reads an embedding file, checking it against what the manifest records (which has
/// checked that `expected_len` is [`file_len`] of `rows` x `dim`). The length is checked
/// before the file is read, so a damaged manifest cannot make it read a huge file.
pub(crate) fn read(path: &Path, expected_len: u64, rows: u64, dim: u32) -> Result<Vec<f32>> {
    let file = std::fs::File::open(path).map_err(|e| MemoryError::io(path, e))?;
    let len = file.metadata().map_err(|e| MemoryError::io(path, e))?.len();
    let mut bytes = Vec::new();
    // The magic is checked first, so that a foreign file is named as such whatever its length.
    file.take(expected_len.min(len).max(8)).read_to_end(&mut bytes).map_err(|e| MemoryError::io(path, e))?;
    check_magic(path, &bytes, MAGIC, "embedding")?;
    if len < expected_len {
        return Err(MemoryError::truncated(path, format!("{len} bytes, the manifest records {expected_len}")));
    }
    if len > expected_len {
        return Err(MemoryError::corrupt(path, format!("{len} bytes, the manifest records {expected_len}")));
    }
    if bytes.len() < HEADER_LEN {
        return Err(MemoryError::truncated(path, "shorter than its header"));
    }
    let mut r = ByteReader::new(&bytes[8..HEADER_LEN], path, "embedding header");
    check_version(path, r.u32()?, "embedding")?;
    let file_dim = r.u32()?;
    let file_rows = r.u64()?;
    let payload_crc = r.u32()?;
    let header_crc = r.u32()?;
    if crc32(&bytes[..HEADER_LEN - 4]) != header_crc {
        return Err(MemoryError::corrupt(path, "header checksum mismatch"));
    }
    if file_dim != dim || file_rows != rows {
        return Err(MemoryError::corrupt(
            path,
            format!("holds {file_rows} x {file_dim}, the manifest expects {rows} x {dim}"),
        ));
    }
    let payload = &bytes[HEADER_LEN..];
    if Some(bytes.len() as u64) != file_len(rows, dim) {
        return Err(MemoryError::corrupt(path, format!("payload is {} bytes, not {rows} x {dim} f32", payload.len())));
    }
    if crc32(payload) != payload_crc {
        return Err(MemoryError::corrupt(path, "payload checksum mismatch"));
    }
    Ok(f32s_from_le(payload))
}
