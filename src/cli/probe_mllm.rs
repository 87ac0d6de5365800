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

use super::pixel_input::{one_video_prompt, PixelInput};
use super::progress::Bars;
use super::video_budget::VideoBudgetArgs;
use super::{ids_from_args, WeightsArg};
use crate::gpu::GpuContext;
use crate::models::llama::{Sampling, Session};
use crate::models::multimodal::{positions, segments, LoadOptions, MultimodalModel};
use crate::weights::write_f32_tensors;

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
    /// Tower directory of an original Video-LLaVA model (default: the config's `mm_video_tower`).
    #[arg(long)]
    pub video_tower: Option<PathBuf>,
    /// Output safetensors file with f32 `logits` [positions, vocab].
    #[arg(long)]
    pub out: PathBuf,
    /// Weight storage on the GPU (default f32 here: probes are for parity checks).
    #[arg(long, value_enum, default_value = "f32")]
    pub weights: WeightsArg,
    #[command(flatten)]
    pub budget: VideoBudgetArgs,
}

pub fn run(args: &ProbeMllmArgs, adapter: Option<&str>) -> Result<()> {
    let ctx = GpuContext::new(adapter)?;
    let options =
        LoadOptions { progress: &Bars::loading(), ..LoadOptions::new(args.weights.into(), args.budget.budget()) };
    let model = MultimodalModel::open(&ctx, &args.model, args.video_tower.as_deref(), &options)?;
    let ids = || ids_from_args(args.ids.as_deref(), args.ids_file.as_deref());
    let (parts, videos) = one_video_prompt(&ctx, &model, args.prompt.as_deref(), ids, &args.input)?;
    let n = positions(&parts, model.rows_per_video());
    let mut session = Session::new(&ctx, &model.lm.model, n, Sampling::default())?;
    session.prefill(&segments(&parts, &videos)?)?;
    let logits = session.logits(n)?;
    let vocab = model.lm.model.cfg.vocab_size;
    write_f32_tensors(&args.out, &[("logits", vec![n, vocab], &logits)])?;
    eprintln!(
        "{n} positions ({} video rows); wrote logits [{n}, {vocab}] to {}",
        model.rows_per_video(),
        args.out.display()
    );
    Ok(())
}
