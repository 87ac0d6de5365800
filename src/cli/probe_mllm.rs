//! `ragdrive probe mllm`: logits of a Video-LLaVA model for every position of a prompt with
//! one video spliced in, for comparison with a reference.
//!
//! The prompt is `--ids` / `--ids-file` (the HF port's ids, with a run of `video_token_index`
//! where the video goes) or `--prompt` text with a `<video>` marker (original Video-LLaVA).
//! Output: f32 `logits` [positions, vocab] (positions = text tokens + the video's rows),
//! written atomically.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use ragdrive::gpu::GpuContext;
use ragdrive::pipeline::probes::mllm_logits;
use ragdrive::weights::write_f32_tensors;
use ragdrive_core::errln;

use super::args::{probe_model, VideoBudgetArgs, VideoTowerArgs, WeightsArgs};
use super::inputs::{prompt_input, PixelInput};
use super::progress::Bars;

#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("video_input").required(true).args(["pixels", "frames", "video"])))]
pub struct ProbeMllmArgs {
    /// Video-LLaVA model directory (HF `video_llava` or original layout).
    #[arg(long)]
    pub model: PathBuf,
    /// Token ids, comma-separated, with a run of `video_token_index` for the video.
    #[arg(long, conflicts_with = "prompt")]
    pub ids: Option<String>,
    /// safetensors file with an int64 tensor `ids`.
    #[arg(long, conflicts_with = "prompt")]
    pub ids_file: Option<PathBuf>,
    /// Prompt text with one `<video>` marker.
    #[arg(long)]
    pub prompt: Option<String>,
    #[command(flatten)]
    pub input: PixelInput,
    #[command(flatten)]
    pub tower: VideoTowerArgs,
    /// Output safetensors file with f32 `logits` [positions, vocab].
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub weights: WeightsArgs,
    #[command(flatten)]
    pub budget: VideoBudgetArgs,
}

pub fn run(args: &ProbeMllmArgs, adapter: Option<&str>) -> Result<()> {
    let ctx = GpuContext::new(adapter)?;
    let model = probe_model(&args.model, &args.tower, &args.weights, &args.budget);
    let prompt = prompt_input(args.prompt.as_deref(), args.ids.as_deref(), args.ids_file.as_deref())?;
    let out = mllm_logits(&ctx, &model, &prompt, &args.input.required()?, &Bars::loading())?;
    let (n, vocab) = (out.positions, out.vocab);
    write_f32_tensors(&args.out, &[("logits", vec![n, vocab], &out.logits)])?;
    errln!("{n} positions ({} video rows); wrote logits [{n}, {vocab}] to {}", out.rows_per_video, args.out.display());
    Ok(())
}
