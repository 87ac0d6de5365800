//! End-to-end checks of `synth`: determinism, manifest validity, signals that agree
//! with each behaviour in both domains, and frames that are real pictures.

use ragdrive_synth::{synth, Domain, SynthOptions, SynthSummary, FRAMES, FRAME_INTERVAL, MANIFEST_NAME};
use serde_json::Value;
use std::collections::{BTreeMap, HashSet};
use std::path::Path;

fn run(dir: &Path, domain: Domain, clips: usize, seed: u64, size: u32) -> SynthSummary {
    synth(&SynthOptions { out: dir.to_path_buf(), clips, domain, seed, size }).expect("synth")
}

fn manifest(dir: &Path) -> Vec<Value> {
    let text = std::fs::read_to_string(dir.join(MANIFEST_NAME)).expect("manifest");
    text.lines().map(|l| serde_json::from_str(l).expect("JSON line")).collect()
}

fn series(clip: &Value, name: &str) -> Vec<f64> {
    clip["signals"][name].as_array().expect(name).iter().map(|v| v.as_f64().expect("number")).collect()
}

/// Decodes a frame: (width, height, RGB bytes).
fn decode(path: &Path) -> (u32, u32, Vec<u8>) {
    let file = std::io::BufReader::new(std::fs::File::open(path).expect("frame file"));
    let mut reader = png::Decoder::new(file).read_info().expect("PNG header");
    let mut buf = vec![0; reader.output_buffer_size().expect("size")];
    let info = reader.next_frame(&mut buf).expect("PNG data");
    assert_eq!(info.color_type, png::ColorType::Rgb);
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

/// All files under `dir`, relative path -> bytes.
fn tree(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).expect("read_dir") {
            let path = entry.expect("entry").path();
            if path.is_dir() {
                stack.push(path);
            } else {
                let rel = path.strip_prefix(dir).expect("prefix").to_string_lossy().into_owned();
                out.insert(rel, std::fs::read(&path).expect("read"));
            }
        }
    }
    out
}

#[test]
fn same_seed_gives_identical_bytes_and_another_seed_differs() {
    let (a, b, c) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    for domain in Domain::ALL {
        run(a.path(), domain, 10, 42, 48);
        run(b.path(), domain, 10, 42, 48);
        run(c.path(), domain, 10, 43, 48);
    }
    let (ta, tb) = (tree(a.path()), tree(b.path()));
    // Both domains' frames; the second run replaced the manifest.
    assert_eq!(
        ta.len(),
        2 * 10 * FRAMES + 1,
        "no temporary files left behind: {:?}",
        ta.keys().filter(|k| !k.ends_with(".png")).collect::<Vec<_>>()
    );
    assert!(ta == tb, "same seed must give byte-identical output");
    let first = |dir: &Path| std::fs::read(dir.join("suburb-42-00000/f0.png")).ok();
    assert_ne!(first(a.path()), std::fs::read(c.path().join("suburb-43-00000/f0.png")).ok());
    assert_ne!(
        std::fs::read(a.path().join(MANIFEST_NAME)).unwrap(),
        std::fs::read(c.path().join(MANIFEST_NAME)).unwrap()
    );
}

#[test]
fn manifest_lines_are_complete_clips() {
    let dir = tempfile::tempdir().unwrap();
    let summary = run(dir.path(), Domain::CityNight, 24, 7, 32);
    assert_eq!((summary.clips, summary.frames), (24, 24 * FRAMES));
    assert_eq!(summary.kinds.values().sum::<usize>(), 24);
    assert!(summary.kinds.values().all(|&n| n == 3), "every 8 clips hold each kind once: {:?}", summary.kinds);
    let clips = manifest(dir.path());
    assert_eq!(clips.len(), 24);
    let mut ids = HashSet::new();
    for clip in &clips {
        let id = clip["id"].as_str().expect("id");
        assert!(ids.insert(id.to_string()), "duplicate id {id}");
        let keys: Vec<&str> = clip.as_object().unwrap().keys().map(|k| k.as_str()).collect();
        assert_eq!(keys.len(), 6, "{keys:?}");
        for text in ["action", "justification", "kind"] {
            assert!(!clip[text].as_str().expect(text).is_empty());
        }
        let frames = clip["frames"].as_array().expect("frames");
        assert_eq!(frames.len(), FRAMES);
        for (i, f) in frames.iter().enumerate() {
            let rel = f.as_str().expect("frame path");
            assert_eq!(rel, format!("{id}/f{i}.png"));
            let (w, h, _) = decode(&dir.path().join(rel));
            assert_eq!((w, h), (32, 32));
        }
        for name in ["speed", "curvature", "acceleration", "course"] {
            let v = series(clip, name);
            assert_eq!(v.len(), FRAMES, "{id} {name}");
            assert!(v.iter().all(|x| x.is_finite()), "{id} {name}");
        }
        assert_eq!(series(clip, "course")[0], 0.0);
        // Acceleration is numpy.gradient(speed, dt).
        let (speed, accel) = (series(clip, "speed"), series(clip, "acceleration"));
        let dt = FRAME_INTERVAL as f64;
        for i in 0..FRAMES {
            let g = match i {
                0 => (speed[1] - speed[0]) / dt,
                7 => (speed[7] - speed[6]) / dt,
                _ => (speed[i + 1] - speed[i - 1]) / (2.0 * dt),
            };
            assert!((g - accel[i]).abs() < 0.01, "{id} acceleration[{i}] {} vs {g}", accel[i]);
        }
        assert!(speed.iter().all(|&v| v >= 0.0));
    }
}

/// Checks that one clip's signals show its kind.
fn check_signals(clip: &Value) {
    let id = clip["id"].as_str().unwrap();
    let kind = clip["kind"].as_str().unwrap();
    let (speed, course, curvature) = (series(clip, "speed"), series(clip, "course"), series(clip, "curvature"));
    let turned: f64 = course.iter().sum();
    let first_turn = course.iter().copied().find(|c| c.abs() > 0.5).unwrap_or(0.0);
    let straight = course.iter().all(|c| c.abs() < 1e-3) && curvature.iter().all(|k| k.abs() < 1e-6);
    let ok = match kind {
        "accelerate" => speed[7] > speed[0] + 1.0 && speed[7] > speed[6] && straight,
        "decelerate" => speed[7] < speed[0] - 1.0 && speed[7] < speed[6] && speed[7] > 2.0 && straight,
        "stop" => speed[7] < 0.05 && speed.windows(2).all(|w| w[1] <= w[0]) && straight,
        "keep" => speed.iter().all(|&v| (v - speed[0]).abs() < 1e-6 && v > 5.0) && straight,
        "turn_left" => turned < -5.0 && course.iter().all(|&c| c < 0.5),
        "turn_right" => turned > 5.0 && course.iter().all(|&c| c > -0.5),
        // An S-curve: first away to the side, then back, ending near the start heading.
        "lane_left" => first_turn < 0.0 && turned.abs() < 3.0,
        "lane_right" => first_turn > 0.0 && turned.abs() < 3.0,
        other => panic!("{id}: unknown kind {other}"),
    };
    assert!(ok, "{id} {kind}: speed {speed:?} course {course:?}");
    // Curvature bends the same way as the course: throughout a turn, and at the
    // start of a lane change (it reverses in the second half of the S-curve).
    let first_bend = curvature.iter().copied().find(|k| k.abs() > 1e-4).unwrap_or(0.0);
    assert!(first_bend * first_turn >= 0.0, "{id}: course {course:?} curvature {curvature:?}");
    if kind.starts_with("turn") {
        assert!(
            course.iter().zip(&curvature).all(|(c, k)| c * k >= 0.0),
            "{id}: course {course:?} curvature {curvature:?}"
        );
    }
}

#[test]
fn signals_follow_the_behaviour_in_both_domains() {
    let dir = tempfile::tempdir().unwrap();
    for domain in Domain::ALL {
        run(dir.path(), domain, 96, 11, 16);
        for clip in manifest(dir.path()) {
            check_signals(&clip);
        }
    }
}

fn luminance(rgb: &[u8]) -> Vec<f64> {
    rgb.chunks(3).map(|p| 0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64).collect()
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn frames_are_varied_pictures_and_domains_look_different() {
    let dir = tempfile::tempdir().unwrap();
    let mut domain_mean = Vec::new();
    for domain in Domain::ALL {
        run(dir.path(), domain, 16, 5, 64);
        let mut means = Vec::new();
        for clip in manifest(dir.path()) {
            let id = clip["id"].as_str().unwrap().to_string();
            let frames: Vec<Vec<u8>> = clip["frames"]
                .as_array()
                .unwrap()
                .iter()
                .map(|f| decode(&dir.path().join(f.as_str().unwrap())).2)
                .collect();
            for rgb in &frames {
                let lum = luminance(rgb);
                let m = mean(&lum);
                let sd = (lum.iter().map(|l| (l - m) * (l - m)).sum::<f64>() / lum.len() as f64).sqrt();
                assert!(sd > 15.0, "{id}: a flat frame (luminance sd {sd:.1})");
                means.push(m);
            }
            let moving = series(&clip, "speed").iter().any(|&v| v > 1.0);

            if moving {
                let diff: f64 =
                    frames[0].iter().zip(&frames[7]).map(|(a, b)| (*a as f64 - *b as f64).abs()).sum::<f64>()
                        / frames[0].len() as f64;
                assert!(diff > 3.0, "{id}: the view hardly changes while driving ({diff:.2})");
            }
        }
        domain_mean.push(mean(&means));
    }
    // Sunny suburb versus night: a large brightness shift.
    assert!(domain_mean[0] > domain_mean[1] + 60.0, "{domain_mean:?}");
}

#[test]
fn bad_options_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let opts = |clips, size| SynthOptions { out: dir.path().join("x"), clips, domain: Domain::Suburb, seed: 0, size };
    let err = synth(&opts(0, 64)).unwrap_err().to_string();
    assert!(err.contains("--clips"), "{err}");
    let err = synth(&opts(1, 8)).unwrap_err().to_string();
    assert!(err.contains("--size"), "{err}");
    let file = dir.path().join("file");
    std::fs::write(&file, b"not a directory").unwrap();
    let err = synth(&SynthOptions { out: file.clone(), ..opts(1, 32) }).unwrap_err();
    assert!(format!("{err:#}").contains(&file.display().to_string()), "{err:#}");
}
