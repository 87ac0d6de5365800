//! Video files (MP4/MOV): the first video track demuxed in Rust, H.264 decoded in-process
//! with OpenH264, other streams through an `ffmpeg` executable when there is one
//! (docs/video.md).
//!
//! - [`bmff`]: the box walker and the first video track; [`sample_table`]: where its
//!   samples are and when they are shown.
//! - [`h264`]: `avcC`, the SPS fields that matter, AVCC -> Annex B.
//! - [`decoder`]: OpenH264; [`convert`]: YUV -> RGB as ffmpeg converts;
//!   [`ffmpeg`]: the fallback.
//!
//! [`decode_frames`] picks frames as LanguageBind's video processor does
//! ([`pick_frames`]) and decodes only up to the last one picked.

pub mod bmff;
pub mod convert;
pub mod decoder;
pub mod ffmpeg;
pub mod h264;
pub mod sample_table;

use crate::frames::decode::{MAX_FRAME_PIXELS, MAX_FRAME_SIDE};
use crate::frames::RgbFrame;
use anyhow::{bail, Context, Result};
use bmff::{find_box, first_video_track, VideoTrack};
use h264::{AvcConfig, Sps};
use ragdrive_core::sampling::linspace_indices;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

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
        codec_name(&self.codec)
    }
}

fn codec_name(fourcc: &str) -> String {
    let name = match fourcc {
        "avc1" | "avc3" => "H.264",
        "hvc1" | "hev1" => "H.265",
        "vp08" => "VP8",
        "vp09" => "VP9",
        "av01" => "AV1",
        "mp4v" => "MPEG-4 Part 2",
        "mjpa" | "mjpb" | "jpeg" => "Motion JPEG",
        _ => "unknown codec",
    };
    format!("{name} ({fourcc})")
}

/// Decoded frames of a video, and a line saying how when it was not in-process.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoFrames {
    pub frames: Vec<RgbFrame>,
    /// Set when ffmpeg decoded them (for the caller's progress notes).
    pub note: Option<String>,
}

/// Reads the first video track's description from an MP4/MOV file.
pub fn probe_video(path: &Path) -> Result<VideoTrackInfo> {
    let data = read(path)?;
    let track = open_track(path, &data)?;
    Ok(VideoTrackInfo {
        codec: track.codec.clone(),
        width: track.width,
        height: track.height,
        frame_count: track.samples.len() as u32,
        duration_s: duration_s(&track),
    })
}

/// Decodes `count` frames of the video, picked as [`pick_frames`] does from the whole
/// file or from `[start, end]` seconds. ffmpeg is found by [`ffmpeg::find_ffmpeg`].
pub fn decode_frames(path: &Path, start: Option<f64>, end: Option<f64>, count: usize) -> Result<VideoFrames> {
    decode_frames_with(path, start, end, count, ffmpeg::find_ffmpeg())
}

/// [`decode_frames`] with the fallback decoder given: an ffmpeg executable, or why
/// there is none.
pub fn decode_frames_with(
    path: &Path,
    start: Option<f64>,
    end: Option<f64>,
    count: usize,
    ffmpeg: Result<PathBuf, String>,
) -> Result<VideoFrames> {
    let data = read(path)?;
    let track = open_track(path, &data)?;
    let picked = pick_frames(&track, start, end, count).with_context(|| format!("video {}", path.display()))?;
    let wanted: BTreeSet<usize> = picked.iter().copied().collect();
    let (stream, why) = match in_process(&data, &track, &wanted) {
        InProcess::Decoded(frames) => {
            return Ok(VideoFrames { frames: picked.iter().map(|i| frames[i].clone()).collect(), note: None })
        }
        InProcess::Unsupported { stream, why } => (stream, why),
    };
    let extract = format!(
        "install ffmpeg (or name it in {}), or extract frames with `ffmpeg {}-i {} frames/%05d.png` and pass --frames frames/ \
         (or list them under \"frames\" in the manifest)",
        ffmpeg::FFMPEG_ENV,
        match (start, end) {
            (None, None) => String::new(),
            (s, e) => format!(
                "{}{}",
                s.map(|s| format!("-ss {s} ")).unwrap_or_default(),
                e.map(|e| format!("-to {e} ")).unwrap_or_default()
            ),
        },
        path.display()
    );
    let exe = match ffmpeg {
        Ok(exe) => exe,
        Err(none) => bail!("video {} is {stream}: {why}; {none}: {extract}", path.display()),
    };
    let size = (track.width as usize, track.height as usize);
    let frames = ffmpeg::decode_wanted(&exe, path, &wanted, size, ffmpeg::STALL_TIMEOUT).with_context(|| {
        format!("video {} is {stream} ({why}), and ffmpeg could not decode it either", path.display())
    })?;
    Ok(VideoFrames {
        frames: picked.iter().map(|i| frames[i].clone()).collect(),
        note: Some(format!("video {}: {stream}, {why}: decoded with {}", path.display(), exe.display())),
    })
}

enum InProcess {
    Decoded(std::collections::BTreeMap<usize, RgbFrame>),
    /// The stream's description (codec, profile) and why it was not decoded here.
    Unsupported {
        stream: String,
        why: String,
    },
}

fn in_process(data: &[u8], track: &VideoTrack, wanted: &BTreeSet<usize>) -> InProcess {
    let codec = codec_name(&track.codec);
    if !matches!(track.codec.as_str(), "avc1" | "avc3") {
        return InProcess::Unsupported { stream: codec, why: "only H.264 is decoded in-process".into() };
    }
    let header = find_box(track.entry_boxes, b"avcC")
        .context("no `avcC` box in its sample entry")
        .and_then(AvcConfig::parse)
        .and_then(|config| Ok((Sps::parse(&config.sps[0])?, config)));
    let (sps, config) = match header {
        Ok(parsed) => parsed,
        Err(e) => return InProcess::Unsupported { stream: codec, why: format!("{e:#}") },
    };
    let stream = format!("H.264 {}", sps.profile_name());
    if let Some(why) = decoder::unsupported(&sps, track.samples.reordered) {
        return InProcess::Unsupported {
            stream,
            why: format!("{why}, which the in-process decoder (OpenH264) does not decode"),
        };
    }
    match decoder::decode_wanted(data, track, &config, &sps, wanted) {
        Ok(frames) => InProcess::Decoded(frames),
        Err(why) => InProcess::Unsupported { stream, why },
    }
}

/// The frames a clip takes, as LanguageBind's video processor picks them (docs/video.md#sampling):
/// over the whole file, `linspace(0, n - 1, count)` truncated (its decord backend); over
/// `[start, end]` seconds, the frames `ceil(fps * start) .. min(ceil(fps * end), n)`
/// (pytorchvideo's decord `get_clip`, fps = n / duration) and `linspace` over those.
pub fn pick_frames(track: &VideoTrack, start: Option<f64>, end: Option<f64>, count: usize) -> Result<Vec<usize>> {
    let n = track.samples.len();
    if count == 0 {
        bail!("no frames asked for");
    }
    if start.is_none() && end.is_none() {
        return Ok(linspace_indices(n, count));
    }
    let duration = duration_s(track);
    if duration <= 0.0 {
        bail!("the video track has no duration (`stts` deltas sum to 0), so a time range cannot be cut from it");
    }
    let (s, e) = (start.unwrap_or(0.0), end.unwrap_or(duration));
    if !(s.is_finite() && e.is_finite() && s >= 0.0 && s <= e) {
        bail!("time range [{s}, {e}] s is not a range of non-negative seconds with start <= end");
    }
    let fps = n as f64 / duration;
    let first = (fps * s).ceil() as usize;
    let stop = ((fps * e).ceil() as usize).min(n);
    if first >= stop {
        bail!("time range [{s}, {e}] s holds no frame: the video has {n} frames over {duration:.3} s ({fps:.3} per second)");
    }
    Ok(linspace_indices(stop - first, count).into_iter().map(|i| first + i).collect())
}

fn duration_s(track: &VideoTrack) -> f64 {
    if track.timescale == 0 {
        0.0
    } else {
        track.samples.total_ticks as f64 / track.timescale as f64
    }
}

fn read(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).with_context(|| format!("cannot read video {}", path.display()))
}

/// The first video track, checked: frames present, size within the frame limits.
fn open_track<'a>(path: &Path, data: &'a [u8]) -> Result<VideoTrack<'a>> {
    if data.is_empty() {
        bail!("video {} is empty (0 bytes)", path.display());
    }
    let track = first_video_track(data).with_context(|| format!("video {}", path.display()))?;
    let (w, h) = (track.width as u32, track.height as u32);
    if w == 0 || h == 0 {
        bail!("video {}: its video track is {w}x{h}", path.display());
    }
    if w > MAX_FRAME_SIDE || h > MAX_FRAME_SIDE || w as u64 * h as u64 > MAX_FRAME_PIXELS {
        bail!(
            "video {} is {w}x{h}; frames may be at most {MAX_FRAME_SIDE} px per side and {MAX_FRAME_PIXELS} pixels: \
             scale it down (e.g. `ffmpeg -i IN -vf scale=1280:-2 OUT`)",
            path.display()
        );
    }
    if track.samples.is_empty() {
        bail!("video {}: its video track has no frames", path.display());
    }
    Ok(track)
}

#[cfg(test)]
mod tests {
    use super::*;

    const FIXTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/data/video");

    #[test]
    fn probes_an_h264_mp4() {
        let path = Path::new(FIXTURES).join("tiny_h264.mp4");
        let info = probe_video(&path).unwrap();
        assert_eq!(info.codec, "avc1");
        assert_eq!((info.width, info.height), (64, 48));
        assert_eq!(info.frame_count, 10);
        assert!((info.duration_s - 1.0).abs() < 0.05, "{info:?}");
    }

    #[test]
    fn other_codecs_without_ffmpeg_are_named_with_the_way_out() {
        let path = Path::new(FIXTURES).join("tiny_mpeg4.mp4");
        let none = Err("RAGDRIVE_FFMPEG=/nonexistent is not a file".to_string());
        let err = format!("{:#}", decode_frames_with(&path, Some(0.2), Some(0.8), 8, none).unwrap_err());
        assert!(err.contains("is MPEG-4 Part 2 (mp4v): only H.264 is decoded in-process"), "{err}");
        assert!(err.contains("RAGDRIVE_FFMPEG=/nonexistent is not a file"), "{err}");
        assert!(err.contains("ffmpeg -ss 0.2 -to 0.8 -i") && err.contains("--frames"), "{err}");
    }

    #[test]
    fn non_mp4_and_empty_files_are_rejected_clearly() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("fake.mp4");
        std::fs::write(&path, b"\x00\x00\x00\x08freeabcd").unwrap();
        let err = format!("{:#}", probe_video(&path).unwrap_err());
        assert!(err.contains("fake.mp4") && err.contains("not an MP4/MOV file"), "{err}");
        std::fs::write(&path, b"").unwrap();
        let err = format!("{:#}", decode_frames(&path, None, None, 8).unwrap_err());
        assert!(err.contains("fake.mp4 is empty"), "{err}");
    }
}
