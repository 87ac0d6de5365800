//! The video tower's input: T frames, short side scaled to S, centre crop S, normalised.
//!
//! Reference order (LanguageBind video processor): `/255`, normalise with mean/std,
//! `ShortSideScale(S)`, `CenterCropVideo(S)`. Normalisation is affine per channel and
//! bilinear weights sum to 1, so scaling first and normalising afterwards gives the same
//! values up to float rounding (about 1e-6); that order lets a clip be kept as
//! resized 0..255 pixels.
//!
//! u8 storage (the memory database keeps frames as bytes): the resized values are
//! rounded to the nearest integer, an error of at most 0.5 on the 0..255 scale, i.e. at
//! most `0.5 / 255 / std` per normalised value: 0.0073, 0.0075, 0.0071 for the CLIP std
//! of R, G, B, below the 1e-2 tolerance. [`PreprocessedClip::normalised`] uses the
//! unrounded float values when it has them.

use super::decode::{decode_frame, RgbFrame};
use super::listing::list_frame_dir;
use super::resize::{scale_and_crop, ScaleCrop};
use crate::manifest::ClipSource;
use anyhow::{bail, Result};
use ragdrive_core::sampling::linspace_indices;
use std::path::PathBuf;

/// CLIP (OpenAI) normalisation mean (docs/video-tower.md, Preprocessing).
pub const CLIP_MEAN: [f32; 3] = [0.48145466, 0.4578275, 0.40821073];
/// CLIP (OpenAI) normalisation std (docs/video-tower.md; digits as OpenAI CLIP spells them).
#[allow(clippy::excessive_precision)]
pub const CLIP_STD: [f32; 3] = [0.26862954, 0.26130258, 0.27577711];

/// Preprocessing parameters; the defaults are LanguageBind's (8 frames, 224 px, CLIP
/// mean/std) and a model config may give others.
#[derive(Debug, Clone, PartialEq)]
pub struct PreprocessConfig {
    pub num_frames: usize,
    pub size: usize,
    pub mean: [f32; 3],
    pub std: [f32; 3],
}

impl Default for PreprocessConfig {
    fn default() -> Self {
        PreprocessConfig { num_frames: 8, size: 224, mean: CLIP_MEAN, std: CLIP_STD }
    }
}

impl PreprocessConfig {
    fn validate(&self) -> Result<()> {
        if self.num_frames == 0 {
            bail!("preprocessing: frame count must be at least 1");
        }
        if self.size == 0 {
            bail!("preprocessing: image size must be at least 1");
        }
        if let Some(s) = self.std.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
            bail!("preprocessing: std values must be positive, got {s}");
        }
        if self.mean.iter().any(|m| !m.is_finite()) {
            bail!("preprocessing: mean values must be finite, got {:?}", self.mean);
        }
        Ok(())
    }
}

/// T frames after scaling and cropping, before normalisation.
#[derive(Debug, Clone, PartialEq)]
pub struct PreprocessedClip {
    num_frames: usize,
    size: usize,
    mean: [f32; 3],
    std: [f32; 3],
    /// `[T, S, S, 3]` rounded bytes.
    frames_u8: Vec<u8>,
    /// `[T, S, S, 3]` unrounded values on the 0..255 scale.
    frames_f32: Vec<f32>,
    /// How the frames were decoded, when worth telling (a video decoded by ffmpeg).
    note: Option<String>,
}

impl PreprocessedClip {
    /// A clip of `config`'s geometry and normalisation with both copies of its frames.
    fn with(config: &PreprocessConfig, frames_u8: Vec<u8>, frames_f32: Vec<f32>) -> Self {
        PreprocessedClip {
            num_frames: config.num_frames,
            size: config.size,
            mean: config.mean,
            std: config.std,
            frames_u8,
            frames_f32,
            note: None,
        }
    }

    /// A clip from stored bytes (`[T, S, S, 3]`, e.g. from the memory database); its
    /// float values are the bytes themselves.
    pub fn from_u8(frames_u8: Vec<u8>, config: &PreprocessConfig) -> Result<Self> {
        config.validate()?;
        let expected = config.num_frames * config.size * config.size * 3;
        if frames_u8.len() != expected {
            bail!(
                "stored frames hold {} bytes, expected {expected} for {} frames of {}x{}x3",
                frames_u8.len(),
                config.num_frames,
                config.size,
                config.size
            );
        }
        let frames_f32 = frames_u8.iter().map(|v| *v as f32).collect();
        Ok(PreprocessedClip::with(config, frames_u8, frames_f32))
    }

    pub fn num_frames(&self) -> usize {
        self.num_frames
    }

    pub fn size(&self) -> usize {
        self.size
    }

    /// `[T, S, S, 3]` bytes: the scaled and cropped frames rounded to nearest.
    pub fn frames_u8(&self) -> &[u8] {
        &self.frames_u8
    }

    /// `[T, S, S, 3]` unrounded values on the 0..255 scale.
    pub fn frames_f32(&self) -> &[f32] {
        &self.frames_f32
    }

    /// A line on how the frames were decoded, for the caller's progress notes: set when
    /// a video was decoded by ffmpeg instead of in-process (docs/video.md#fallback).
    pub fn note(&self) -> Option<&str> {
        self.note.as_deref()
    }

    /// The video tower's `pixel_values` for this clip: `[T, 3, S, S]`,
    /// `(v / 255 - mean[c]) / std[c]`.
    pub fn normalised(&self) -> Vec<f32> {
        let plane = self.size * self.size;
        let mut out = vec![0f32; self.num_frames * 3 * plane];
        for t in 0..self.num_frames {
            let src = &self.frames_f32[t * plane * 3..(t + 1) * plane * 3];
            for c in 0..3 {
                let dst = &mut out[(t * 3 + c) * plane..(t * 3 + c + 1) * plane];
                for (p, d) in dst.iter_mut().enumerate() {
                    *d = (src[p * 3 + c] / 255.0 - self.mean[c]) / self.std[c];
                }
            }
        }
        out
    }
}

/// Scales, crops and stores already decoded frames (all of one size). `frames` are the
/// T picked frames, in order.
pub fn preprocess_frames(frames: &[RgbFrame], config: &PreprocessConfig) -> Result<PreprocessedClip> {
    config.validate()?;
    if frames.len() != config.num_frames {
        bail!("preprocessing: got {} frames, expected {}", frames.len(), config.num_frames);
    }
    let (height, width) = (frames[0].height, frames[0].width);
    let geometry = ScaleCrop::new(height, width, config.size);
    let mut frames_f32 = Vec::with_capacity(config.num_frames * config.size * config.size * 3);
    for frame in frames {
        frames_f32.extend(scale_and_crop(&frame.rgb, height, width, &geometry));
    }
    let frames_u8 = frames_f32.iter().map(|v| v.round().clamp(0.0, 255.0) as u8).collect();
    Ok(PreprocessedClip::with(config, frames_u8, frames_f32))
}

/// Loads and preprocesses a clip: lists its frames, picks T of them with
/// `linspace(0, n - 1, T)` floored, decodes only those and checks they share one size.
/// A video's frames are picked and decoded by [`crate::video::decode_frames`].
pub fn load_clip(source: &ClipSource, config: &PreprocessConfig) -> Result<PreprocessedClip> {
    config.validate()?;
    let (frames, note) = match source {
        ClipSource::FrameDir(dir) => (decode_picked(&list_frame_dir(dir)?, config.num_frames)?, None),
        ClipSource::FrameFiles(files) => (decode_picked(files, config.num_frames)?, None),
        ClipSource::Video { path, start, end } => {
            let video = crate::video::decode_frames(path, *start, *end, config.num_frames)?;
            (video.frames, video.note)
        }
    };
    Ok(PreprocessedClip { note, ..preprocess_frames(&frames, config)? })
}

fn decode_picked(files: &[PathBuf], count: usize) -> Result<Vec<RgbFrame>> {
    if files.is_empty() {
        bail!("clip has no frame files");
    }
    let picked = linspace_indices(files.len(), count);
    let mut frames: Vec<RgbFrame> = Vec::with_capacity(count);
    for (k, &index) in picked.iter().enumerate() {
        if k > 0 && picked[k - 1] == index {
            frames.push(frames[k - 1].clone());
            continue;
        }
        let frame = decode_frame(&files[index])?;
        if let Some(first) = frames.first() {
            if (frame.height, frame.width) != (first.height, first.width) {
                bail!(
                    "frames differ in size: {} is {}x{} but {} is {}x{} (width x height)",
                    files[index].display(),
                    frame.width,
                    frame.height,
                    files[picked[0]].display(),
                    first.width,
                    first.height
                );
            }
        }
        frames.push(frame);
    }
    Ok(frames)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn write_png(path: &Path, width: u32, height: u32, value: u8) {
        image::RgbImage::from_pixel(width, height, image::Rgb([value, value / 2, 255 - value])).save(path).unwrap();
    }

    #[test]
    fn loads_a_directory_picking_frames_by_linspace() {
        let dir = tempfile::tempdir().unwrap();
        for i in 0..10u8 {
            write_png(&dir.path().join(format!("frame{i}.png")), 40, 30, i * 20);
        }
        let config = PreprocessConfig { num_frames: 8, size: 16, ..Default::default() };
        let clip = load_clip(&ClipSource::FrameDir(dir.path().to_path_buf()), &config).unwrap();
        // linspace(0, 9, 8) -> 0 1 2 3 5 6 7 9; each frame is flat so any pixel tells.
        let firsts: Vec<u8> = (0..8).map(|t| clip.frames_u8()[t * 16 * 16 * 3]).collect();
        assert_eq!(firsts, [0, 20, 40, 60, 100, 120, 140, 180]);
        let norm = clip.normalised();
        assert_eq!(norm.len(), 8 * 3 * 16 * 16);
        // frame 1, channel 2 (blue = 235), any pixel
        let expected = (235.0 / 255.0 - CLIP_MEAN[2]) / CLIP_STD[2];
        assert!((norm[(3 + 2) * 256 + 17] - expected).abs() < 1e-6);
    }

    #[test]
    fn bad_frames_give_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let config = PreprocessConfig { num_frames: 2, size: 8, ..Default::default() };
        let a = dir.path().join("a.png");
        let b = dir.path().join("b.png");
        write_png(&a, 20, 10, 0);
        write_png(&b, 21, 10, 0);
        let err = format!("{:#}", load_clip(&ClipSource::FrameFiles(vec![a.clone(), b]), &config).unwrap_err());
        assert!(err.contains("frames differ in size") && err.contains("b.png is 21x10"), "{err}");

        let corrupt = dir.path().join("c.png");
        std::fs::write(&corrupt, b"\x89PNG\r\n\x1a\nnot really").unwrap();
        let err = format!("{:#}", load_clip(&ClipSource::FrameFiles(vec![a.clone(), corrupt]), &config).unwrap_err());
        assert!(err.contains("c.png is corrupt"), "{err}");

        let text = dir.path().join("d.jpg");
        std::fs::write(&text, b"hello").unwrap();
        let err = format!("{:#}", load_clip(&ClipSource::FrameFiles(vec![text]), &config).unwrap_err());
        assert!(err.contains("d.jpg is corrupt or unsupported"), "{err}");

        let unknown = dir.path().join("e.bin");
        std::fs::write(&unknown, b"hello").unwrap();
        let err = format!("{:#}", load_clip(&ClipSource::FrameFiles(vec![unknown]), &config).unwrap_err());
        assert!(err.contains("e.bin is not a PNG, JPEG or WebP image"), "{err}");

        let missing = dir.path().join("missing.png");
        let err = format!("{:#}", load_clip(&ClipSource::FrameFiles(vec![missing]), &config).unwrap_err());
        assert!(err.contains("cannot open frame") && err.contains("missing.png"), "{err}");

        let err = format!("{:#}", load_clip(&ClipSource::FrameFiles(vec![]), &config).unwrap_err());
        assert!(err.contains("no frame files"), "{err}");

        let bad_config = PreprocessConfig { num_frames: 0, ..Default::default() };
        assert!(load_clip(&ClipSource::FrameFiles(vec![a]), &bad_config).is_err());
    }

    #[test]
    fn webp_frames_decode_and_truncated_ones_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let image = image::RgbImage::from_fn(20, 12, |x, y| image::Rgb([x as u8 * 12, y as u8 * 20, 200]));
        let webp = dir.path().join("f.webp");
        image.save_with_format(&webp, image::ImageFormat::WebP).unwrap();
        // Lossless WebP: the exact pixels come back.
        let frame = decode_frame(&webp).unwrap();
        assert_eq!((frame.width, frame.height, frame.rgb), (20, 12, image.clone().into_raw()));
        let config = PreprocessConfig { num_frames: 2, size: 8, ..Default::default() };
        let clip = load_clip(&ClipSource::FrameDir(dir.path().to_path_buf()), &config).unwrap();
        assert_eq!(clip.num_frames(), 2);

        let bytes = std::fs::read(&webp).unwrap();
        let cut = dir.path().join("cut.webp");
        std::fs::write(&cut, &bytes[..bytes.len() - 5]).unwrap();
        let err = format!("{:#}", decode_frame(&cut).unwrap_err());
        assert!(err.contains("cut.webp is corrupt or unsupported") && err.contains("RIFF"), "{err}");
    }

    #[test]
    fn stored_bytes_round_trip_and_sizes_are_checked() {
        let config = PreprocessConfig { num_frames: 1, size: 2, ..Default::default() };
        let clip = PreprocessedClip::from_u8(vec![255; 12], &config).unwrap();
        let norm = clip.normalised();
        assert!((norm[0] - (1.0 - CLIP_MEAN[0]) / CLIP_STD[0]).abs() < 1e-6);
        let err = PreprocessedClip::from_u8(vec![0; 11], &config).unwrap_err().to_string();
        assert!(err.contains("11 bytes, expected 12"), "{err}");
    }
}
