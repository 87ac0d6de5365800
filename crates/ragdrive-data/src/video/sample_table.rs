//! A track's sample table (`stbl`, ISO/IEC 14496-12 8.6-8.7): where each sample's bytes
//! are (`stsz`, `stsc`, `stco`/`co64`), its decode time (`stts`), its composition offset
//! (`ctts`, whose presence with a non-monotonic presentation order means B-frames) and
//! the sync samples (`stss`; all samples are sync samples without it).

use super::bmff::{be_u32, be_u64, find_box};
use anyhow::{bail, Context, Result};

/// The most samples a track may have: 16.7 million (155 hours at 30 frames per second).
pub const MAX_SAMPLES: u64 = 1 << 24;

#[derive(Debug, Clone, PartialEq)]
pub struct SampleTable {
    /// Byte offset of each sample in the file, in decode order.
    pub offsets: Vec<u64>,
    /// Byte size of each sample.
    pub sizes: Vec<u32>,
    /// Sum of all `stts` deltas: the track's duration in `mdhd` ticks.
    pub total_ticks: u64,
    /// Whether presentation order differs from decode order (`ctts` reorders samples).
    pub reordered: bool,
    /// Sync samples (0-based), ascending; `None` when every sample is one.
    pub sync: Option<Vec<u32>>,
}

impl SampleTable {
    /// Reads the sample table of `stbl`; every sample must lie within `file_len` bytes.
    pub fn parse(stbl: &[u8], file_len: usize) -> Result<Self> {
        let sizes = sample_sizes(find_box(stbl, b"stsz").context("no `stsz` box")?)?;
        let count = sizes.len();
        let chunk_offsets = match (find_box(stbl, b"stco"), find_box(stbl, b"co64")) {
            (Some(stco), _) => table(stco, "stco", 4, |e| Ok(be_u32(e, 0)? as u64))?,
            (None, Some(co64)) => table(co64, "co64", 8, |e| be_u64(e, 0))?,
            (None, None) => bail!("no `stco` or `co64` box"),
        };
        let stsc = table(find_box(stbl, b"stsc").context("no `stsc` box")?, "stsc", 12, |e| {
            Ok((be_u32(e, 0)?, be_u32(e, 4)?))
        })?;
        let offsets = sample_offsets(&sizes, &chunk_offsets, &stsc)?;
        for (i, (&offset, &size)) in offsets.iter().zip(&sizes).enumerate() {
            if offset.checked_add(size as u64).is_none_or(|end| end > file_len as u64) {
                bail!("sample {i} ({size} bytes at byte {offset}) lies beyond the end of the file ({file_len} bytes): truncated?");
            }
        }
        let stts = table(find_box(stbl, b"stts").context("no `stts` box")?, "stts", 8, |e| {
            Ok((be_u32(e, 0)? as u64, be_u32(e, 4)? as u64))
        })?;
        let decode_times = expand(&stts, count, "stts")?;
        let total_ticks = stts.iter().map(|(n, delta)| n * delta).sum();
        let reordered = match find_box(stbl, b"ctts") {
            None => false,
            Some(ctts) => {
                // Version 1 offsets are signed; version 0 ones are unsigned but written
                // signed by some muxers: reading both as i32 orders them the same way.
                let entries = table(ctts, "ctts", 8, |e| Ok((be_u32(e, 0)? as u64, be_u32(e, 4)? as i32 as i64)))?;
                let offsets = expand_signed(&entries, count)?;
                let pts: Vec<i128> = decode_times.iter().zip(&offsets).map(|(&d, &o)| d as i128 + o as i128).collect();
                pts.windows(2).any(|w| w[1] <= w[0])
            }
        };
        let sync = match find_box(stbl, b"stss") {
            None => None,
            Some(stss) => {
                Some(table(stss, "stss", 4, |e| be_u32(e, 0))?.into_iter().filter_map(|n| n.checked_sub(1)).collect())
            }
        };
        Ok(SampleTable { offsets, sizes, total_ticks, reordered, sync })
    }

    pub fn len(&self) -> usize {
        self.sizes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.sizes.is_empty()
    }

    /// The last sync sample at or before `index` (0 without sync samples before it).
    pub fn sync_at_or_before(&self, index: usize) -> usize {
        match &self.sync {
            None => index,
            Some(sync) => sync.iter().map(|&s| s as usize).take_while(|&s| s <= index).last().unwrap_or(0),
        }
    }
}

fn sample_sizes(stsz: &[u8]) -> Result<Vec<u32>> {
    // stsz: version/flags (4), sample size (4; 0: sizes follow), sample count (4).
    let fixed = be_u32(stsz, 4)?;
    let count = be_u32(stsz, 8)? as u64;
    if count > MAX_SAMPLES {
        bail!("`stsz` declares {count} samples; at most {MAX_SAMPLES} are accepted");
    }
    if fixed != 0 {
        return Ok(vec![fixed; count as usize]);
    }
    let body = stsz.get(12..).unwrap_or_default();
    if (body.len() as u64) < count * 4 {
        bail!("`stsz` box is truncated: {count} sample sizes declared, {} bytes hold them", body.len());
    }
    (0..count as usize).map(|i| be_u32(body, i * 4)).collect()
}

/// A full box's table: version/flags (4), entry count (4), then entries of `size` bytes.
fn table<T>(body: &[u8], name: &str, size: usize, read: impl Fn(&[u8]) -> Result<T>) -> Result<Vec<T>> {
    let count = be_u32(body, 4).with_context(|| format!("`{name}` box is truncated"))? as usize;
    let entries = body.get(8..).unwrap_or_default();
    if entries.len() / size < count {
        bail!("`{name}` box is truncated: {count} entries declared, room for {}", entries.len() / size);
    }
    entries.chunks_exact(size).take(count).map(read).collect()
}

/// Chunk runs (`stsc`: first chunk, 1-based, and samples per chunk) laid over the chunk
/// offsets give each sample's offset.
fn sample_offsets(sizes: &[u32], chunk_offsets: &[u64], stsc: &[(u32, u32)]) -> Result<Vec<u64>> {
    let mut offsets = Vec::with_capacity(sizes.len());
    for (run, &(first, per_chunk)) in stsc.iter().enumerate() {
        let first = (first as usize).checked_sub(1).context("`stsc` chunk numbers start at 1")?;
        let end = stsc.get(run + 1).map_or(chunk_offsets.len(), |next| (next.0 as usize).saturating_sub(1));
        if end <= first || end > chunk_offsets.len() {
            bail!("`stsc` run {run} names chunks {}..{end} of {}", first + 1, chunk_offsets.len());
        }
        for &chunk_offset in &chunk_offsets[first..end] {
            let mut at = chunk_offset;
            for _ in 0..per_chunk {
                let Some(&size) = sizes.get(offsets.len()) else {
                    bail!("`stsc` places more samples than `stsz` declares ({})", sizes.len());
                };
                offsets.push(at);
                at = at.saturating_add(size as u64);
            }
        }
    }
    if offsets.len() != sizes.len() {
        bail!("`stsc` places {} samples, `stsz` declares {}", offsets.len(), sizes.len());
    }
    Ok(offsets)
}

/// Decode times (cumulative deltas) of `count` samples from run-length `stts` entries.
fn expand(runs: &[(u64, u64)], count: usize, name: &str) -> Result<Vec<u64>> {
    let mut times = Vec::with_capacity(count);
    let mut t = 0u64;
    for &(n, delta) in runs {
        for _ in 0..n.min((count - times.len()) as u64) {
            times.push(t);
            t = t.saturating_add(delta);
        }
    }
    if times.len() != count {
        bail!("`{name}` covers {} samples, `stsz` declares {count}", times.len());
    }
    Ok(times)
}

fn expand_signed(runs: &[(u64, i64)], count: usize) -> Result<Vec<i64>> {
    let mut out = Vec::with_capacity(count);
    for &(n, offset) in runs {
        out.extend(std::iter::repeat_n(offset, n.min((count - out.len()) as u64) as usize));
    }
    if out.len() != count {
        bail!("`ctts` covers {} samples, `stsz` declares {count}", out.len());
    }
    Ok(out)
}
