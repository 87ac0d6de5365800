//! The safetensors header, read and validated here so that every error names the file and,
//! where one is at fault, the tensor with its dtype, shape and byte range. The format
//! (huggingface/safetensors): an 8-byte little-endian header length n, n bytes of JSON (an
//! object of `name: {dtype, shape, data_offsets: [start, end]}` plus an optional
//! `__metadata__` object of strings), then the data section; the offsets are relative to
//! the data section, tensors are packed back to back without gaps, and the last one ends at
//! the end of the file.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use anyhow::{bail, Result};
use safetensors::Dtype;
use serde::Deserialize;

/// The largest header accepted, as the safetensors crate (`MAX_HEADER_SIZE`).
const MAX_HEADER_BYTES: u64 = 100_000_000;

/// Where one tensor is and what it holds.
#[derive(Debug, Clone)]
pub struct TensorEntry {
    pub dtype: Dtype,
    pub shape: Vec<usize>,
    /// Byte range in the data section.
    pub start: usize,
    pub end: usize,
}

/// A validated header.
pub struct Header {
    /// Byte offset of the data section in the file (8 + header length).
    pub data_start: usize,
    pub tensors: HashMap<String, TensorEntry>,
}

/// One tensor's entry as written.
#[derive(Deserialize)]
struct EntryJson {
    dtype: Dtype,
    shape: Vec<usize>,
    data_offsets: (usize, usize),
}

/// The bytes `shape` of `dtype` take, if that is a whole number that fits a usize.
fn byte_len(dtype: Dtype, shape: &[usize]) -> Option<usize> {
    let bits = shape.iter().try_fold(dtype.bitsize(), |n, &d| n.checked_mul(d))?;
    bits.is_multiple_of(8).then_some(bits / 8)
}

impl Header {
    /// Reads the header of the safetensors file `path` whose whole content is `file`.
    pub fn read(path: &Path, file: &[u8]) -> Result<Self> {
        let at = path.display();
        let Some(len_bytes) = file.first_chunk::<8>() else {
            bail!("{at}: not a safetensors file: {} bytes, too short for the 8-byte header length", file.len());
        };
        let n = u64::from_le_bytes(*len_bytes);
        let after = file.len() as u64 - 8;
        if n > MAX_HEADER_BYTES {
            bail!("{at}: not a safetensors file: the header length field says {n} bytes, more than the {MAX_HEADER_BYTES} a header may have");
        }
        if n > after {
            bail!("{at}: not a safetensors file, or truncated: the header length field says {n} bytes, but only {after} follow it");
        }
        let data_start = 8 + n as usize;
        let text = std::str::from_utf8(&file[8..data_start])
            .map_err(|e| anyhow::anyhow!("{at}: the safetensors header is not UTF-8 ({e})"))?;
        let entries: BTreeMap<String, serde_json::Value> = serde_json::from_str(text)
            .map_err(|e| anyhow::anyhow!("{at}: the safetensors header is not a JSON object of tensors ({e})"))?;
        let data_len = file.len() - data_start;
        let mut tensors = HashMap::new();
        for (name, value) in entries {
            if name == "__metadata__" {
                if serde_json::from_value::<Option<HashMap<String, String>>>(value).is_err() {
                    bail!("{at}: the header's `__metadata__` is not an object of strings");
                }
                continue;
            }
            let entry: EntryJson = serde_json::from_value(value)
                .map_err(|e| anyhow::anyhow!("{at}: tensor `{name}`: invalid header entry ({e})"))?;
            let (start, end) = entry.data_offsets;
            let what =
                format!("{at}: tensor `{name}` ({:?}, shape {:?}, bytes {start}..{end})", entry.dtype, entry.shape);
            let Some(bytes) = byte_len(entry.dtype, &entry.shape) else {
                bail!("{what}: the shape's size is not a whole number of bytes that fits in memory");
            };
            if start > end {
                bail!("{what}: the byte range ends before it starts");
            }
            if end - start != bytes {
                bail!("{what}: the shape needs {bytes} bytes but the byte range holds {}", end - start);
            }
            if end > data_len {
                bail!("{what}: the byte range ends past the data section of {data_len} bytes (truncated file?)");
            }
            tensors.insert(name, TensorEntry { dtype: entry.dtype, shape: entry.shape, start, end });
        }
        check_packed(&at.to_string(), &tensors, data_len)?;
        Ok(Self { data_start, tensors })
    }
}

/// The byte ranges must tile the data section, in some order, without gaps or overlaps.
fn check_packed(at: &str, tensors: &HashMap<String, TensorEntry>, data_len: usize) -> Result<()> {
    let mut ranges: Vec<(&String, &TensorEntry)> = tensors.iter().collect();
    ranges.sort_by_key(|(name, t)| (t.start, t.end, *name));
    let mut covered = 0;
    for (name, t) in ranges {
        if t.start != covered {
            bail!(
                "{at}: tensor `{name}` starts at byte {} of the data section, but the tensors before it end at {covered} \
                 ({})",
                t.start,
                if t.start < covered { "overlap" } else { "gap" }
            );
        }
        covered = t.end;
    }
    if covered != data_len {
        bail!("{at}: the tensors end at byte {covered} of the data section, which has {data_len} bytes");
    }
    Ok(())
}
