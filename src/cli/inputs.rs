//! Flag groups that name an input: one video's pixels (`--pixels | --frames | --video`),
//! an RA-ICL query (`--clip`, or `--video` / `--frames` with `--signals`), and prompt ids
//! (`--ids`, `--ids-file`).

use std::path::{Path, PathBuf};

use anyhow::{bail, Result};
use clap::Args;
use ragdrive::pipeline::query_source::{QueryFrames, QuerySource};
use ragdrive::pipeline::video_input::{PromptInput, VideoInput};
use ragdrive::weights::WeightStore;

/// Where one video's pixels come from (exactly one): for the commands that run the video
/// tower (probe vision, probe mllm, generate).
#[derive(Args, Debug, Clone)]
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
    /// The video given, if any.
    pub fn video_input(&self) -> Option<VideoInput> {
        match (&self.pixels, self.frames.as_slice(), &self.video) {
            (Some(path), _, _) => Some(VideoInput::Pixels(path.clone())),
            (None, [], None) => None,
            (None, [], Some(video)) => Some(VideoInput::Video(video.clone())),
            (None, frames, _) => Some(VideoInput::Frames(frames.to_vec())),
        }
    }

    /// The video, required.
    pub fn required(&self) -> Result<VideoInput> {
        match self.video_input() {
            Some(v) => Ok(v),
            None => bail!("give the video as one of --pixels FILE, --frames DIR|FILES, --video MP4"),
        }
    }
}

/// The query of `ragdrive infer` / `prompt`.
#[derive(Args, Debug, Clone)]
pub struct QueryArgs {
    /// The query clip: one manifest line as a JSON file (paths relative to it).
    #[arg(long, conflicts_with_all = ["video", "frames"])]
    pub clip: Option<PathBuf>,
    /// The query as a video file (with --signals).
    #[arg(long, requires = "signals")]
    pub video: Option<PathBuf>,
    /// Start time in seconds within --video.
    #[arg(long, requires = "video")]
    pub start: Option<f64>,
    /// End time in seconds within --video.
    #[arg(long, requires = "video")]
    pub end: Option<f64>,
    /// The query as a directory of frames or the frame files in order (with --signals).
    #[arg(long, num_args = 1.., requires = "signals", conflicts_with = "video")]
    pub frames: Vec<PathBuf>,
    /// JSON object {"speed", "curvature", "acceleration", "course"}, 8 values each (the 8th
    /// is the ground truth for the control answer) or 7 (the observed values only).
    #[arg(long)]
    pub signals: Option<PathBuf>,
}

impl QueryArgs {
    pub fn source(&self) -> Result<QuerySource> {
        if let Some(path) = &self.clip {
            return Ok(QuerySource::Clip(path.clone()));
        }
        let Some(signals) = self.signals.clone() else {
            bail!("give the query as --clip CLIP.json, or --video / --frames with --signals S.json");
        };
        let frames = match (&self.video, self.frames.is_empty()) {
            (Some(path), _) => QueryFrames::Video { path: path.clone(), start: self.start, end: self.end },
            (None, false) => QueryFrames::Files(self.frames.clone()),
            (None, true) => bail!("--signals needs the query's --video or --frames"),
        };
        Ok(QuerySource::Frames { frames, signals })
    }
}

/// Parses `--ids 1,2,3`.
fn parse_ids(text: &str) -> Result<Vec<u32>> {
    text.split(',')
        .map(|t| t.trim())
        .filter(|t| !t.is_empty())
        .map(|t| t.parse::<u32>().map_err(|_| anyhow::anyhow!("`{t}` in --ids is not a token id")))
        .collect()
}

/// Reads the int64 (or int32) tensor `ids` of a safetensors file (`--ids-file`).
fn read_ids_file(path: &Path) -> Result<Vec<u32>> {
    let store = WeightStore::open_files(&[path.to_path_buf()])?;
    let (values, _) = store.ints("ids")?;
    values
        .into_iter()
        .map(|v| u32::try_from(v).map_err(|_| anyhow::anyhow!("{}: id {v} is not a valid token id", path.display())))
        .collect()
}

/// The prompt ids from exactly one of --ids / --ids-file.
pub fn prompt_ids(ids: Option<&str>, ids_file: Option<&Path>) -> Result<Vec<u32>> {
    let out = match (ids, ids_file) {
        (Some(t), None) => parse_ids(t)?,
        (None, Some(p)) => read_ids_file(p)?,
        _ => bail!("give exactly one of --prompt, --ids, --ids-file"),
    };
    if out.is_empty() {
        bail!("the prompt has no tokens");
    }
    Ok(out)
}

/// The prompt from exactly one of --prompt / --ids / --ids-file.
pub fn prompt_input(prompt: Option<&str>, ids: Option<&str>, ids_file: Option<&Path>) -> Result<PromptInput> {
    match prompt {
        Some(text) => Ok(PromptInput::Text(text.to_string())),
        None => Ok(PromptInput::Ids(prompt_ids(ids, ids_file)?)),
    }
}
