//! Little-endian encoding helpers shared by the on-disk file kinds (docs/memory-format.md).

use std::path::Path;

use crate::error::{MemoryError, Result};

/// Appends little-endian values to a byte buffer.
#[derive(Default)]
pub(crate) struct ByteWriter {
    pub(crate) buf: Vec<u8>,
}

impl ByteWriter {
    pub(crate) fn u32(&mut self, v: u32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub(crate) fn u64(&mut self, v: u64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub(crate) fn f32s(&mut self, values: &[f32]) {
        for v in values {
            self.buf.extend_from_slice(&v.to_le_bytes());
        }
    }

    pub(crate) fn f64s(&mut self, values: &[f64]) {
        for v in values {
            self.buf.extend_from_slice(&v.to_le_bytes());
        }
    }

    /// A `u32` byte length followed by the UTF-8 bytes.
    pub(crate) fn str(&mut self, s: &str) {
        self.u32(s.len() as u32);
        self.buf.extend_from_slice(s.as_bytes());
    }
}

/// Reads little-endian values from a byte slice; running past the end is reported as
/// corruption of `what` in `path` (the caller has already checked the section length).
pub(crate) struct ByteReader<'a> {
    bytes: &'a [u8],
    pos: usize,
    path: &'a Path,
    what: &'static str,
}

impl<'a> ByteReader<'a> {
    pub(crate) fn new(bytes: &'a [u8], path: &'a Path, what: &'static str) -> Self {
        ByteReader { bytes, pos: 0, path, what }
    }

    pub(crate) fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.bytes.len());
        match end {
            Some(end) => {
                let out = &self.bytes[self.pos..end];
                self.pos = end;
                Ok(out)
            }
            None => Err(MemoryError::corrupt(
                self.path,
                format!(
                    "{} ends early: needed {n} bytes at offset {}, {} left",
                    self.what,
                    self.pos,
                    self.bytes.len() - self.pos
                ),
            )),
        }
    }

    pub(crate) fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().expect("4 bytes")))
    }

    pub(crate) fn u64(&mut self) -> Result<u64> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes")))
    }

    /// `n` f32 values; the bytes are taken before anything is allocated, so a count read
    /// from a damaged file cannot allocate more than the section holds.
    pub(crate) fn f32_vec(&mut self, n: usize) -> Result<Vec<f32>> {
        let len = n.checked_mul(4).ok_or_else(|| {
            MemoryError::corrupt(self.path, format!("{} holds an impossible count of {n} values", self.what))
        })?;
        Ok(f32s_from_le(self.take(len)?))
    }

    pub(crate) fn f64s_into(&mut self, out: &mut [f64]) -> Result<()> {
        let bytes = self.take(out.len() * 8)?;
        for (dst, src) in out.iter_mut().zip(bytes.chunks_exact(8)) {
            *dst = f64::from_le_bytes(src.try_into().expect("8 bytes"));
        }
        Ok(())
    }

    pub(crate) fn str(&mut self) -> Result<String> {
        let len = self.u32()? as usize;
        let bytes = self.take(len)?;
        String::from_utf8(bytes.to_vec())
            .map_err(|_| MemoryError::corrupt(self.path, format!("{} holds a string that is not UTF-8", self.what)))
    }

    /// Bytes consumed so far.
    pub(crate) fn position(&self) -> usize {
        self.pos
    }

    pub(crate) fn is_at_end(&self) -> bool {
        self.pos == self.bytes.len()
    }
}

/// Decodes a little-endian f32 payload.
pub(crate) fn f32s_from_le(bytes: &[u8]) -> Vec<f32> {
    bytes.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes"))).collect()
}

/// Encodes f32 values little-endian.
pub(crate) fn f32s_to_le(values: &[f32]) -> Vec<u8> {
    let mut w = ByteWriter::default();
    w.f32s(values);
    w.buf
}

/// Checks the 8 magic bytes at the start of a file. `head` may be shorter than 8 bytes
/// for tiny files: a prefix of the magic (or nothing) is reported as truncation, anything
/// else as a foreign file.
pub(crate) fn check_magic(path: &Path, head: &[u8], magic: &[u8; 8], kind: &'static str) -> Result<()> {
    if head.len() >= 8 && &head[..8] == magic {
        return Ok(());
    }
    if head.len() < 8 && magic.starts_with(head) {
        return Err(MemoryError::truncated(
            path,
            format!("only {} bytes, shorter than the {kind} file magic", head.len()),
        ));
    }
    let shown: Vec<String> = head.iter().take(8).map(|b| format!("{b:02x}")).collect();
    Err(MemoryError::Foreign {
        path: path.to_path_buf(),
        kind,
        expected: String::from_utf8_lossy(magic).into_owned(),
        found: shown.join(" "),
    })
}

/// Checks a file's format version against the one this build writes.
pub(crate) fn check_version(path: &Path, found: u32, kind: &'static str) -> Result<()> {
    if found == crate::FORMAT_VERSION {
        Ok(())
    } else {
        Err(MemoryError::UnsupportedVersion { path: path.to_path_buf(), kind, found, supported: crate::FORMAT_VERSION })
    }
}

pub(crate) fn crc32(bytes: &[u8]) -> u32 {
    crc32fast::hash(bytes)
}
