//! `ragdrive generate`: text continuation with the language model.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use serde::Serialize;

use super::pixel_input::{one_video_prompt, PixelInput};
use super::progress::Bars;
use super::video_budget::VideoBudgetArgs;
use super::{ids_from_args, WeightsArg};
use crate::gpu::GpuContext;
use crate::models::llama::{choose_format, LanguageModel, Sampling, Session};
use crate::models::multimodal::{positions, segments, LoadOptions, MultimodalModel, Part, VideoRows};

#[derive(Debug, Args)]
pub struct GenerateArgs {
    /// Model directory (HF layout: config.json, safetensors, optional tokenizer.json; a
    /// Video-LLaVA directory when a video is given).
    #[arg(long)]
    pub model: PathBuf,
    /// Prompt text (needs tokenizer.json in the model directory); with a video, `<video>`
    /// marks where its rows go.
    #[arg(long, conflicts_with_all = ["ids", "ids_file"])]
    pub prompt: Option<String>,
    /// Prompt token ids, comma-separated; with a video, a run of the config's
    /// `video_token_index` marks where its rows go.
    #[arg(long)]
    pub ids: Option<String>,
    /// safetensors file with an int64 tensor `ids`.
    #[arg(long)]
    pub ids_file: Option<PathBuf>,
    #[arg(long, default_value_t = 64)]
    pub max_new_tokens: usize,
    /// 0 is greedy.
    #[arg(long, default_value_t = 0.0)]
    pub temperature: f32,
    #[arg(long, default_value_t = 1.0)]
    pub top_p: f32,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Context length for the KV cache (default: the model's max_position_embeddings).
    #[arg(long)]
    pub context: Option<usize>,
    /// Weight storage on the GPU (default: f16 where the adapter can unpack it).
    #[arg(long, value_enum)]
    pub weights: Option<WeightsArg>,
    /// Print one JSON object instead of streaming text.
    #[arg(long)]
    pub json: bool,
    /// One video for a Video-LLaVA model.
    #[command(flatten)]
    pub video: PixelInput,
    /// Tower directory of an original Video-LLaVA model (default: the config's `mm_video_tower`).
    #[arg(long)]
    pub video_tower: Option<std::path::PathBuf>,
    #[command(flatten)]
    pub budget: VideoBudgetArgs,
}

#[derive(Serialize)]
struct Output {
    ids: Vec<u32>,
    text: String,
    prompt_tokens: usize,
    tokens_per_s: f64,
}

/// The model with the prompt's parts and its videos on the GPU (none for a text prompt).
struct Prepared {
    lm: LanguageModel,
    parts: Vec<Part>,
    videos: Vec<VideoRows>,
    rows_per_video: usize,
}

fn prepare(args: &GenerateArgs, ctx: &GpuContext) -> Result<Prepared> {
    let format = choose_format(ctx, args.weights.map(Into::into));
    eprintln!("{}; weights {format:?}", ctx.describe());
    if !args.video.is_given() {
        let lm = LanguageModel::open(ctx, &args.model, format, &Bars::loading())?;
        let ids = match &args.prompt {
            Some(text) => lm.encode(text, true)?,
            None => ids_from_args(args.ids.as_deref(), args.ids_file.as_deref())?,
        };
        return Ok(Prepared { lm, parts: vec![Part::Tokens(ids)], videos: Vec::new(), rows_per_video: 0 });
    }
    let options = LoadOptions { progress: &Bars::loading(), ..LoadOptions::new(format, args.budget.budget()) };
    let model = MultimodalModel::open(ctx, &args.model, args.video_tower.as_deref(), &options)?;
    let ids = || ids_from_args(args.ids.as_deref(), args.ids_file.as_deref());
    let (parts, videos) = one_video_prompt(ctx, &model, args.prompt.as_deref(), ids, &args.video)?;
    let rows_per_video = model.rows_per_video();
    Ok(Prepared { lm: model.lm, parts, videos, rows_per_video })
}

pub fn run(args: &GenerateArgs, adapter: Option<&str>) -> Result<()> {
    let ctx = GpuContext::new(adapter)?;
    let Prepared { lm, parts, videos, rows_per_video } = prepare(args, &ctx)?;
    let prompt_positions = positions(&parts, rows_per_video);
    let context = args.context.unwrap_or(lm.model.cfg.max_position_embeddings);
    let sampling = Sampling { temperature: args.temperature, top_p: args.top_p, seed: args.seed };
    let mut session = Session::new(&ctx, &lm.model, context, sampling)?;
    session.prefill(&segments(&parts, &videos)?)?;
    let has_tokenizer = lm.tokenizer.is_some();
    // Stop on an EOS id or on the text `</s>` appearing in the decoded continuation.
    let stop = |ids: &[u32]| has_tokenizer && lm.decode(ids).map(|t| t.contains("</s>")).unwrap_or(false);
    let start = Instant::now();
    let ids = session.generate(args.max_new_tokens, &lm.eos_ids, &stop, &mut |_| {})?;
    let seconds = start.elapsed().as_secs_f64();
    let text = if has_tokenizer { lm.decode(&ids)? } else { String::new() };
    let tokens_per_s = ids.len() as f64 / seconds.max(1e-9);
    if args.json {
        println!("{}", serde_json::to_string(&Output { ids, text, prompt_tokens: prompt_positions, tokens_per_s })?);
    } else {
        if has_tokenizer {
            println!("{text}");
        } else {
            println!("{}", ids.iter().map(u32::to_string).collect::<Vec<_>>().join(","));
        }
        eprintln!("{prompt_positions} prompt positions, {} generated, {tokens_per_s:.1} tokens/s", ids.len());
    }
    Ok(())
}
