//! Video files (MP4/MOV): probing the video track; decoding is not available.
//!
//! No pure-Rust H.264 decoder usable here exists (checked on crates.io: `openh264`
//! builds Cisco's C/assembly sources or downloads its binary at run time,
//! `h264-reader` only parses syntax, `oxideav-h264` decodes nothing yet, `less-avc`
//! only encodes), so a video clip is probed (container, codec, size, frame count,
//! duration) and then refused with an error that says how to extract frames instead.
//! The probe walks the ISO-BMFF boxes `moov/trak/mdia/{mdhd,hdlr,minf/stbl/{stsd,stsz}}`.

use crate::frames::RgbFrame;
use anyhow::{bail, Context, Result};
use std::path::Path;

/// What the probe found about the first video track.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoTrackInfo {
    /// Sample entry four-character code, e.g. `avc1`, `hvc1`, `mp4v`, `av01`.
    pub codec: String,
    pub width: u16,
    pub height: u16,
    pub frame_count: u32,
    pub duration_s: f64,
}

impl VideoTrackInfo {
    /// Human name of the codec, e.g. "H.264 (avc1)".
    pub fn codec_name(&self) -> String {
        let name = match self.codec.as_str() {
            "avc1" | "avc3" => "H.264",
            "hvc1" | "hev1" => "H.265",
            "vp08" => "VP8",
            "vp09" => "VP9",
            "av01" => "AV1",
            "mp4v" => "MPEG-4 Part 2",
            "mjpa" | "mjpb" | "jpeg" => "Motion JPEG",
            _ => "unknown codec",
        };
        format!("{name} ({})", self.codec)
    }
}

/// Reads the first video track's description from an MP4/MOV file.
pub fn probe_video(path: &Path) -> Result<VideoTrackInfo> {
    let data = std::fs::read(path).with_context(|| format!("cannot read video {}", path.display()))?;
    let moov = find_box(&data, b"moov")
        .with_context(|| format!("video {} is not an MP4/MOV file (no `moov` box)", path.display()))?;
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
        return parse_video_track(mdia).with_context(|| format!("video {}: malformed video track", path.display()));
    }
    bail!("video {} has no video track", path.display())
}

/// Decodes `count` frames of `[start, end]` seconds; always an error for now (see the
/// module documentation), naming the codec and the way around it.
pub fn decode_frames(path: &Path, start: Option<f64>, end: Option<f64>, count: usize) -> Result<Vec<RgbFrame>> {
    let info = probe_video(path)?;
    let range = match (start, end) {
        (None, None) => String::new(),
        (s, e) => format!(
            "{}{} ",
            s.map(|s| format!("-ss {s} ")).unwrap_or_default(),
            e.map(|e| format!("-to {e}")).unwrap_or_default()
        ),
    };
    let extract = format!(
        "extract frames with `ffmpeg {range}-i {} frames/%05d.png` and pass --frames frames/ (or list them under \"frames\" in the manifest)",
        path.display()
    );
    match info.codec.as_str() {
        "avc1" | "avc3" => bail!(
            "H.264 decoding unavailable: no pure-Rust H.264 decoder is built in ({} is {}x{}, {} frames, {:.2} s; {count} frames wanted); {extract}",
            path.display(),
            info.width,
            info.height,
            info.frame_count,
            info.duration_s
        ),
        _ => bail!("unsupported video codec {} in {}; {extract}", info.codec_name(), path.display()),
    }
}

fn parse_video_track(mdia: &[u8]) -> Result<VideoTrackInfo> {
    let mdhd = find_box(mdia, b"mdhd").context("no `mdhd` box")?;
    let (timescale, duration) = match mdhd.first() {
        Some(1) => (be_u32(mdhd, 20)? as u64, be_u64(mdhd, 24)?),
        Some(0) => (be_u32(mdhd, 12)? as u64, be_u32(mdhd, 16)? as u64),
        _ => bail!("`mdhd` box has an unknown version"),
    };
    let stbl = find_box(mdia, b"minf").and_then(|minf| find_box(minf, b"stbl")).context("no `minf/stbl` box")?;
    let stsd = find_box(stbl, b"stsd").context("no `stsd` box")?;
    // stsd: version/flags (4), entry count (4), then sample entries (boxes).
    let entries = stsd.get(8..).context("`stsd` box is truncated")?;
    let (codec, entry) = boxes(entries).next().context("`stsd` box has no sample entry")?;
    // Visual sample entry: reserved (6), data reference index (2), pre-defined and
    // reserved (16), width (2), height (2), ...
    let width = be_u16(entry, 24)?;
    let height = be_u16(entry, 26)?;
    let stsz = find_box(stbl, b"stsz").context("no `stsz` box")?;
    let frame_count = be_u32(stsz, 8)?;
    Ok(VideoTrackInfo {
        codec: String::from_utf8_lossy(&codec).into_owned(),
        width,
        height,
        frame_count,
        duration_s: if timescale == 0 { 0.0 } else { duration as f64 / timescale as f64 },
    })
}

/// Iterates the boxes in `data` as (type, body). Stops at the first malformed header.
fn boxes(data: &[u8]) -> impl Iterator<Item = ([u8; 4], &[u8])> {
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

fn find_box<'a>(data: &'a [u8], kind: &[u8; 4]) -> Option<&'a [u8]> {
    boxes(data).find(|(k, _)| k == kind).map(|(_, body)| body)
}

fn be_u16(data: &[u8], at: usize) -> Result<u16> {
    let bytes = data.get(at..at + 2).context("box is truncated")?;
    Ok(u16::from_be_bytes([bytes[0], bytes[1]]))
}

fn be_u32(data: &[u8], at: usize) -> Result<u32> {
    let bytes = data.get(at..at + 4).context("box is truncated")?;
    Ok(u32::from_be_bytes(bytes.try_into()?))
}

fn be_u64(data: &[u8], at: usize) -> Result<u64> {
    let bytes = data.get(at..at + 8).context("box is truncated")?;
    Ok(u64::from_be_bytes(bytes.try_into()?))
}

#[cfg(test)]
mod tests {
    use super::*;

    const FIXTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/data/video");

    #[test]
    fn probes_an_h264_mp4_and_refuses_to_decode_with_a_way_out() {
        let path = Path::new(FIXTURES).join("tiny_h264.mp4");
        let info = probe_video(&path).unwrap();
        assert_eq!(info.codec, "avc1");
        assert_eq!((info.width, info.height), (64, 48));
        assert_eq!(info.frame_count, 10);
        assert!((info.duration_s - 1.0).abs() < 0.05, "{info:?}");
        let err = format!("{:#}", decode_frames(&path, Some(0.2), Some(0.8), 8).unwrap_err());
        assert!(err.starts_with("H.264 decoding unavailable"), "{err}");
        assert!(err.contains("ffmpeg -ss 0.2 -to 0.8 -i") && err.contains("--frames"), "{err}");
    }

    #[test]
    fn other_codecs_are_named() {
        let path = Path::new(FIXTURES).join("tiny_mpeg4.mp4");
        let err = format!("{:#}", decode_frames(&path, None, None, 8).unwrap_err());
        assert!(err.contains("unsupported video codec MPEG-4 Part 2 (mp4v)"), "{err}");
    }

    #[test]
    fn non_mp4_files_are_rejected_clearly() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("fake.mp4");
        std::fs::write(&path, b"\x00\x00\x00\x08freeabcd").unwrap();
        let err = format!("{:#}", probe_video(&path).unwrap_err());
        assert!(err.contains("not an MP4/MOV file"), "{err}");
    }
}
