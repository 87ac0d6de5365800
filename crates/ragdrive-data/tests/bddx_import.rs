//! BDD-X import on the small BDD-X-format files of `fixtures/data/bddx/`, with expected
//! signals computed independently in NumPy by `tools/data/gen_bddx_fixture.py`.

use ragdrive_data::bddx::{import_bddx, BddxPaths, Media};
use ragdrive_data::cli::{run, DataCommand, ImportBddxArgs};
use ragdrive_data::manifest::{read_manifest, ClipSource};
use std::path::PathBuf;

const FIXTURE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/data/bddx");

fn paths() -> BddxPaths {
    let root = PathBuf::from(FIXTURE);
    BddxPaths {
        csv: root.join("annotations.csv"),
        info_dir: root.join("info"),
        media: Media::Videos(root.join("videos")),
    }
}

#[test]
fn imports_segments_with_signals_matching_the_numpy_reference() {
    let (clips, summary) = import_bddx(&paths()).unwrap();
    let ids: Vec<&str> = clips.iter().map(|c| c.id.as_str()).collect();
    assert_eq!(ids, ["0001a-turning_1", "0001a-turning_2", "0001a-turning_3"]);
    assert_eq!(
        clips[0].source,
        ClipSource::Video {
            path: PathBuf::from(FIXTURE).join("videos/0001a-turning.mov"),
            start: Some(0.0),
            end: Some(8.0)
        }
    );
    assert_eq!(clips[0].action.as_deref(), Some("The car accelerates"));
    assert_eq!(clips[0].justification.as_deref(), Some("because the road is clear, and the light is green"));

    let expected: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(PathBuf::from(FIXTURE).join("expected.json")).unwrap()).unwrap();
    for clip in &clips {
        let want = &expected[&clip.id];
        let s = &clip.signals;
        for (name, got) in
            [("speed", &s.speed), ("curvature", &s.curvature), ("acceleration", &s.acceleration), ("course", &s.course)]
        {
            let want: Vec<f64> = want[name].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
            for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                assert!((g - w).abs() < 1e-9, "{} {name}[{i}]: got {g}, want {w}", clip.id);
            }
        }
        assert_eq!(s.course[0], 0.0);
    }

    assert_eq!(summary.rows, 6);
    assert_eq!(summary.clips, 3);
    let skipped: Vec<(&str, usize)> = summary.skipped.iter().map(|(k, v)| (k.as_str(), *v)).collect();
    assert_eq!(
        skipped,
        [
            ("bad info file", 1),
            ("bad segment", 1),
            ("missing info file", 1),
            ("missing video file", 1),
            ("repeated video row", 1),
            ("row without Input.Video", 1),
            ("segment after the track ends", 1),
        ]
    );
    let joined = summary.warnings.join("\n");
    assert!(joined.contains("segment extends past the track: line 2 0001a-turning segment 3"), "{joined}");
    assert!(
        joined.contains("annotations.csv:2 segment 4: some of start/end/action/justification are empty"),
        "{joined}"
    );
    assert!(joined.contains("track too short: 1 location(s)"), "{joined}");
}

#[test]
fn cli_writes_a_manifest_that_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bddx.jsonl");
    let p = paths();
    let command = DataCommand::ImportBddx(ImportBddxArgs {
        csv: p.csv,
        info: p.info_dir,
        videos: Some(PathBuf::from(FIXTURE).join("videos")),
        frames: None,
        fps: None,
        out: out.clone(),
        verbose: false,
    });
    run(&command).unwrap();
    let clips = read_manifest(&out).unwrap();
    assert_eq!(clips.len(), 3);
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(!text.contains(FIXTURE), "paths must be relative to the manifest: {text}");
}

#[test]
fn missing_csv_is_an_error_naming_it() {
    let mut p = paths();
    p.csv = PathBuf::from(FIXTURE).join("nope.csv");
    let err = format!("{:#}", import_bddx(&p).unwrap_err());
    assert!(err.contains("nope.csv"), "{err}");
}

/// Frames extracted at 2 fps (200 s of them): each clip lists the frames shown within its [start, end],
/// with the same signals as the video import; a video without frames is skipped.
#[test]
fn frame_directories_give_each_segment_its_frames() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    let video_dir = frames.join("0001a-turning");
    std::fs::create_dir_all(&video_dir).unwrap();
    for i in 1..=400 {
        std::fs::write(video_dir.join(format!("{i:05}.png")), b"").unwrap();
    }
    let mut p = paths();
    p.media = Media::Frames { dir: frames.clone(), fps: 2.0 };
    let (clips, summary) = import_bddx(&p).unwrap();
    let (from_videos, _) = import_bddx(&paths()).unwrap();
    assert_eq!(clips.len(), from_videos.len());
    for (clip, video_clip) in clips.iter().zip(&from_videos) {
        assert_eq!(clip.id, video_clip.id);
        assert_eq!(clip.signals, video_clip.signals);
        let ClipSource::Video { start: Some(start), end: Some(end), .. } = video_clip.source else {
            panic!("video source")
        };
        let ClipSource::FrameFiles(files) = &clip.source else { panic!("frame files expected, got {:?}", clip.source) };
        // Frame i (file i + 1) is shown at i / 2 s.
        let first = (start * 2.0).ceil() as usize;
        let last = ((end * 2.0).floor() as usize).min(399);
        let want: Vec<PathBuf> = (first..=last).map(|i| video_dir.join(format!("{:05}.png", i + 1))).collect();
        assert_eq!(files, &want, "{}", clip.id);
    }
    assert_eq!(summary.skipped.get("missing video file"), None);
}
