//! `ragdrive generate`: text continuation with the language model.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use ragdrive::gpu::GpuContext;
use ragdrive::models::llama::Sampling;
use ragdrive::pipeline::generate::{generate, GenerateOptions, Streamed};
use ragdrive_core::{errln, out, outln};
use serde::Serialize;

use super::args::{VideoBudgetArgs, VideoTowerArgs, WeightsArgs};
use super::inputs::{prompt_input, PixelInput};
use super::progress::Bars;
use super::values::{at_least_one, temperature, top_p};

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
    /// Most tokens to generate (the continuation also stops at the end of the context).
    #[arg(long, default_value_t = 64, value_parser = at_least_one)]
    pub max_new_tokens: usize,
    /// 0 is greedy.
    #[arg(long, default_value_t = 0.0, value_parser = temperature)]
    pub temperature: f32,
    #[arg(long, default_value_t = 1.0, value_parser = top_p)]
    pub top_p: f32,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Context length for the KV cache (default: the model's max_position_embeddings).
    #[arg(long)]
    pub context: Option<usize>,
    #[command(flatten)]
    pub weights: WeightsArgs,
    /// Print one JSON object at the end instead of streaming the text as it decodes.
    #[arg(long)]
    pub json: bool,
    /// One video for a Video-LLaVA model.
    #[command(flatten)]
    pub video: PixelInput,
    #[command(flatten)]
    pub tower: VideoTowerArgs,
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

pub fn run(args: &GenerateArgs, adapter: Option<&str>) -> Result<()> {
    let ctx = GpuContext::new(adapter)?;
    let options = GenerateOptions {
        model: args.model.clone(),
        video_tower: args.tower.video_tower.clone(),
        weights: args.weights.format(),
        budget: args.budget.budget(),
        prompt: prompt_input(args.prompt.as_deref(), args.ids.as_deref(), args.ids_file.as_deref())?,
        video: args.video.video_input(),
        max_new_tokens: args.max_new_tokens,
        sampling: Sampling { temperature: args.temperature, top_p: args.top_p, seed: args.seed },
        context: args.context,
    };
    // Streamed text, or the ids comma-separated for a model without a tokenizer.
    let mut first = true;
    let mut stream = |piece: Streamed| {
        match piece {
            Streamed::Text(text) => out!("{text}"),
            Streamed::Id(id) => out!("{}{id}", if first { "" } else { "," }),
        }
        first = false;
        out::flush_stdout();
    };
    let mut silent = |_: Streamed| {};
    let on_stream: &mut dyn FnMut(Streamed) = if args.json { &mut silent } else { &mut stream };
    let generated = generate(&ctx, &options, &Bars::loading(), on_stream)?;
    errln!("{}; weights {:?}", ctx.describe(), generated.weights);
    if args.json {
        let text = generated.text.unwrap_or_default();
        let json = Output {
            ids: generated.ids,
            text,
            prompt_tokens: generated.prompt_positions,
            tokens_per_s: generated.tokens_per_s,
        };
        outln!("{}", serde_json::to_string(&json)?);
    } else {
        outln!();
        errln!(
            "{} prompt positions, {} generated, {:.1} tokens/s",
            generated.prompt_positions,
            generated.ids.len(),
            generated.tokens_per_s
        );
    }
    if let Some(context) = generated.context_full {
        errln!("stopped at the context of {context} positions; --context N raises it");
    }
    Ok(())
}
