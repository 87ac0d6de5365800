//! ISO base media file format (MP4/MOV) boxes: the walker and the first video track's
//! description (docs/video.md#demuxing). `moov` may come before or after `mdat`.

use super::sample_table::SampleTable;
use anyhow::{bail, Context, Result};

/// The first video track of a file: its sample entry, clock and samples.
#[derive(Debug, Clone)]
pub struct VideoTrack<'a> {
    /// Sample entry four-character code, e.g. `avc1`, `hvc1`, `mp4v`, `av01`.
    pub codec: String,
    pub width: u16,
    pub height: u16,
    /// `mdhd` ticks per second.
    pub timescale: u32,
    /// `mdhd` duration in ticks.
    pub duration: u64,
    /// The sample entry's child boxes (e.g. `avcC`), after the visual sample entry fields.
    pub entry_boxes: &'a [u8],
    /// Where each sample is, when it is shown, which are sync samples.
    pub samples: SampleTable,
}

/// The first track whose handler is `vide`.
pub fn first_video_track(data: &[u8]) -> Result<VideoTrack<'_>> {
    let moov = find_box(data, b"moov").context("not an MP4/MOV file (no `moov` box)")?;
    for trak in boxes(moov).filter(|(kind, _)| kind == b"trak").map(|(_, body)| body) {
        let Some(mdia) = find_box(trak, b"mdia") else {
            continue;
        };
        let Some(hdlr) = find_box(mdia, b"hdlr") else {
            continue;
        };
        if hdlr.get(8..12) != Some(b"vide") {
            continue;
        }
        return parse_video_track(mdia, data.len()).context("malformed video track");
    }
    bail!("no video track")
}

fn parse_video_track(mdia: &[u8], file_len: usize) -> Result<VideoTrack<'_>> {
    let mdhd = find_box(mdia, b"mdhd").context("no `mdhd` box")?;
    let (timescale, duration) = match mdhd.first() {
        Some(1) => (be_u32(mdhd, 20)?, be_u64(mdhd, 24)?),
        Some(0) => (be_u32(mdhd, 12)?, be_u32(mdhd, 16)? as u64),
        _ => bail!("`mdhd` box has an unknown version"),
    };
    let stbl = find_box(mdia, b"minf").and_then(|minf| find_box(minf, b"stbl")).context("no `minf/stbl` box")?;
    let stsd = find_box(stbl, b"stsd").context("no `stsd` box")?;
    // stsd: version/flags (4), entry count (4), then sample entries (boxes).
    let entries = stsd.get(8..).context("`stsd` box is truncated")?;
    let (codec, entry) = boxes(entries).next().context("`stsd` box has no sample entry")?;
    // Visual sample entry (ISO/IEC 14496-12 12.1.3): reserved (6), data reference index
    // (2), pre-defined and reserved (16), width (2), height (2), resolution (8), reserved
    // (4), frame count (2), compressor name (32), depth (2), pre-defined (2): 78 bytes,
    // then child boxes.
    let width = be_u16(entry, 24)?;
    let height = be_u16(entry, 26)?;
    let entry_boxes = entry.get(78..).unwrap_or_default();
    let samples = SampleTable::parse(stbl, file_len)?;
    Ok(VideoTrack {
        codec: String::from_utf8_lossy(&codec).into_owned(),
        width,
        height,
        timescale,
        duration,
        entry_boxes,
        samples,
    })
}

/// Iterates the boxes in `data` as (type, body). Stops at the first malformed header.
pub fn boxes(data: &[u8]) -> impl Iterator<Item = ([u8; 4], &[u8])> {
    let mut pos = 0usize;
    std::iter::from_fn(move || {
        let size32 = be_u32(data, pos).ok()? as usize;
        let kind: [u8; 4] = data.get(pos + 4..pos + 8)?.try_into().ok()?;
        let (header, size) = match size32 {
            1 => (16, usize::try_from(be_u64(data, pos + 8).ok()?).ok()?),
            0 => (8, data.len() - pos),
            n => (8, n),
        };
        let end = pos.checked_add(size).filter(|&end| size >= header && end <= data.len())?;
        let body = &data[pos + header..end];
        pos = end;
        Some((kind, body))
    })
}

pub fn find_box<'a>(data: &'a [u8], kind: &[u8; 4]) -> Option<&'a [u8]> {
    boxes(data).find(|(k, _)| k == kind).map(|(_, body)| body)
}

pub fn be_u16(data: &[u8], at: usize) -> Result<u16> {
    let bytes = data.get(at..at.saturating_add(2)).context("box is truncated")?;
    Ok(u16::from_be_bytes([bytes[0], bytes[1]]))
}

pub fn be_u32(data: &[u8], at: usize) -> Result<u32> {
    let bytes = data.get(at..at.saturating_add(4)).context("box is truncated")?;
    Ok(u32::from_be_bytes(bytes.try_into()?))
}

pub fn be_u64(data: &[u8], at: usize) -> Result<u64> {
    let bytes = data.get(at..at.saturating_add(8)).context("box is truncated")?;
    Ok(u64::from_be_bytes(bytes.try_into()?))
}
