//! H.264 clips decoded in-process (and by the ffmpeg fallback) against the frames ffmpeg
//! itself decoded and converted, made by `tools/fixtures_video/generate.sh`
//! (docs/video.md).

use ragdrive_data::frames::decode_frame;
use ragdrive_data::video::bmff::first_video_track;
use ragdrive_data::video::ffmpeg::find_ffmpeg;
use ragdrive_data::video::{decode_frames_with, pick_frames, VideoFrames};
use std::path::{Path, PathBuf};

const FIXTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/data/video/h264");

fn clip(name: &str) -> PathBuf {
    Path::new(FIXTURES).join(name)
}

/// The picks for the whole clip and the segment, and the segment's times.
fn expected_indices(name: &str) -> (Vec<usize>, Vec<usize>, f64, f64) {
    let text = std::fs::read_to_string(clip(&format!("{name}.expected/indices.json"))).unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    let list = |v: &serde_json::Value| v.as_array().unwrap().iter().map(|i| i.as_u64().unwrap() as usize).collect();
    let segment = &json["segment"];
    (
        list(&json["whole"]),
        list(&segment["indices"]),
        segment["start"].as_f64().unwrap(),
        segment["end"].as_f64().unwrap(),
    )
}

fn no_ffmpeg() -> Result<PathBuf, String> {
    Err("RAGDRIVE_FFMPEG=/nonexistent is not a file".to_string())
}

/// Max and mean absolute difference of `got` against ffmpeg's PNGs of `indices`.
fn compare(name: &str, got: &VideoFrames, indices: &[usize]) -> (u8, f64) {
    assert_eq!(got.frames.len(), indices.len());
    let (mut max, mut sum, mut count) = (0u8, 0u64, 0usize);
    for (frame, &i) in got.frames.iter().zip(indices) {
        let want = decode_frame(&clip(&format!("{name}.expected/{i:05}.png"))).unwrap();
        assert_eq!((frame.width, frame.height), (want.width, want.height), "{name} frame {i}");
        for (a, b) in frame.rgb.iter().zip(&want.rgb) {
            let d = a.abs_diff(*b);
            max = max.max(d);
            sum += d as u64;
        }
        count += want.rgb.len();
    }
    (max, sum as f64 / count as f64)
}

#[test]
fn decodable_clips_match_ffmpeg_frames_over_the_whole_clip_and_a_segment() {
    for name in ["baseline.mov", "high.mp4", "high_bt709_full.mp4"] {
        let (whole, segment, start, end) = expected_indices(name);
        let got = decode_frames_with(&clip(name), None, None, 8, no_ffmpeg()).unwrap();
        assert_eq!(got.note, None, "{name} decodes in-process");
        let (max, mean) = compare(name, &got, &whole);
        eprintln!("{name} whole: max abs diff {max}, mean {mean:.4}");
        assert_eq!(max, 0, "{name}: bit-exact with ffmpeg (mean {mean})");
        let got = decode_frames_with(&clip(name), Some(start), Some(end), 8, no_ffmpeg()).unwrap();
        let (max, mean) = compare(name, &got, &segment);
        eprintln!("{name} segment [{start}, {end}]: max abs diff {max}, mean {mean:.4}");
        assert_eq!(max, 0, "{name} segment: bit-exact with ffmpeg (mean {mean})");
    }
}

#[test]
fn segment_sampling_picks_the_frames_of_the_time_range() {
    for name in ["baseline.mov", "high.mp4", "high_bframes.mp4"] {
        let (whole, segment, start, end) = expected_indices(name);
        let data = std::fs::read(clip(name)).unwrap();
        let track = first_video_track(&data).unwrap();
        assert_eq!(pick_frames(&track, None, None, 8).unwrap(), whole, "{name}");
        assert_eq!(pick_frames(&track, Some(start), Some(end), 8).unwrap(), segment, "{name}");
        // 30 frames at 15 fps: [1.0, 1.2] s is frames 15..18 (ceil(15 * 1.2) = 18 excluded).
        assert_eq!(pick_frames(&track, Some(1.0), Some(1.2), 4).unwrap(), [15, 15, 16, 17], "{name}");
        assert_eq!(pick_frames(&track, Some(1.5), None, 2).unwrap(), [23, 29], "{name}");
        for (s, e, problem) in [(1.9, 1.9, "holds no frame"), (2.5, 3.0, "holds no frame"), (1.0, 0.5, "start <= end")]
        {
            let err = pick_frames(&track, Some(s), Some(e), 8).unwrap_err().to_string();
            assert!(err.contains(problem), "{name} [{s}, {e}]: {err}");
        }
    }
}

#[test]
fn decoding_a_segment_starts_at_the_sync_sample_before_it() {
    let data = std::fs::read(clip("high_bt709_full.mp4")).unwrap();
    let samples = first_video_track(&data).unwrap().samples;
    assert_eq!(samples.sync, Some(vec![0, 6, 12, 18, 24]));
    // The segment's first pick, 8, is decoded from sample 6 on (and matches ffmpeg above).
    assert_eq!(samples.sync_at_or_before(8), 6);
    assert_eq!(samples.sync_at_or_before(5), 0);
    let data = std::fs::read(clip("high.mp4")).unwrap();
    assert_eq!(first_video_track(&data).unwrap().samples.sync_at_or_before(25), 0);
}

#[test]
fn b_frames_without_ffmpeg_are_refused_naming_profile_and_workaround() {
    let err = format!("{:#}", decode_frames_with(&clip("high_bframes.mp4"), None, None, 8, no_ffmpeg()).unwrap_err());
    assert!(err.contains("high_bframes.mp4 is H.264 High: B-frames"), "{err}");
    assert!(err.contains("RAGDRIVE_FFMPEG=/nonexistent is not a file"), "{err}");
    assert!(err.contains("install ffmpeg") && err.contains("ffmpeg -i") && err.contains("--frames frames/"), "{err}");
}

#[test]
fn b_frames_fall_back_to_ffmpeg_and_match_its_frames() {
    let Ok(ffmpeg) = find_ffmpeg() else {
        eprintln!("skipped: no ffmpeg on PATH (or RAGDRIVE_FFMPEG), so the fallback cannot run here");
        return;
    };
    let name = "high_bframes.mp4";
    let (whole, segment, start, end) = expected_indices(name);
    let got = decode_frames_with(&clip(name), None, None, 8, Ok(ffmpeg.clone())).unwrap();
    let note = got.note.clone().unwrap();
    assert!(note.contains("H.264 High, B-frames") && note.contains("decoded with"), "{note}");
    assert_eq!(compare(name, &got, &whole).0, 0);
    let got = decode_frames_with(&clip(name), Some(start), Some(end), 8, Ok(ffmpeg)).unwrap();
    assert_eq!(compare(name, &got, &segment).0, 0);
    // The decodable clips give the same frames either way.
    let mpeg4 = Path::new(FIXTURES).join("../tiny_mpeg4.mp4");
    let got = decode_frames_with(&mpeg4, None, None, 3, find_ffmpeg()).unwrap();
    assert_eq!(got.frames.len(), 3);
    assert!(got.note.unwrap().contains("MPEG-4 Part 2 (mp4v)"));
}

#[cfg(unix)]
#[test]
fn a_stalled_or_failing_ffmpeg_is_killed_and_reported() {
    use ragdrive_data::video::ffmpeg::decode_wanted;
    use std::os::unix::fs::PermissionsExt;
    use std::time::{Duration, Instant};
    let dir = tempfile::tempdir().unwrap();
    let script = |name: &str, body: &str| {
        let path = dir.path().join(name);
        std::fs::write(&path, format!("#!/bin/sh\n{body}\n")).unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
        path
    };
    let wanted = [0usize, 3].into_iter().collect();
    let started = Instant::now();
    let err =
        decode_wanted(&script("stall", "sleep 30"), &clip("high.mp4"), &wanted, (96, 64), Duration::from_millis(300))
            .unwrap_err()
            .to_string();
    assert!(err.contains("wrote nothing for 0.3 s; killed it"), "{err}");
    assert!(started.elapsed() < Duration::from_secs(10));
    let err = decode_wanted(
        &script("fail", "echo 'Invalid data found' >&2; exit 1"),
        &clip("high.mp4"),
        &wanted,
        (96, 64),
        Duration::from_secs(5),
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("failed") && err.contains("Invalid data found"), "{err}");
    let err = decode_wanted(
        &script("short", "head -c 100 /dev/zero"),
        &clip("high.mp4"),
        &wanted,
        (96, 64),
        Duration::from_secs(5),
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("partial frame (100 of 18432 bytes"), "{err}");
}
