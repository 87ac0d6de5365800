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
    /// `Some(context)` when the continuation stopped because the KV cache of `context`
    /// positions was full (before an end of text or `max_new_tokens`).
    pub context_full: Option<usize>,
}

/// The continuation as [`generate`] hands it out while it decodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Streamed<'a> {
    /// Text that extends what was handed out before (the decoded continuation's new
    /// complete characters; never empty).
    Text(&'a str),
    /// The next id, for a model without a tokenizer.
    Id(u32),
}

/// The decoded continuation as far as it has been handed out. Each decoding of the ids so
/// far extends it by its new characters; a byte-level tokenizer can split a character over
/// tokens, and until its last byte arrives the decoding ends in U+FFFD, which is held back.
#[derive(Default)]
struct ShownText {
    shown: String,
}

impl ShownText {
    /// What `decoded` adds to the text shown, up to an unfinished character at its end.
    fn extend<'a>(&mut self, decoded: &'a str) -> &'a str {
        self.take(decoded.trim_end_matches(char::REPLACEMENT_CHARACTER))
    }

    /// What `decoded` adds to the text shown, all of it (the final decoding). Nothing if it
    /// does not start with the text shown.
    fn take<'a>(&mut self, decoded: &'a str) -> &'a str {
        let new = decoded.strip_prefix(self.shown.as_str()).unwrap_or("");
        self.shown.push_str(new);
        new
    }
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
    let mut model = MultimodalModel::open(ctx, &options.model, options.video_tower.as_deref(), &load)?;
    let (parts, videos) = one_video_prompt(ctx, &mut model, &options.prompt, video)?;
    let rows_per_video = model.rows_per_video();
    Ok(Prepared { lm: model.lm, parts, videos, rows_per_video })
}

/// Continues the prompt; stops at an EOS id, at the text `</s>` in the decoded
/// continuation, after `max_new_tokens`, or when the context is full. `on_stream` receives
/// the continuation as it decodes; `progress` receives the model's loading.
pub fn generate(
    ctx: &GpuContext,
    options: &GenerateOptions,
    progress: &dyn Progress,
    on_stream: &mut dyn FnMut(Streamed),
) -> Result<Generated> {
    let weights = choose_format(ctx, options.weights);
    let Prepared { lm, parts, videos, rows_per_video } = prepare(ctx, options, weights, progress)?;
    let prompt_positions = positions(&parts, rows_per_video);
    let context = options.context.unwrap_or(lm.model.cfg.max_position_embeddings);
    let mut session = Session::new(ctx, &lm.model, context, options.sampling.clone())?;
    session.prefill(&segments(&parts, &videos)?)?;
    // Each generated token takes one position of the cache.
    let room = context - session.len();
    let max_new = options.max_new_tokens.min(room);
    let has_tokenizer = lm.tokenizer.is_some();
    let stop = |ids: &[u32]| has_tokenizer && lm.decode(ids).map(|t| t.contains("</s>")).unwrap_or(false);
    let (mut so_far, mut shown) = (Vec::new(), ShownText::default());
    let start = Instant::now();
    let ids = session.generate(max_new, &lm.eos_ids, &stop, &mut |id| {
        if !has_tokenizer {
            on_stream(Streamed::Id(id));
            return;
        }
        so_far.push(id);
        // A failed decoding shows nothing here; the final one below reports it.
        if let Ok(text) = lm.decode(&so_far) {
            let new = shown.extend(&text);
            if !new.is_empty() {
                on_stream(Streamed::Text(new));
            }
        }
    })?;
    let seconds = start.elapsed().as_secs_f64();
    let text = if has_tokenizer { Some(lm.decode(&ids)?) } else { None };
    if let Some(rest) = text.as_deref().map(|text| shown.take(text)).filter(|rest| !rest.is_empty()) {
        on_stream(Streamed::Text(rest));
    }
    let ended = ids.last().is_some_and(|id| lm.eos_ids.contains(id)) || stop(&ids);
    let context_full = (ids.len() == room && room < options.max_new_tokens && !ended).then_some(context);
    let tokens_per_s = ids.len() as f64 / seconds.max(1e-9);
    Ok(Generated { ids, text, prompt_positions, tokens_per_s, weights, context_full })
}

#[cfg(test)]
mod tests {
    use super::ShownText;

    #[test]
    fn shown_text_holds_back_an_unfinished_character_until_it_completes() {
        let mut shown = ShownText::default();
        // "é" as two byte tokens: the first decodes to U+FFFD.
        let pieces: Vec<&str> = ["a", "a\u{FFFD}", "aé", "aé b"].iter().map(|d| shown.extend(d)).collect();
        assert_eq!(pieces, ["a", "", "é", " b"]);
        assert_eq!(shown.take("aé b\u{FFFD}"), "\u{FFFD}", "the final decoding shows what never completed");
        assert_eq!(shown.take("something else"), "", "a decoding that drops the text shown adds nothing");
    }
}
