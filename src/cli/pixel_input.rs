//! `--pixels FILE | --frames DIR|FILES | --video MP4`: one video's pixels for the commands
//! that run the video tower (probe vision, probe mllm, generate).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use ragdrive_data::frames::load_clip;
use ragdrive_data::manifest::ClipSource;

use crate::gpu::GpuContext;
use crate::models::multimodal::{check_video_count, MultimodalModel, Part, VideoRows};
use crate::models::vision::VisionConfig;
use crate::weights::WeightStore;

/// Where the video's pixels come from (exactly one).
#[derive(clap::Args, Debug, Clone, Default)]
#[group(multiple = false)]
pub struct PixelInput {
    /// safetensors file with f32 `pixel_values` [frames, C, H, W] (normalised).
    #[arg(long)]
    pub pixels: Option<PathBuf>,
    /// A directory of frame images (natural name order), or the frame image files in order.
    #[arg(long, num_args = 1..)]
    pub frames: Vec<PathBuf>,
    /// An MP4 video.
    #[arg(long)]
    pub video: Option<PathBuf>,
}

impl PixelInput {
    /// Whether any of the three was given.
    pub fn is_given(&self) -> bool {
        self.pixels.is_some() || !self.frames.is_empty() || self.video.is_some()
    }

    /// The normalised pixels [frames, C, S, S], their frame count, and whether they were
    /// computed here (and so belong in the output).
    pub fn load(&self, cfg: &VisionConfig) -> Result<(Vec<f32>, usize, bool)> {
        let source = match (&self.pixels, self.frames.as_slice(), &self.video) {
            (Some(path), [], None) => {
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
                return Ok((pixels, frames, false));
            }
            (None, [dir], None) if dir.is_dir() => ClipSource::FrameDir(dir.clone()),
            (None, files, None) if !files.is_empty() => ClipSource::FrameFiles(files.to_vec()),
            (None, [], Some(video)) => ClipSource::Video { path: video.clone(), start: None, end: None },
            _ => bail!("give the video as one of --pixels FILE, --frames DIR|FILES, --video MP4"),
        };
        if cfg.num_channels != 3 {
            bail!("frame preprocessing gives RGB, but the tower expects {} channels", cfg.num_channels);
        }
        let clip = load_clip(&source, &cfg.preprocess())?;
        Ok((clip.normalised(), clip.num_frames(), true))
    }
}

/// Reads one video's pixels: (values, frames, channels, height, width).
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

/// A prompt with one video (`probe mllm`, `generate`): its parts, from `prompt` text with a
/// `<video>` marker or else from `ids` with a run of `video_token_index`, and the video's
/// projected rows on the GPU.
pub fn one_video_prompt(
    ctx: &GpuContext,
    model: &MultimodalModel,
    prompt: Option<&str>,
    ids: impl FnOnce() -> Result<Vec<u32>>,
    video: &PixelInput,
) -> Result<(Vec<Part>, Vec<VideoRows>)> {
    let parts = match prompt {
        Some(text) => model.text_parts(text, true)?,
        None => model.id_parts(&ids()?)?,
    };
    check_video_count(&parts, 1)
        .context("put `<video>` in --prompt (or a run of video_token_index in --ids) where the video goes")?;
    let (pixels, frames, _) = video.load(&model.vision.tower.cfg)?;
    if frames != model.frames_per_video() {
        bail!("the video has {frames} frames; this model takes {} per video", model.frames_per_video());
    }
    Ok((parts, model.encode_videos(ctx, &pixels, 1)?.rows))
}
