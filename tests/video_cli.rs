//! Videos through the `ragdrive` binary (docs/video.md): `probe vision --video`,
//! `data import-bddx --videos` on a tiny BDD-X-style CSV with H.264 clips, then
//! `retriever train`, `memory build` and `infer` from the manifest's `video` entries; the
//! refusal of a B-frame clip when ffmpeg is hidden, and its fallback when it is not.

mod common;

use std::path::{Path, PathBuf};

use common::{copy_dir, fixture, ragdrive_command, ragdrive_ok as ok, scratch};
use ragdrive::weights::WeightStore;
use ragdrive_data::frames::{load_clip, PreprocessConfig};
use ragdrive_data::manifest::{read_manifest, ClipSource};
use ragdrive_data::video::ffmpeg::find_ffmpeg;

const TOWER: &str = "languagebind/video-tower";

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn clip(name: &str) -> PathBuf {
    fixture("data/video/h264").join(name)
}

/// Runs `ragdrive` with `RAGDRIVE_FFMPEG` set to `ffmpeg`; returns (success, stderr).
fn run_with_ffmpeg(ffmpeg: &Path, args: &[&str]) -> (bool, String) {
    let out = ragdrive_command().env("RAGDRIVE_FFMPEG", ffmpeg).args(args).output().unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn probe_vision_decodes_a_video_into_the_pixels_of_ffmpegs_frames() {
    let dir = scratch("video-probe");
    let out = dir.join("probe.safetensors");
    let tower = fixture(TOWER);
    ok(&[
        "probe",
        "vision",
        "--model",
        s(&tower),
        "--video",
        s(&clip("baseline.mov")),
        "--out",
        s(&out),
        "--weights",
        "f32",
    ]);
    let written = WeightStore::open_files(std::slice::from_ref(&out)).unwrap();
    let pixels = written.f32("pixel_values", &[8, 3, 28, 28]).unwrap();
    // The same picks (linspace over 30 frames) from ffmpeg's own PNGs of the clip.
    let expected = clip("baseline.mov.expected");
    let files: Vec<PathBuf> =
        [0, 4, 8, 12, 16, 20, 24, 29].iter().map(|i| expected.join(format!("{i:05}.png"))).collect();
    let config = PreprocessConfig { num_frames: 8, size: 28, ..Default::default() };
    assert_eq!(pixels, load_clip(&ClipSource::FrameFiles(files), &config).unwrap().normalised());
}

#[test]
fn a_b_frame_clip_is_refused_without_ffmpeg_and_decoded_with_it() {
    let dir = scratch("video-bframes");
    let out = dir.join("probe.safetensors");
    let tower = fixture(TOWER);
    let video = clip("high_bframes.mp4");
    let args = ["probe", "vision", "--model", s(&tower), "--video", s(&video), "--out", s(&out), "--weights", "f32"];
    let (success, stderr) = run_with_ffmpeg(Path::new("/nonexistent"), &args);
    assert!(!success);
    assert!(stderr.contains("high_bframes.mp4 is H.264 High: B-frames"), "{stderr}");
    assert!(stderr.contains("RAGDRIVE_FFMPEG=/nonexistent is not a file") && stderr.contains("--frames"), "{stderr}");
    let Ok(ffmpeg) = find_ffmpeg() else {
        eprintln!("skipped the fallback half: no ffmpeg on PATH (or RAGDRIVE_FFMPEG)");
        return;
    };
    let (success, stderr) = run_with_ffmpeg(&ffmpeg, &args);
    assert!(success, "{stderr}");
    assert!(
        stderr.contains("note: video") && stderr.contains("B-frames") && stderr.contains("decoded with"),
        "{stderr}"
    );
}

/// A BDD-X-style CSV of two videos (three segments), their info tracks and the videos.
fn bddx_dir(root: &Path) -> PathBuf {
    let bddx = root.join("bddx");
    for sub in ["info", "videos"] {
        std::fs::create_dir_all(bddx.join(sub)).unwrap();
    }
    std::fs::write(
        bddx.join("annotations.csv"),
        "HITId,Input.Video,Answer.1start,Answer.1end,Answer.1action,Answer.1justification,\
         Answer.2start,Answer.2end,Answer.2action,Answer.2justification\n\
         H1,https://example.org/v/clip_a.mov,0,1,The car accelerates,because the road is clear,\
         0.5,1.7,The car slows down,because of the traffic ahead\n\
         H2,https://example.org/v/clip_b.mp4,0,2,The car turns left,to follow the road,,,,\n",
    )
    .unwrap();
    let track = fixture("data/bddx/info/0001a-turning.json");
    for (name, video) in [("clip_a", "baseline.mov"), ("clip_b", "high.mp4")] {
        std::fs::copy(&track, bddx.join(format!("info/{name}.json"))).unwrap();
        let ext = Path::new(video).extension().unwrap().to_str().unwrap();
        std::fs::copy(clip(video), bddx.join(format!("videos/{name}.{ext}"))).unwrap();
    }
    bddx
}

#[test]
fn bddx_videos_import_build_a_memory_and_answer_a_query() {
    let root = scratch("video-bddx");
    let bddx = bddx_dir(&root);
    let data = root.join("data");
    std::fs::create_dir_all(&data).unwrap();
    let manifest = data.join("train.jsonl");
    let csv = bddx.join("annotations.csv");
    let printed = ok(&[
        "data",
        "import-bddx",
        "--csv",
        s(&csv),
        "--info",
        s(&bddx.join("info")),
        "--videos",
        s(&bddx.join("videos")),
        "--out",
        s(&manifest),
    ]);
    assert!(printed.contains("3 clips from 2 CSV rows"), "{printed}");
    let clips = read_manifest(&manifest).unwrap();
    assert!(
        matches!(&clips[1].source, ClipSource::Video { start: Some(s), end: Some(e), .. } if (*s, *e) == (0.5, 1.7))
    );
    ok(&["data", "check", "--manifest", s(&manifest), "--deep"]);

    // The original Video-LLaVA fixture, its context widened so that two examples fit.
    let model = root.join("model");
    copy_dir(&fixture("video_llava/original"), &model);
    let config = std::fs::read_to_string(model.join("config.json")).unwrap();
    std::fs::write(
        model.join("config.json"),
        config.replace("\"max_position_embeddings\": 256", "\"max_position_embeddings\": 2048"),
    )
    .unwrap();
    let retriever = root.join("retriever");
    ok(&[
        "retriever",
        "train",
        "--data",
        s(&manifest),
        "--model",
        s(&model),
        "--out",
        s(&retriever),
        "--epochs",
        "0",
        "--dims",
        "16",
        "--holdout",
        "0",
        "--quiet",
    ]);
    let memory = root.join("memory");
    ok(&[
        "memory",
        "build",
        "--model",
        s(&model),
        "--retriever",
        s(&retriever),
        "--data",
        s(&manifest),
        "--out",
        s(&memory),
    ]);
    let query = data.join("query.json");
    std::fs::write(&query, std::fs::read_to_string(&manifest).unwrap().lines().nth(1).unwrap()).unwrap();
    let answer =
        ok(&["infer", "--memory", s(&memory), "--clip", s(&query), "--max-new-tokens", "2", "--weights", "f32"]);
    assert!(answer.contains("example 0: clip_") && answer.contains("example 1: clip_"), "{answer}");
    assert!(!answer.contains("example 0: clip_a_2") && !answer.contains("example 1: clip_a_2"), "{answer}");
}
