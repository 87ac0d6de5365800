//! Turning BDD-X annotations and info tracks into manifest clips.
//!
//! One clip per usable annotated segment, id `{video_name}_{k}`, source the video file
//! cut to `[start, end]`. Signals (RAG-Driver's `uniform_sample`: every 4th value, 8 of
//! them): RAG-Driver's public code starts from per-clip series that are not public, so
//! each track series is linearly interpolated (`np.interp`) at 32 times
//! `linspace(start, end, 32)` and every 4th value is kept (times 0, 4, ..., 28 of 31
//! steps), giving 8 values. Course is the heading change between consecutive kept
//! values (first 0), wrapped to [-180, 180).
//!
//! Skipped, with a warning, and counted in [`ImportSummary`]: rows without a video,
//! incomplete segments or bad times, videos whose info file is missing/malformed/too
//! short (< 2 locations) or whose video file is not in the video directory, segments
//! starting after the track ends, repeated rows of the same video, and clips that a
//! manifest may not hold (signals beyond their physical bounds, texts with a reserved
//! prompt marker; docs/manifest.md). A segment that ends after the track ends holds the
//! last recorded values (counted as a warning too).

use super::annotations::{read_annotations, Segment, VideoAnnotation};
use super::numeric::{interp, linspace, wrap_degrees};
use super::track::{read_track, Track};
use crate::frames::listing::list_frame_dir;
use crate::manifest::{Clip, ClipProblem, ClipSource};
use anyhow::Result;
use ragdrive_core::signals::{Signals, SERIES_LEN};
use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

/// Points per segment before the stride-4 sub-sampling.
const RESAMPLED_LEN: usize = SERIES_LEN * STRIDE;
const STRIDE: usize = 4;
/// Video file extensions looked for, in order.
const VIDEO_EXTENSIONS: [&str; 3] = ["mov", "mp4", "MOV"];

/// Where the BDD-X files are.
#[derive(Debug, Clone)]
pub struct BddxPaths {
    pub csv: PathBuf,
    pub info_dir: PathBuf,
    pub media: Media,
}

/// Where each video's pictures are.
#[derive(Debug, Clone)]
pub enum Media {
    /// `{video}.mov` / `.mp4` files (clips cut by time, decoded as docs/video.md says).
    Videos(PathBuf),
    /// Frames extracted beforehand at `fps` frames per second, one directory per video
    /// (`{dir}/{video}/`, natural name order, frame i shown at i / fps seconds, as
    /// `ffmpeg -i {video}.mov -vf fps={fps} {dir}/{video}/%05d.png` writes them). A clip
    /// lists the frames of its `[start, end]`.
    Frames { dir: PathBuf, fps: f64 },
}

/// What an import produced and skipped.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ImportSummary {
    pub rows: usize,
    pub clips: usize,
    /// Count of skipped items per reason.
    pub skipped: BTreeMap<String, usize>,
    /// One line per skipped or clamped item, naming the CSV line, video and segment.
    pub warnings: Vec<String>,
}

impl ImportSummary {
    fn skip(&mut self, reason: &str, detail: String) {
        *self.skipped.entry(reason.to_string()).or_default() += 1;
        self.warnings.push(format!("{reason}: {detail}"));
    }
}

/// Reads the BDD-X annotation CSV and info files and returns the clips (video paths as
/// as found in the media directory, or frame lists) with the import summary. Only an unreadable CSV is an error.
pub fn import_bddx(paths: &BddxPaths) -> Result<(Vec<Clip>, ImportSummary)> {
    let (videos, csv_skips) = read_annotations(&paths.csv)?;
    let mut summary = ImportSummary { rows: videos.len() + csv_skips.rows_without_video, ..Default::default() };
    for _ in 0..csv_skips.rows_without_video {
        summary.skip("row without Input.Video", paths.csv.display().to_string());
    }
    for (line, k, reason) in &csv_skips.bad_segments {
        summary.skip("bad segment", format!("{}:{line} segment {k}: {reason}", paths.csv.display()));
    }
    let mut seen = HashSet::new();
    let mut clips = Vec::new();
    for video in &videos {
        if !seen.insert(video.video_name.clone()) {
            summary.skip("repeated video row", format!("line {}: {}", video.line, video.video_name));
            continue;
        }
        if video.segments.is_empty() {
            continue;
        }
        let info_path = paths.info_dir.join(format!("{}.json", video.video_name));
        let track = match read_track(&info_path) {
            Ok(t) => t,
            Err(e) => {
                let reason = if info_path.exists() { "bad info file" } else { "missing info file" };
                summary.skip(reason, format!("line {}: {e:#} ({} segments)", video.line, video.segments.len()));
                continue;
            }
        };
        let media = match &paths.media {
            Media::Videos(dir) => match find_video(dir, video) {
                Some(path) => VideoMedia::File(path),
                None => {
                    summary.skip(
                        "missing video file",
                        format!("line {}: no {}.{{mov,mp4}} in {}", video.line, video.video_name, dir.display()),
                    );
                    continue;
                }
            },
            Media::Frames { dir, fps } => match list_frame_dir(&dir.join(&video.video_name)) {
                Ok(frames) if !frames.is_empty() => VideoMedia::Frames { frames, fps: *fps },
                _ => {
                    summary.skip(
                        "missing frame directory",
                        format!("line {}: no frames in {}", video.line, dir.join(&video.video_name).display()),
                    );
                    continue;
                }
            },
        };
        for segment in &video.segments {
            let detail = || format!("line {} {} segment {}", video.line, video.video_name, segment.number);
            let track_end = track.time[track.time.len() - 1];
            if segment.start >= track_end {
                summary.skip(
                    "segment after the track ends",
                    format!("{}: starts at {} s, track ends at {track_end} s", detail(), segment.start),
                );
                continue;
            }
            if segment.end > track_end {
                summary.warnings.push(format!(
                    "segment extends past the track: {}: ends at {} s, track ends at {track_end} s; last values held",
                    detail(),
                    segment.end
                ));
            }
            match clip_for_segment(video, segment, &track, &media) {
                Some(clip) => match unusable(&clip) {
                    None => clips.push(clip),
                    Some((reason, problem)) => summary.skip(reason, format!("{}: {problem}", detail())),
                },
                None => summary.skip(
                    "segment outside the extracted frames",
                    format!("{}: {} - {} s", detail(), segment.start, segment.end),
                ),
            }
        }
    }
    summary.clips = clips.len();
    Ok((clips, summary))
}

/// Why a manifest could not hold `clip` (the reason counted in the summary and what is
/// wrong), or `None`.
fn unusable(clip: &Clip) -> Option<(&'static str, String)> {
    let problem = clip.check().err()?;
    let reason = match problem {
        ClipProblem::Signal(_) => "signals out of bounds",
        ClipProblem::Text { .. } => "text with a prompt marker",
    };
    Some((reason, problem.to_string()))
}

fn find_video(dir: &Path, video: &VideoAnnotation) -> Option<PathBuf> {
    let url_file = video.url.rsplit('/').next().map(|f| dir.join(f));
    url_file
        .into_iter()
        .chain(VIDEO_EXTENSIONS.iter().map(|ext| dir.join(format!("{}.{ext}", video.video_name))))
        .find(|p| p.is_file())
}

/// One video's pictures, found.
enum VideoMedia {
    File(PathBuf),
    Frames { frames: Vec<PathBuf>, fps: f64 },
}

/// The clip of one segment; `None` when no extracted frame falls in it.
fn clip_for_segment(video: &VideoAnnotation, segment: &Segment, track: &Track, media: &VideoMedia) -> Option<Clip> {
    let source = match media {
        VideoMedia::File(path) => {
            ClipSource::Video { path: path.clone(), start: Some(segment.start), end: Some(segment.end) }
        }
        VideoMedia::Frames { frames, fps } => {
            // Frame i is shown at i / fps: the clip takes those with start <= i / fps <= end.
            let first = (segment.start * fps).ceil().max(0.0) as usize;
            let last = ((segment.end * fps).floor() as usize).min(frames.len().saturating_sub(1));
            if first > last || first >= frames.len() {
                return None;
            }
            ClipSource::FrameFiles(frames[first..=last].to_vec())
        }
    };
    Some(Clip {
        id: format!("{}_{}", video.video_name, segment.number),
        source,
        signals: segment_signals(track, segment.start, segment.end),
        action: Some(segment.action.clone()),
        justification: Some(segment.justification.clone()),
        kind: None,
    })
}

/// The 8-value series of `[start, end]` (see the module documentation).
pub fn segment_signals(track: &Track, start: f64, end: f64) -> Signals {
    let times: Vec<f64> = linspace(start, end, RESAMPLED_LEN).into_iter().step_by(STRIDE).collect();
    let sample =
        |series: &[f64]| -> [f64; SERIES_LEN] { std::array::from_fn(|i| interp(times[i], &track.time, series)) };
    let heading = sample(&track.course);
    let course = std::array::from_fn(|i| if i == 0 { 0.0 } else { wrap_degrees(heading[i] - heading[i - 1]) });
    Signals {
        speed: sample(&track.speed),
        curvature: sample(&track.curvature),
        acceleration: sample(&track.acceleration),
        course,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_resampling_picks_every_fourth_of_32_points() {
        let time: Vec<f64> = (0..=40).map(|t| t as f64).collect();
        let track = Track {
            speed: time.iter().map(|t| 2.0 * t).collect(),
            course: time.iter().map(|t| 350.0 + 3.0 * t).collect(),
            acceleration: vec![2.0; time.len()],
            curvature: vec![0.01; time.len()],
            time,
        };
        let s = segment_signals(&track, 0.0, 31.0);
        assert_eq!(s.speed, [0.0, 8.0, 16.0, 24.0, 32.0, 40.0, 48.0, 56.0]);
        assert_eq!(s.course, [0.0, 12.0, 12.0, 12.0, 12.0, 12.0, 12.0, 12.0]);
        assert_eq!(s.acceleration, [2.0; 8]);
    }
}
