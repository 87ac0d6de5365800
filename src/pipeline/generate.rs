//! Text continuation with the language model (`ragdrive generate`), optionally with one
//! video spliced into the prompt of a Video-LLaVA model.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;

use super::video_input::{one_video_prompt, PromptInput, VideoInput};
use crate::gpu::{GpuContext, WeightFormat};
use crate::models::llama::{choose_format, LanguageModel, Sampling, Session};
use crate::models::multimodal::{positions, segments, LoadOptions, MultimodalModel, Part, VideoRows};
use crate::models::video_features::VideoTokenBudget;
use crate::progress::Progress;

#[derive(Debug, Clone)]
pub struct GenerateOptions {
    /// Model directory (a Video-LLaVA directory when `video` is given).
    pub model: PathBuf,
    /// Tower directory of an original Video-LLaVA model (default: the config's `mm_video_tower`).
    pub video_tower: Option<PathBuf>,
    /// Weight storage (default: f16 where the adapter can unpack it).
    pub weights: Option<WeightFormat>,
    pub budget: VideoTokenBudget,
    pub prompt: PromptInput,
    pub video: Option<VideoInput>,
    pub max_new_tokens: usize,
    pub sampling: Sampling,
    /// KV-cache positions (default: the model's max_position_embeddings).
    pub context: Option<usize>,
}

/// What [`generate`] gives.
pub struct Generated {
    pub ids: Vec<u32>,
    /// The decoded continuation (`None` without a tokenizer).
    pub text: Option<String>,
    pub prompt_positions: usize,
    pub tokens_per_s: f64,
    pub weights: WeightFormat,
}

/// The model with the prompt's parts and its videos on the GPU (none for a text prompt).
struct Prepared {
    lm: LanguageModel,
    parts: Vec<Part>,
    videos: Vec<VideoRows>,
    rows_per_video: usize,
}

fn prepare(
    ctx: &GpuContext,
    options: &GenerateOptions,
    format: WeightFormat,
    progress: &dyn Progress,
) -> Result<Prepared> {
    let Some(video) = &options.video else {
        let lm = LanguageModel::open(ctx, &options.model, format, progress)?;
        let ids = match &options.prompt {
            PromptInput::Text(text) => lm.encode(text, true)?,
            PromptInput::Ids(ids) => ids.clone(),
        };
        return Ok(Prepared { lm, parts: vec![Part::Tokens(ids)], videos: Vec::new(), rows_per_video: 0 });
    };
    let load = LoadOptions { progress, ..LoadOptions::new(format, options.budget) };
    let model = MultimodalModel::open(ctx, &options.model, options.video_tower.as_deref(), &load)?;
    let (parts, videos) = one_video_prompt(ctx, &model, &options.prompt, video)?;
    let rows_per_video = model.rows_per_video();
    Ok(Prepared { lm: model.lm, parts, videos, rows_per_video })
}

/// Continues the prompt; stops at an EOS id, at the text `</s>` in the decoded
/// continuation, or after `max_new_tokens`; `progress` receives the model's loading.
pub fn generate(ctx: &GpuContext, options: &GenerateOptions, progress: &dyn Progress) -> Result<Generated> {
    let weights = choose_format(ctx, options.weights);
    let Prepared { lm, parts, videos, rows_per_video } = prepare(ctx, options, weights, progress)?;
    let prompt_positions = positions(&parts, rows_per_video);
    let context = options.context.unwrap_or(lm.model.cfg.max_position_embeddings);
    let mut session = Session::new(ctx, &lm.model, context, options.sampling.clone())?;
    session.prefill(&segments(&parts, &videos)?)?;
    let has_tokenizer = lm.tokenizer.is_some();
    let stop = |ids: &[u32]| has_tokenizer && lm.decode(ids).map(|t| t.contains("</s>")).unwrap_or(false);
    let start = Instant::now();
    let ids = session.generate(options.max_new_tokens, &lm.eos_ids, &stop, &mut |_| {})?;
    let seconds = start.elapsed().as_secs_f64();
    let text = if has_tokenizer { Some(lm.decode(&ids)?) } else { None };
    let tokens_per_s = ids.len() as f64 / seconds.max(1e-9);
    Ok(Generated { ids, text, prompt_positions, tokens_per_s, weights })
}
