//! Regression tests for data the crate used to accept silently: truncated JPEG frames,
//! manifests whose files are missing, implausible signal values, a UTF-8 BOM, and texts
//! that would change the prompt's structure.

use ragdrive_data::bddx::{import_bddx, BddxPaths, Media};
use ragdrive_data::cli::{run_check, CheckArgs};
use ragdrive_data::frames::decode_frame;
use ragdrive_data::manifest::{read_clip_file, read_manifest};
use std::path::{Path, PathBuf};

const BDDX: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/data/bddx");
const BOM: &str = "\u{feff}";

fn gradient_image(width: u32, height: u32) -> image::RgbImage {
    image::RgbImage::from_fn(width, height, |x, y| image::Rgb([(x * 4) as u8, (y * 5) as u8, ((x + y) * 3) as u8]))
}

fn jpeg_bytes(width: u32, height: u32) -> Vec<u8> {
    let mut out = Vec::new();
    let encoder = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 90);
    gradient_image(width, height).write_with_encoder(encoder).unwrap();
    out
}

fn png_bytes(width: u32, height: u32) -> Vec<u8> {
    let mut out = std::io::Cursor::new(Vec::new());
    gradient_image(width, height).write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

fn signals(speed0: &str) -> String {
    format!(
        r#""signals": {{"speed": [{speed0},1,1,1,1,1,1,1], "curvature": [0,0,0,0,0,0,0,0], "acceleration": [0,0,0,0,0,0,0,0], "course": [0,0,0,0,0,0,0,0]}}"#
    )
}

fn clip_line(id: &str, source: &str) -> String {
    format!(r#"{{"id": "{id}", {source}, {}}}"#, signals("1"))
}

fn write(dir: &Path, name: &str, bytes: impl AsRef<[u8]>) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

/// The error of a call that must fail (the value is not printed: frames are large).
fn err_of<T>(result: anyhow::Result<T>) -> String {
    match result {
        Ok(_) => panic!("accepted"),
        Err(e) => format!("{e:#}"),
    }
}

fn manifest_err(text: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    err_of(read_manifest(&write(dir.path(), "m.jsonl", text)))
}

#[test]
fn a_truncated_jpeg_is_an_error_like_a_truncated_png() {
    let dir = tempfile::tempdir().unwrap();
    for (name, bytes) in [("f.jpg", jpeg_bytes(64, 48)), ("f.png", png_bytes(64, 48))] {
        let whole = write(dir.path(), name, &bytes);
        let frame = decode_frame(&whole).unwrap();
        assert_eq!((frame.width, frame.height), (64, 48));
        for keep in [bytes.len() * 6 / 10, bytes.len() - 2] {
            let cut = write(dir.path(), &format!("cut-{keep}-{name}"), &bytes[..keep]);
            let err = err_of(decode_frame(&cut));
            assert!(err.contains(&format!("cut-{keep}-{name}")), "names the file: {err}");
            assert!(err.contains("truncated") || err.contains("corrupt"), "{err}");
        }
    }
}

#[test]
fn data_check_refuses_a_manifest_whose_files_are_missing() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("frames")).unwrap();
    write(&dir.path().join("frames"), "0.png", png_bytes(8, 8));
    let text = [
        clip_line("ok", r#""frames": ["frames/0.png"]"#),
        clip_line("lost", r#""frames": ["frames/0.png", "frames/1.png"]"#),
        clip_line("no-dir", r#""frames": "nowhere""#),
        clip_line("no-video", r#""video": "v.mp4""#),
    ]
    .join("\n");
    let manifest = write(dir.path(), "m.jsonl", text);
    let err = err_of(run_check(&CheckArgs { manifest: manifest.clone(), deep: false }));
    for expected in [
        "m.jsonl:2: clip \"lost\"",
        "frames/1.png",
        "m.jsonl:3: clip \"no-dir\"",
        "nowhere",
        "m.jsonl:4: clip \"no-video\"",
        "v.mp4",
    ] {
        assert!(err.contains(expected), "expected {expected:?} in {err}");
    }
    assert!(!err.contains("clip \"ok\""), "{err}");
}

#[test]
fn data_check_deep_reads_every_frame_header() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "a.png", png_bytes(16, 8));
    write(dir.path(), "b.jpg", jpeg_bytes(16, 8));
    write(dir.path(), "wide.png", png_bytes(20, 8));
    let jpeg = jpeg_bytes(16, 8);
    write(dir.path(), "cut.jpg", &jpeg[..jpeg.len() / 2]);
    write(dir.path(), "text.png", "not an image");
    let good = clip_line("good", r#""frames": ["a.png", "b.jpg"]"#);
    let manifest = write(dir.path(), "m.jsonl", &good);
    run_check(&CheckArgs { manifest: manifest.clone(), deep: true }).unwrap();

    let text = [
        good,
        clip_line("cut", r#""frames": ["a.png", "cut.jpg"]"#),
        clip_line("text", r#""frames": ["text.png"]"#),
        clip_line("sizes", r#""frames": ["a.png", "wide.png"]"#),
    ]
    .join("\n");
    let manifest = write(dir.path(), "m.jsonl", text);
    run_check(&CheckArgs { manifest: manifest.clone(), deep: false }).unwrap();
    let err = err_of(run_check(&CheckArgs { manifest, deep: true }));
    for expected in
        ["m.jsonl:2: clip \"cut\"", "cut.jpg", "m.jsonl:3: clip \"text\"", "m.jsonl:4: clip \"sizes\"", "20x8"]
    {
        assert!(err.contains(expected), "expected {expected:?} in {err}");
    }
}

#[test]
fn signals_beyond_physical_bounds_are_refused_naming_series_index_and_value() {
    let good = clip_line("a", r#""video": "a.mp4""#);
    let bad = |series: &str, value: &str| {
        good.replace(&format!(r#""{series}": [0,0,0,0,0,0,0,0]"#), &format!(r#""{series}": [0,0,0,{value},0,0,0,0]"#))
    };
    let cases = [
        (good.replace("[1,1,1,1,1,1,1,1]", "[1,1,1,1,1,1,1,1e300]"), "signals.speed[7]", "1e300"),
        (good.replace("[1,1,1,1,1,1,1,1]", "[1,1,-101,1,1,1,1,1]"), "signals.speed[2]", "100 m/s"),
        (bad("curvature", "10.5"), "signals.curvature[3]", "10 1/m"),
        (bad("acceleration", "-250"), "signals.acceleration[3]", "100 m/s^2"),
        (bad("course", "361"), "signals.course[3]", "360 deg"),
    ];
    for (line, field, detail) in cases {
        let err = manifest_err(&format!("{good}\n{}", line.replace("\"a\"", "\"b\"")));
        assert!(err.contains(&format!("m.jsonl:2: field `{field}`")), "expected {field:?} in {err}");
        assert!(err.contains(detail) && err.contains("\"b\""), "expected {detail:?} and the clip id in {err}");
    }
    // The bounds are generous: real extremes pass.
    let edge = good
        .replace("[1,1,1,1,1,1,1,1]", "[100,-100,0,0,0,0,0,0]")
        .replace(r#""course": [0,0,0,0,0,0,0,0]"#, r#""course": [0,360,-360,179.9,0,0,0,0]"#);
    let dir = tempfile::tempdir().unwrap();
    read_manifest(&write(dir.path(), "m.jsonl", edge)).unwrap();
}

#[test]
fn a_utf8_bom_is_skipped_in_manifests_clip_files_and_bddx_files() {
    let dir = tempfile::tempdir().unwrap();
    let line = clip_line("a", r#""video": "a.mp4""#);
    let clips = read_manifest(&write(dir.path(), "m.jsonl", format!("{BOM}{line}\n"))).unwrap();
    assert_eq!(clips[0].id, "a");
    assert_eq!(read_clip_file(&write(dir.path(), "c.json", format!("{BOM}{line}"))).unwrap().id, "a");

    // BDD-X: the annotation CSV and every info file start with a BOM.
    let info = dir.path().join("info");
    std::fs::create_dir(&info).unwrap();
    for entry in std::fs::read_dir(Path::new(BDDX).join("info")).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        write(&info, path.file_name().unwrap().to_str().unwrap(), format!("{BOM}{text}"));
    }
    let csv = std::fs::read_to_string(Path::new(BDDX).join("annotations.csv")).unwrap();
    let paths = BddxPaths {
        csv: write(dir.path(), "annotations.csv", format!("{BOM}{csv}")),
        info_dir: info,
        media: Media::Videos(Path::new(BDDX).join("videos")),
    };
    let (clips, _) = import_bddx(&paths).unwrap();
    let plain =
        BddxPaths { csv: Path::new(BDDX).join("annotations.csv"), info_dir: Path::new(BDDX).join("info"), ..paths };
    let (expected, _) = import_bddx(&plain).unwrap();
    assert_eq!(clips, expected);
}

#[test]
fn manifest_texts_may_not_hold_prompt_markers() {
    let good = clip_line("a", r#""video": "a.mp4", "action": "The car stops", "justification": "a red light""#);
    for marker in ["<video>", "<s>", "</s>", "<unk>"] {
        for field in ["action", "justification"] {
            let bad = good
                .replace("\"a\"", "\"b\"")
                .replace(if field == "action" { "The car stops" } else { "a red light" }, &format!("it {marker} here"));
            let err = manifest_err(&format!("{good}\n{bad}"));
            assert!(
                err.contains(&format!("m.jsonl:2: field `{field}`")) && err.contains(marker) && err.contains("\"b\""),
                "{err}"
            );
        }
    }
}

#[test]
fn bddx_import_skips_clips_a_manifest_could_not_hold() {
    let dir = tempfile::tempdir().unwrap();
    let info = dir.path().join("info");
    std::fs::create_dir(&info).unwrap();
    for entry in std::fs::read_dir(Path::new(BDDX).join("info")).unwrap() {
        let path = entry.unwrap().path();
        std::fs::copy(&path, info.join(path.file_name().unwrap())).unwrap();
    }
    // The turning video's GPS speeds are in km/h instead of m/s, times 100.
    let turning = info.join("0001a-turning.json");
    let mut track: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&turning).unwrap()).unwrap();
    for location in track["locations"].as_array_mut().unwrap() {
        location["speed"] = serde_json::Value::from(location["speed"].as_f64().unwrap() * 360.0);
    }
    std::fs::write(&turning, track.to_string()).unwrap();
    // And one of its actions holds a video marker.
    let csv = std::fs::read_to_string(Path::new(BDDX).join("annotations.csv")).unwrap();
    let csv = write(dir.path(), "a.csv", csv.replacen("The car accelerates", "The car <video> accelerates", 1));
    let paths = BddxPaths { csv, info_dir: info, media: Media::Videos(Path::new(BDDX).join("videos")) };
    let (clips, summary) = import_bddx(&paths).unwrap();
    assert!(clips.is_empty(), "{clips:?}");
    assert_eq!(summary.skipped.get("signals out of bounds"), Some(&3), "{:?}", summary.skipped);
    let joined = summary.warnings.join("\n");
    assert!(joined.contains("0001a-turning segment 1: field `signals.speed["), "{joined}");

    // Speeds back in m/s: only the clip with the marker is skipped.
    std::fs::copy(Path::new(BDDX).join("info/0001a-turning.json"), &turning).unwrap();
    let (clips, summary) = import_bddx(&paths).unwrap();
    assert_eq!(clips.iter().map(|c| c.id.as_str()).collect::<Vec<_>>(), ["0001a-turning_2", "0001a-turning_3"]);
    assert_eq!(summary.skipped.get("text with a prompt marker"), Some(&1), "{:?}", summary.skipped);
}

#[test]
fn a_manifest_writer_refuses_clips_it_could_not_read_back() {
    let dir = tempfile::tempdir().unwrap();
    let mut clip = read_clip_file(&write(dir.path(), "c.json", clip_line("a", r#""video": "a.mp4""#))).unwrap();
    clip.signals.curvature[2] = 50.0;
    let err = err_of(ragdrive_data::manifest::write_manifest_atomic(&dir.path().join("m.jsonl"), &[clip.clone()]));
    assert!(err.contains("clip \"a\": field `signals.curvature[2]`: 50.0 is beyond"), "{err}");
    clip.signals.curvature[2] = 0.0;
    clip.action = Some("stops</s>".into());
    let err = err_of(ragdrive_data::manifest::write_manifest_atomic(&dir.path().join("m.jsonl"), &[clip]));
    assert!(err.contains("clip \"a\": field `action`: contains \"</s>\""), "{err}");
    assert!(!dir.path().join("m.jsonl").exists());
}
