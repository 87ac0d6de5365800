//! One video's pixels and a prompt with one video, for the commands that run the video
//! tower on a given video (`probe vision`, `probe mllm`, `generate`).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use ragdrive_data::frames::load_clip;
use ragdrive_data::manifest::ClipSource;

use crate::gpu::GpuContext;
use crate::models::multimodal::{check_video_count, MultimodalModel, Part, VideoRows};
use crate::models::vision::VisionConfig;
use crate::weights::WeightStore;

/// Where a video's pixels come from.
#[derive(Debug, Clone)]
pub enum VideoInput {
    /// A safetensors file with f32 `pixel_values` [frames, C, H, W] (or
    /// `pixel_values_videos` [1, frames, C, H, W], as HF's processor names it), normalised.
    Pixels(PathBuf),
    /// A directory of frame images (natural name order), or the frame image files in order.
    Frames(Vec<PathBuf>),
    /// A video file.
    Video(PathBuf),
}

/// A video's normalised pixels [frames, C, S, S].
pub struct VideoPixels {
    pub pixels: Vec<f32>,
    pub frames: usize,
    /// Computed here from frames or a video (rather than read as given).
    pub preprocessed: bool,
    /// How a video was decoded, when worth telling (by ffmpeg instead of in-process).
    pub note: Option<String>,
}

impl VideoInput {
    /// The pixels for a tower of `cfg`: as given (checked against the tower's geometry), or
    /// preprocessed for it (`VisionConfig::preprocess`).
    pub fn load(&self, cfg: &VisionConfig) -> Result<VideoPixels> {
        let source = match self {
            VideoInput::Pixels(path) => {
                let (pixels, [frames, channels, height, width]) = read_pixels(path)?;
                if (channels, height, width) != (cfg.num_channels, cfg.image_size, cfg.image_size) {
                    bail!(
                        "{}: frames are {channels} x {height} x {width}, the tower expects {} x {} x {}",
                        path.display(),
                        cfg.num_channels,
                        cfg.image_size,
                        cfg.image_size
                    );
                }
                return Ok(VideoPixels { pixels, frames, preprocessed: false, note: None });
            }
            VideoInput::Frames(files) => match files.as_slice() {
                [] => bail!("no frames given"),
                [dir] if dir.is_dir() => ClipSource::FrameDir(dir.clone()),
                files => ClipSource::FrameFiles(files.to_vec()),
            },
            VideoInput::Video(path) => ClipSource::Video { path: path.clone(), start: None, end: None },
        };
        cfg.check_rgb()?;
        let clip = load_clip(&source, &cfg.preprocess())?;
        let note = clip.note().map(str::to_string);
        Ok(VideoPixels { pixels: clip.normalised(), frames: clip.num_frames(), preprocessed: true, note })
    }
}

/// Reads one video's pixels: (values, [frames, channels, height, width]).
fn read_pixels(path: &Path) -> Result<(Vec<f32>, [usize; 4])> {
    let store = WeightStore::open_files(&[path.to_path_buf()])?;
    let name = ["pixel_values", "pixel_values_videos"]
        .into_iter()
        .find(|n| store.contains(n))
        .with_context(|| format!("{}: no `pixel_values` tensor", path.display()))?;
    let shape = store.shape(name).expect("present tensor has a shape");
    let dims: [usize; 4] = match shape.as_slice() {
        [f, c, h, w] => [*f, *c, *h, *w],
        [1, f, c, h, w] => [*f, *c, *h, *w],
        other => bail!("{}: `{name}` has shape {other:?}; expected [frames, C, H, W] (one video)", path.display()),
    };
    Ok((store.f32(name, &shape)?, dims))
}

/// A prompt: text (tokenized by the model, `<video>` marking a video) or token ids (a run
/// of the config's `video_token_index` marking a video).
#[derive(Debug, Clone)]
pub enum PromptInput {
    Text(String),
    Ids(Vec<u32>),
}

/// A prompt with one video: its parts and the video's projected rows on the GPU.
pub fn one_video_prompt(
    ctx: &GpuContext,
    model: &mut MultimodalModel,
    prompt: &PromptInput,
    video: &VideoInput,
) -> Result<(Vec<Part>, Vec<VideoRows>)> {
    let parts = match prompt {
        PromptInput::Text(text) => model.text_parts(text, true)?,
        PromptInput::Ids(ids) => model.id_parts(ids)?,
    };
    check_video_count(&parts, 1)
        .context("put `<video>` in --prompt (or a run of video_token_index in --ids) where the video goes")?;
    let input = video.load(&model.vision.tower.cfg)?;
    if input.frames != model.frames_per_video() {
        bail!("the video has {} frames; this model takes {} per video", input.frames, model.frames_per_video());
    }
    Ok((parts, model.encode_videos(ctx, &input.pixels, 1)?.rows))
}
