//! Bounded mutation fuzzing of every parser of untrusted bytes in this crate: clip
//! manifests and clip files, PNG and JPEG frames, the BDD-X annotation CSV and info JSON,
//! the MP4/MOV probe and the video decoder (demuxer, H.264 headers, OpenH264). Each target starts from valid files (written by this crate or
//! the `image` encoders, or the repository's fixtures), mutates them, and parses the
//! result. The property: an error, or a value that keeps the parser's promises; never a
//! panic, and never more than 64 MiB plus 16 bytes per input byte allocated at once (a
//! frame may also hold 12 bytes per pixel its header declares, up to the frame limits).
//!
//! `RAGDRIVE_FUZZ_ITERS=N` runs N cases per target, `RAGDRIVE_FUZZ_SEED` changes the seed.

use ragdrive_core::fuzz::{default_bound, peak_allocation, write_case, CountingAlloc, Mutator, Target, Verdict};
use ragdrive_core::prompt_markers::find_forbidden;
use ragdrive_data::bddx::annotations::read_annotations;
use ragdrive_data::bddx::track::read_track;
use ragdrive_data::frames::decode::{decode_frame, probe_frame, MAX_FRAME_PIXELS, MAX_FRAME_SIDE};
use ragdrive_data::manifest::{read_clip_file, read_manifest, Clip};
use ragdrive_data::video::{decode_frames_with, probe_video};
use std::io::Cursor;
use std::path::{Path, PathBuf};

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

const FIXTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/data");
/// Cases per target in the default (CI) run.
const CASES: u64 = 20_000;

fn report(report: ragdrive_core::fuzz::Report) {
    println!("{report}");
}

/// Parses what `make` writes to `file` with `parse`, judging accepted values with `valid`.
fn fuzz_file<T>(
    target: Target,
    file: &Path,
    bases: &[(Vec<u8>, Vec<usize>)],
    parse: impl Fn(&Path) -> anyhow::Result<T>,
    valid: impl Fn(&T) -> Result<(), String>,
) {
    report(target.run(
        |m: &mut Mutator| {
            let (base, fields) = &bases[m.rng().below(bases.len())];
            m.mutate(base, fields)
        },
        |bytes| {
            write_case(file, bytes);
            match parse(file) {
                Err(_) => Verdict::Refused,
                Ok(value) => match valid(&value) {
                    Ok(()) => Verdict::Accepted,
                    Err(why) => Verdict::Invalid(why),
                },
            }
        },
    ));
}

fn clip_problem(clip: &Clip) -> Result<(), String> {
    if clip.id.is_empty() {
        return Err("empty id".into());
    }
    clip.signals.check_bounds().map_err(|bad| format!("clip {:?}: {bad}", clip.id))?;
    for text in [&clip.action, &clip.justification].into_iter().flatten() {
        if let Some(marker) = find_forbidden(text) {
            return Err(format!("clip {:?}: {marker:?} in a text", clip.id));
        }
    }
    Ok(())
}

/// Offsets of every number in a text (for the integer lies of the mutator).
fn digit_offsets(text: &[u8]) -> Vec<usize> {
    (0..text.len()).filter(|&i| text[i].is_ascii_digit() && (i == 0 || !text[i - 1].is_ascii_digit())).collect()
}

const MANIFEST: &str = r#"{"id": "v1", "video": "clips/a.mp4", "start": 1.5, "end": 4, "signals": {"speed": [6.44, 4.79, 3.18, 2.02, 1.03, 1.16, 1.42, 1.5], "curvature": [-0.03, -0.01, 0.01, 0.02, 0.03, 0.03, 0.03, 0.031], "acceleration": [-2.86, -2.79, -2.66, -1.77, -0.87, 0.11, 1.0, 1.2], "course": [0.0, 0.14, 0.1, 0.0, -0.02, -0.05, -0.11, -0.004]}, "action": "The car slows down", "justification": "because the light is red", "kind": "stop"}

{"id": 7, "frames": ["f/0.png", "f/1.jpg"], "signals": {"speed": [1,2,3,4,5,6,7,8], "curvature": [0,0,0,0,0,0,0,0.5], "acceleration": [0.1,0.2,0.3,0.4,0.5,0.6,0.7,0.8], "course": [0,1,2,3,4,5,6,-7.5]}, "action": null}
{"id": "q", "frames": "frames_dir", "signals": {"speed": [1,2,3,4,5,6,7,8], "curvature": [0,0,0,0,0,0,0,0], "acceleration": [0,0,0,0,0,0,0,0], "course": [0,0,0,0,0,0,0,0]}}
"#;

#[test]
fn fuzz_manifest() {
    let dir = tempfile::tempdir().unwrap();
    let bases = [(MANIFEST.as_bytes().to_vec(), digit_offsets(MANIFEST.as_bytes()))];
    let target = Target { name: "data-manifest", default_iterations: CASES, bound: &default_bound };
    fuzz_file(target, &dir.path().join("m.jsonl"), &bases, read_manifest, |clips| {
        clips.iter().try_for_each(clip_problem)
    });
}

#[test]
fn fuzz_clip_file() {
    let dir = tempfile::tempdir().unwrap();
    let text = MANIFEST.lines().next().unwrap().replace(", ", ",\n  ");
    let bases = [(text.as_bytes().to_vec(), digit_offsets(text.as_bytes()))];
    let target = Target { name: "data-clip-file", default_iterations: CASES, bound: &default_bound };
    fuzz_file(target, &dir.path().join("clip.json"), &bases, read_clip_file, clip_problem);
}

fn image(width: u32, height: u32) -> image::DynamicImage {
    image::DynamicImage::ImageRgb8(image::RgbImage::from_fn(width, height, |x, y| {
        image::Rgb([(x * 9) as u8, (y * 13) as u8, ((x ^ y) * 7) as u8])
    }))
}

fn encoded(image: &image::DynamicImage, format: image::ImageFormat) -> Vec<u8> {
    let mut out = Cursor::new(Vec::new());
    image.write_to(&mut out, format).unwrap();
    out.into_inner()
}

/// Offsets of a PNG's chunk lengths and of the IHDR width and height.
fn png_fields(png: &[u8]) -> Vec<usize> {
    let mut fields = vec![16, 20];
    let mut at = 8;
    while at + 8 <= png.len() {
        fields.push(at);
        at += 12 + u32::from_be_bytes(png[at..at + 4].try_into().unwrap()) as usize;
    }
    fields
}

/// Offsets of a JPEG's segment lengths and of the frame header's height and width.
fn jpeg_fields(jpeg: &[u8]) -> Vec<usize> {
    let mut fields = Vec::new();
    for i in 0..jpeg.len() - 1 {
        if jpeg[i] == 0xff && matches!(jpeg[i + 1], 0xc0..=0xfe) && jpeg[i + 1] != 0xd8 && jpeg[i + 1] != 0xd9 {
            fields.push(i + 2);
            if matches!(jpeg[i + 1], 0xc0..=0xc2) {
                fields.extend([i + 5, i + 7]);
            }
        }
    }
    fields
}

/// Pixels the frame's header declares, where the header reads and is within the limits.
fn declared_pixels(bytes: &[u8]) -> u64 {
    let dims =
        image::ImageReader::new(Cursor::new(bytes)).with_guessed_format().ok().and_then(|r| r.into_dimensions().ok());
    match dims {
        Some((w, h)) if w <= MAX_FRAME_SIDE && h <= MAX_FRAME_SIDE && w as u64 * h as u64 <= MAX_FRAME_PIXELS => {
            w as u64 * h as u64
        }
        _ => 0,
    }
}

fn frame_bound(bytes: &[u8]) -> u64 {
    default_bound(bytes) + 12 * declared_pixels(bytes)
}

/// Recomputes the CRC of every PNG chunk that lies inside the file, so that mutations
/// reach the decoder behind the checksums.
fn seal_png(png: &mut [u8]) {
    let mut at = 8;
    while let Some(len) = png.get(at..at + 4).map(|b| u32::from_be_bytes(b.try_into().unwrap()) as usize) {
        let Some(end) = (at + 8).checked_add(len).filter(|&end| end + 4 <= png.len()) else {
            return;
        };
        let crc = crc32(&png[at + 4..end]);
        png[end..end + 4].copy_from_slice(&crc.to_be_bytes());
        at = end + 4;
    }
}

/// Frame targets: `fields` finds a base's integer fields, `seal` fixes its checksums
/// (applied to three cases in four).
fn fuzz_frames(name: &str, bases: Vec<Vec<u8>>, fields: fn(&[u8]) -> Vec<usize>, seal: fn(&mut [u8])) {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("frame");
    let bases: Vec<(Vec<usize>, Vec<u8>)> = bases.into_iter().map(|b| (fields(&b), b)).collect();
    let target = Target { name, default_iterations: CASES, bound: &frame_bound };
    report(target.run(
        |m: &mut Mutator| {
            let (fields, base) = &bases[m.rng().below(bases.len())];
            let mut bytes = m.mutate(base, fields);
            if m.rng().below(4) > 0 {
                seal(&mut bytes);
            }
            bytes
        },
        |bytes| {
            write_case(&file, bytes);
            let (probe, frame) = match decode_frame(&file) {
                Err(_) => return Verdict::Refused,
                Ok(frame) => (probe_frame(&file), frame),
            };
            let (w, h) = (frame.width, frame.height);
            if frame.rgb.len() != w * h * 3 || w == 0 || h == 0 {
                return Verdict::Invalid(format!("{w}x{h} frame with {} bytes", frame.rgb.len()));
            }
            if w > MAX_FRAME_SIDE as usize || h > MAX_FRAME_SIDE as usize || (w * h) as u64 > MAX_FRAME_PIXELS {
                return Verdict::Invalid(format!("{w}x{h} frame is beyond the limits"));
            }
            match probe {
                Ok(info) if (info.width as usize, info.height as usize) == (w, h) => Verdict::Accepted,
                Ok(info) => {
                    Verdict::Invalid(format!("probe says {}x{}, decoding gives {w}x{h}", info.width, info.height))
                }
                Err(e) => Verdict::Invalid(format!("the frame decodes but its probe fails: {e:#}")),
            }
        },
    ));
}

#[test]
fn fuzz_png_frames() {
    let rgb = image(24, 16);
    let bases = vec![
        encoded(&rgb, image::ImageFormat::Png),
        encoded(&image::DynamicImage::ImageLuma8(rgb.to_luma8()), image::ImageFormat::Png),
        encoded(&image::DynamicImage::ImageRgba16(rgb.to_rgba16()), image::ImageFormat::Png),
    ];
    fuzz_frames("frame-png", bases, png_fields, seal_png);
}

#[test]
fn fuzz_jpeg_frames() {
    let rgb = image(24, 16);
    let bases = vec![
        encoded(&rgb, image::ImageFormat::Jpeg),
        encoded(&image::DynamicImage::ImageLuma8(rgb.to_luma8()), image::ImageFormat::Jpeg),
    ];
    fuzz_frames("frame-jpeg", bases, jpeg_fields, |_| {});
}

fn fixture(path: &str) -> Vec<u8> {
    std::fs::read(PathBuf::from(FIXTURES).join(path)).unwrap()
}

#[test]
fn fuzz_bddx_annotations() {
    let dir = tempfile::tempdir().unwrap();
    let csv = fixture("bddx/annotations.csv");
    let bases = [(csv.clone(), digit_offsets(&csv))];
    let target = Target { name: "bddx-annotations", default_iterations: CASES, bound: &default_bound };
    fuzz_file(target, &dir.path().join("a.csv"), &bases, read_annotations, |(videos, _)| {
        for video in videos {
            if let Some(s) = video.segments.iter().find(|s| !(s.start.is_finite() && s.end > s.start)) {
                return Err(format!("segment {} of line {}: {} - {}", s.number, video.line, s.start, s.end));
            }
        }
        Ok(())
    });
}

#[test]
fn fuzz_bddx_info() {
    let dir = tempfile::tempdir().unwrap();
    let info = fixture("bddx/info/0001a-turning.json");
    let bases = [(info.clone(), digit_offsets(&info))];
    let target = Target { name: "bddx-info", default_iterations: CASES, bound: &default_bound };
    fuzz_file(target, &dir.path().join("v.json"), &bases, read_track, |t| {
        let n = t.time.len();
        if n < 2 || [&t.speed, &t.course, &t.acceleration, &t.curvature].iter().any(|s| s.len() != n) {
            return Err(format!("series of unequal lengths ({n} times)"));
        }
        if t.time.windows(2).any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater)) {
            return Err("times do not increase".into());
        }
        let all = [&t.time, &t.speed, &t.course, &t.acceleration, &t.curvature];
        match all.iter().flat_map(|s| s.iter()).find(|v| !v.is_finite()) {
            Some(v) => Err(format!("non-finite value {v}")),
            None => Ok(()),
        }
    });
}

/// Offsets of the MP4 box sizes (the first four bytes of every box the probe walks).
fn mp4_fields(mp4: &[u8]) -> Vec<usize> {
    let kinds: [&[u8; 4]; 9] = [b"ftyp", b"moov", b"trak", b"mdia", b"mdhd", b"hdlr", b"minf", b"stbl", b"stsd"];
    (4..mp4.len().saturating_sub(4)).filter(|&i| kinds.iter().any(|k| &mp4[i..i + 4] == *k)).map(|i| i - 4).collect()
}

#[test]
fn fuzz_mp4_probe() {
    let dir = tempfile::tempdir().unwrap();
    let bases: Vec<(Vec<u8>, Vec<usize>)> = ["video/tiny_h264.mp4", "video/tiny_mpeg4.mp4"]
        .iter()
        .map(|p| fixture(p))
        .map(|b| (mp4_fields(&b), b))
        .map(|(f, b)| (b, f))
        .collect();
    let target = Target { name: "mp4-probe", default_iterations: CASES, bound: &default_bound };
    fuzz_file(target, &dir.path().join("v.mp4"), &bases, probe_video, |info| {
        if info.duration_s.is_finite() && info.duration_s >= 0.0 {
            Ok(())
        } else {
            Err(format!("duration {}", info.duration_s))
        }
    });
}

/// Offsets of the box sizes and table entry counts the decoder reads, besides the
/// probe's fields.
fn mp4_decode_fields(mp4: &[u8]) -> Vec<usize> {
    let tables: [&[u8; 4]; 8] = [b"stsz", b"stco", b"stsc", b"stts", b"ctts", b"stss", b"avcC", b"mdat"];
    let mut fields = mp4_fields(mp4);
    for i in (4..mp4.len().saturating_sub(4)).filter(|&i| tables.iter().any(|k| &mp4[i..i + 4] == *k)) {
        fields.push(i - 4);
        // Full boxes: version/flags, then the entry count (stsz: sample size, count).
        fields.extend([i + 8, i + 12].into_iter().filter(|&f| f + 4 <= mp4.len()));
    }
    fields
}

#[test]
fn fuzz_mp4_decode() {
    let dir = tempfile::tempdir().unwrap();
    let bases: Vec<(Vec<u8>, Vec<usize>)> =
        ["video/h264/baseline.mov", "video/h264/high.mp4", "video/h264/high_bframes.mp4"]
            .iter()
            .map(|p| fixture(p))
            .map(|b| (b.clone(), mp4_decode_fields(&b)))
            .collect();
    // Decoding runs OpenH264 over up to 30 frames per case: fewer cases than the parsers.
    let target = Target { name: "mp4-decode", default_iterations: CASES / 10, bound: &default_bound };
    let no_ffmpeg = || Err("fuzzing without ffmpeg".to_string());
    fuzz_file(
        target,
        &dir.path().join("v.mp4"),
        &bases,
        |p| decode_frames_with(p, None, Some(1.5), 8, no_ffmpeg()),
        |video| {
            if video.frames.len() != 8 {
                return Err(format!("{} frames", video.frames.len()));
            }
            match video.frames.iter().find(|f| f.rgb.len() != f.width * f.height * 3 || f.width == 0 || f.height == 0) {
                Some(f) => Err(format!("a {}x{} frame of {} bytes", f.width, f.height, f.rgb.len())),
                None => Ok(()),
            }
        },
    );
}

/// A frame whose header declares 13000 x 13000 pixels is refused from its header, before
/// the decoder allocates its 507 MB.
#[test]
fn an_oversized_frame_is_refused_before_allocating() {
    let dir = tempfile::tempdir().unwrap();
    // PNG: a valid IHDR for 13000 x 13000 RGB, then an empty IDAT and IEND.
    let chunk = |kind: &[u8; 4], data: &[u8]| {
        let mut c = (data.len() as u32).to_be_bytes().to_vec();
        c.extend_from_slice(kind);
        c.extend_from_slice(data);
        let crc = crc32(&c[4..]);
        c.extend_from_slice(&crc.to_be_bytes());
        c
    };
    let mut ihdr = 13000u32.to_be_bytes().to_vec();
    ihdr.extend_from_slice(&13000u32.to_be_bytes());
    ihdr.extend_from_slice(&[8, 2, 0, 0, 0]);
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    for (kind, data) in
        [(b"IHDR", &ihdr[..]), (b"IDAT", &[0x78, 0x9c, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01][..]), (b"IEND", &[][..])]
    {
        png.extend(chunk(kind, data));
    }
    // JPEG: a small valid one whose frame header says 13000 x 13000.
    let mut jpeg = encoded(&image(16, 16), image::ImageFormat::Jpeg);
    let sof = (0..jpeg.len() - 1).find(|&i| jpeg[i] == 0xff && jpeg[i + 1] == 0xc0).unwrap();
    jpeg[sof + 5..sof + 7].copy_from_slice(&13000u16.to_be_bytes());
    jpeg[sof + 7..sof + 9].copy_from_slice(&13000u16.to_be_bytes());
    for (name, bytes) in [("big.png", png), ("big.jpg", jpeg)] {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        let (result, peak) = peak_allocation(|| decode_frame(&path));
        let err = match result {
            Ok(frame) => panic!("{name}: decoded {}x{}", frame.width, frame.height),
            Err(e) => format!("{e:#}"),
        };
        assert!(peak < 16 << 20, "{name}: allocated {peak} bytes before refusing: {err}");
        assert!(err.contains(name) && err.contains("13000x13000") && err.contains("8192"), "{err}");
    }
}

/// CRC-32 (IEEE) of `bytes`, as PNG chunks use it.
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = 0xffff_ffffu32;
    for &b in bytes {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 == 1 { (crc >> 1) ^ 0xedb8_8320 } else { crc >> 1 };
        }
    }
    !crc
}
