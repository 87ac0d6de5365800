//! The RA-ICL scheduler: one query from its frames and signals to the three answers
//! (RAG-Driver's prompt and turns: docs/prompt.md).
//!
//! Steps and GPU submits of one query:
//! 1. the query's frames through the video tower, the video-token budget and the projector
//!    in one submit; the projected rows stay on the GPU, only the pooled embedding is read
//!    back;
//! 2. retrieval: the hybrid key (retriever MLP, one submit) and exact cosine top-k over the
//!    memory (one submit), the query's own entry excluded when it is in the memory;
//! 3. the retrieved examples' videos from the memory's cache of encoded videos (uploaded),
//!    else from their stored frames, all uncached examples in one forward, their rows read
//!    back once for the cache;
//! 4. the prompt `Conversation::turn_prefix(0)` split at `<video>` (examples' videos, then
//!    the query's), prefilled in one submit; the action decoded greedily (one submit per
//!    token, only the id read back);
//! 5. turns 2 and 3 append `USER: {q} ASSISTANT:` after the generated `</s>` that is
//!    already in the KV cache ([`TurnMode::KvCache`]), so the cache holds exactly the
//!    training layout `... ASSISTANT: {a1}</s>USER: {q2} ASSISTANT: ...`.
//!    [`TurnMode::Recompute`] instead re-encodes everything from position 0 for each turn
//!    (as RAG-Driver's evaluation did); it exists to check that both give the same tokens.
//!
//! Stage times are wall-clock times of each step including its read-back (each step ends
//! with one), so they are what a user waits for, and, where the adapter offers timestamp
//! queries, the GPU compute time of the same step (`Timings::gpu`).

use std::time::Instant;

use anyhow::{bail, Context, Result};
use ragdrive_core::signals::Signals;
use ragdrive_data::frames::{load_clip, PreprocessConfig, PreprocessedClip};
use ragdrive_data::manifest::Clip;
use ragdrive_data::prompt::{Conversation, IclExample, QUESTIONS};
use ragdrive_memory::{Memory, VideoCache};
use serde::{Deserialize, Serialize};

use crate::gpu::GpuContext;
use crate::models::llama::{Sampling, Segment, Session};
use crate::models::multimodal::{positions, segments, MultimodalModel, Part, VideoRows};
use crate::models::retriever::Retriever;
use crate::retrieval::{retrieval_input, MemoryIndex, RetrievalKey};

/// How turns 2 and 3 are run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TurnMode {
    /// Append each new question to the KV cache of the previous turns.
    #[default]
    KvCache,
    /// Re-encode the whole conversation from position 0 for every turn.
    Recompute,
}

#[derive(Clone, Debug)]
pub struct Options {
    /// Retrieved examples (0 = the base model without retrieval).
    pub k: usize,
    pub max_new_tokens: usize,
    pub turn_mode: TurnMode,
}

impl Default for Options {
    fn default() -> Self {
        Self { k: 2, max_new_tokens: 64, turn_mode: TurnMode::KvCache }
    }
}

/// The memory side of RA-ICL: the database, its GPU index and the query-key encoder.
pub struct Retrieval<'a> {
    pub memory: &'a Memory,
    pub index: MemoryIndex,
    /// Needed for the hybrid key.
    pub retriever: Option<&'a Retriever>,
}

impl<'a> Retrieval<'a> {
    /// Uploads the memory's keys of kind `key`; the hybrid key needs the retriever the
    /// memory was embedded with.
    pub fn new(
        ctx: &GpuContext,
        memory: &'a Memory,
        key: RetrievalKey,
        retriever: Option<&'a Retriever>,
    ) -> Result<Self> {
        if key == RetrievalKey::Hybrid && retriever.is_none() {
            bail!("hybrid retrieval needs the retriever the memory was embedded with");
        }
        Ok(Self { memory, index: MemoryIndex::new(ctx, memory, key)?, retriever })
    }
}

/// A query: an id (to exclude it from its own retrieval), frames and signals.
pub struct Query {
    pub id: Option<String>,
    pub frames: PreprocessedClip,
    pub signals: Signals,
    /// Seconds reading and preprocessing the frames took (the inference's first stage).
    pub load_s: f64,
}

impl Query {
    /// Loads a manifest clip's frames with the model's preprocessing.
    pub fn from_clip(model: &MultimodalModel, clip: &Clip) -> Result<Self> {
        Self::load(clip, &model.preprocess())
    }

    /// Loads a manifest clip's frames with `preprocess` (a model's, see
    /// [`MultimodalModel::preprocess`]).
    pub fn load(clip: &Clip, preprocess: &PreprocessConfig) -> Result<Self> {
        let start = Instant::now();
        let frames = load_clip(&clip.source, preprocess).with_context(|| format!("clip {:?}", clip.id))?;
        Ok(Self { id: Some(clip.id.clone()), frames, signals: clip.signals, load_s: start.elapsed().as_secs_f64() })
    }
}

/// One retrieved example as the prompt uses it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Example {
    /// Entry index in the memory.
    pub index: usize,
    pub id: String,
    pub similarity: f32,
    pub action: String,
    pub justification: String,
    /// Not in results files (read back as zeros: the prompt is not rebuilt from them).
    #[serde(skip)]
    pub signals: Signals,
    /// Whether its video came from the cache of encoded videos.
    pub cached: bool,
    /// Why its freshly encoded video could not be cached (derived data: it only costs time
    /// next query), for the caller to show.
    #[serde(skip)]
    pub cache_note: Option<String>,
}

/// One question and its answer.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Turn {
    pub question: String,
    pub answer: String,
    /// Generated ids, closed by EOS (appended by the scheduler when the answer was cut).
    pub ids: Vec<u32>,
    /// The answer reached its token budget (`--max-new-tokens`, or its share of the
    /// context) before the model ended it.
    pub truncated: bool,
    /// Positions encoded before this turn's decoding (prompt + earlier turns).
    pub context_before: usize,
    pub prefill_s: f64,
    pub decode_s: f64,
}

/// GPU compute seconds per stage, from timestamp queries (see `gpu::timer`).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct GpuTimings {
    pub query_video_s: f64,
    pub retrieval_s: f64,
    pub example_videos_s: f64,
    pub prefill_s: f64,
    pub decode_s: f64,
}

/// Wall-clock seconds per stage, and GPU seconds where the adapter offers timestamps.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Timings {
    pub preprocess_s: f64,
    pub query_video_s: f64,
    pub retrieval_s: f64,
    pub example_videos_s: f64,
    pub prefill_s: f64,
    pub decode_s: f64,
    pub generated_tokens: usize,
    pub decode_tokens_per_s: f64,
    pub total_s: f64,
    pub gpu: Option<GpuTimings>,
}

/// Adds the GPU seconds since the last lap to the field `pick` chooses.
fn gpu_lap(ctx: &GpuContext, timings: &mut Timings, pick: fn(&mut GpuTimings) -> &mut f64) -> Result<()> {
    if let Some(seconds) = ctx.take_gpu_seconds()? {
        *pick(timings.gpu.get_or_insert_with(Default::default)) += seconds;
    }
    Ok(())
}

/// Token counts of the first prompt, per part.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PromptStats {
    pub text_tokens: usize,
    pub videos: usize,
    pub rows_per_video: usize,
    pub positions: usize,
    pub context: usize,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Inference {
    pub id: Option<String>,
    pub examples: Vec<Example>,
    pub action: String,
    pub justification: String,
    pub control: String,
    /// Parsed from `control` (`None` if it does not parse).
    pub speed: Option<f64>,
    pub course: Option<f64>,
    pub turns: Vec<Turn>,
    pub prompt: PromptStats,
    pub turn_mode: TurnMode,
    pub timings: Timings,
}

/// The first prompt of a query: its conversation, parts and the videos in marker order.
pub struct PreparedPrompt {
    pub conversation: Conversation,
    pub examples: Vec<Example>,
    pub parts: Vec<Part>,
    /// Projected rows per video on the GPU, in the prompt's order (examples, then the query).
    pub videos: Vec<VideoRows>,
    pub stats: PromptStats,
}

pub struct Scheduler<'a> {
    pub ctx: &'a GpuContext,
    pub model: &'a MultimodalModel,
    pub retrieval: Option<Retrieval<'a>>,
    pub options: Options,
    /// KV-cache positions (the model's max_position_embeddings unless set).
    pub context: usize,
}

impl<'a> Scheduler<'a> {
    pub fn new(
        ctx: &'a GpuContext,
        model: &'a MultimodalModel,
        retrieval: Option<Retrieval<'a>>,
        options: Options,
        context: Option<usize>,
    ) -> Result<Self> {
        if options.k > 0 && retrieval.is_none() {
            bail!("k = {} examples need a memory (or pass --no-retrieval)", options.k);
        }
        if let Some(r) = &retrieval {
            if options.k > r.memory.len() {
                bail!("k = {} examples but the memory holds {} entries", options.k, r.memory.len());
            }
        }
        let context = context.unwrap_or(model.lm.model.cfg.max_position_embeddings);
        ctx.set_gpu_timing(true);
        Ok(Self { ctx, model, retrieval, options, context })
    }

    /// Steps 1-3 and the prompt: everything before the LLM runs. Adds to `timings`.
    pub fn prepare(&self, query: &Query, timings: &mut Timings) -> Result<PreparedPrompt> {
        let model = self.model;
        let start = Instant::now();
        self.ctx.take_gpu_seconds()?;
        let encoded = model.encode_videos(self.ctx, &query.frames.normalised(), 1)?;
        timings.query_video_s += start.elapsed().as_secs_f64();
        gpu_lap(self.ctx, timings, |g| &mut g.query_video_s)?;

        let mut examples = Vec::new();
        let mut videos = Vec::new();
        if self.options.k > 0 {
            let retrieval = self.retrieval.as_ref().expect("checked in new");
            let start = Instant::now();
            examples = self.retrieve(retrieval, query, &encoded.pooled)?;
            timings.retrieval_s += start.elapsed().as_secs_f64();
            gpu_lap(self.ctx, timings, |g| &mut g.retrieval_s)?;
            let start = Instant::now();
            videos = self.example_videos(retrieval.memory, &mut examples)?;
            timings.example_videos_s += start.elapsed().as_secs_f64();
            gpu_lap(self.ctx, timings, |g| &mut g.example_videos_s)?;
        }
        videos.extend(encoded.rows);

        let icl: Vec<IclExample> = examples
            .iter()
            .map(|e| IclExample { signals: &e.signals, action: &e.action, justification: &e.justification })
            .collect();
        let conversation = Conversation::try_new(&query.signals, &icl).map_err(|e| {
            anyhow::anyhow!(
                "memory {}: entry {:?}, field `{}` {}",
                self.retrieval.as_ref().map_or(String::new(), |r| r.memory.dir().display().to_string()),
                examples[e.example].id,
                e.field,
                e.problem
            )
        })?;
        let parts = model.text_parts(&conversation.turn_prefix(0), true)?;
        let rows = model.rows_per_video();
        let positions = positions(&parts, rows);
        let stats = PromptStats {
            text_tokens: positions - videos.len() * rows,
            videos: videos.len(),
            rows_per_video: rows,
            positions,
            context: self.context,
        };
        Ok(PreparedPrompt { conversation, examples, parts, videos, stats })
    }

    /// The top-k entries for the query's key, without the query's own entry.
    fn retrieve(&self, retrieval: &Retrieval, query: &Query, pooled: &[f32]) -> Result<Vec<Example>> {
        let memory = retrieval.memory;
        let input = retrieval_input(pooled, &query.signals);
        let key = retrieval.index.query_keys(self.ctx, retrieval.retriever, &input)?;
        let exclude: Vec<usize> = query.id.as_deref().and_then(|id| memory.find_id(id)).into_iter().collect();
        if memory.len() - exclude.len() < self.options.k {
            bail!(
                "k = {} examples but the memory holds only {} entries besides the query",
                self.options.k,
                memory.len() - exclude.len()
            );
        }
        let hits = retrieval.index.search(self.ctx, &key, self.options.k, &exclude)?;
        Ok(hits
            .into_iter()
            .map(|hit| {
                let r = memory.record(hit.index);
                Example {
                    index: hit.index,
                    id: r.id.clone(),
                    similarity: hit.score,
                    action: r.action.clone(),
                    justification: r.justification.clone(),
                    signals: r.signals,
                    cached: false,
                    cache_note: None,
                }
            })
            .collect())
    }

    /// The examples' projected rows on the GPU: from the memory's cache, else encoded from
    /// their stored frames (all missing ones in one forward) and put into the cache.
    fn example_videos(&self, memory: &Memory, examples: &mut [Example]) -> Result<Vec<VideoRows>> {
        let model = self.model;
        let cache = VideoCache::new(memory.dir());
        let fingerprint = &model.video_fingerprint;
        let mut videos: Vec<Option<VideoRows>> = examples
            .iter()
            .map(|e| cache.get(&e.id, fingerprint).map(|v| model.upload_rows(self.ctx, &v.data)).transpose())
            .collect::<Result<_>>()?;
        for (e, v) in examples.iter_mut().zip(&videos) {
            e.cached = v.is_some();
        }
        let missing: Vec<usize> = (0..examples.len()).filter(|&i| videos[i].is_none()).collect();
        if !missing.is_empty() {
            let preprocess = model.preprocess();
            let mut pixels = Vec::new();
            for &i in &missing {
                let frames = memory.frames(examples[i].index)?;
                let clip = PreprocessedClip::from_u8(frames.data, &preprocess).with_context(|| {
                    format!(
                        "memory entry {:?}: its stored frames ({} x {} x {}) do not fit this model's preprocessing",
                        examples[i].id, frames.t, frames.h, frames.w
                    )
                })?;
                pixels.extend(clip.normalised());
            }
            let encoded = model.encode_videos(self.ctx, &pixels, missing.len())?;
            let width = model.lm.model.cfg.hidden_size;
            for (rows, &i) in encoded.rows.into_iter().zip(&missing) {
                let data = rows.read(self.ctx)?;
                // The cache is derived data: a read-only memory directory only costs time.
                if let Err(e) = cache.put(&examples[i].id, fingerprint, rows.rows as u32, width as u32, &data) {
                    examples[i].cache_note =
                        Some(format!("cannot cache the encoded video of {:?}: {e}", examples[i].id));
                }
                videos[i] = Some(rows);
            }
        }
        Ok(videos.into_iter().map(|v| v.expect("filled above")).collect())
    }

    /// Runs one manifest clip end to end (its frames loaded and preprocessed here).
    pub fn infer_clip(&self, clip: &Clip) -> Result<Inference> {
        self.infer(&Query::from_clip(self.model, clip)?)
    }

    /// Runs one query end to end; its loading time counts as the first stage.
    pub fn infer(&self, query: &Query) -> Result<Inference> {
        let start = Instant::now();
        let mut timings = Timings { preprocess_s: query.load_s, ..Default::default() };
        let prepared = self.prepare(query, &mut timings)?;
        self.converse(query.id.clone(), prepared, timings, start)
    }

    /// Steps 4-5: the three turns.
    fn converse(
        &self,
        id: Option<String>,
        prepared: PreparedPrompt,
        mut timings: Timings,
        start: Instant,
    ) -> Result<Inference> {
        let model = self.model;
        let lm = &model.lm;
        let PreparedPrompt { conversation, examples, parts, videos, stats } = prepared;
        let eos =
            *lm.eos_ids.first().context("the model defines no EOS token (eos_token_id), which ends each answer")?;
        let later: Vec<Vec<u32>> = (1..QUESTIONS.len())
            .map(|t| lm.encode(&conversation.turn_text_after_eos(t), false))
            .collect::<Result<_>>()?;
        self.check_fits(&stats, &later)?;

        let mut session = Session::new(self.ctx, &lm.model, self.context, Sampling::default())?;
        // Everything encoded so far, for TurnMode::Recompute.
        let mut history: Vec<Part> = parts.clone();
        let mut turns = Vec::new();
        for (t, question) in QUESTIONS.iter().enumerate() {
            let t0 = Instant::now();
            match (t, self.options.turn_mode) {
                (0, _) => session.prefill(&segments(&parts, &videos)?)?,
                (_, TurnMode::KvCache) => session.prefill(&[Segment::Tokens(&later[t - 1])])?,
                (_, TurnMode::Recompute) => {
                    session.rewind(0);
                    session.prefill(&segments(&history, &videos)?)?;
                }
            }
            // Submits return at once; wait so that the prefill is timed, not the first token.
            self.ctx.wait()?;
            let prefill_s = t0.elapsed().as_secs_f64();
            gpu_lap(self.ctx, &mut timings, |g| &mut g.prefill_s)?;
            let context_before = session.len();
            let t1 = Instant::now();
            let budget = turn_budget(self.options.max_new_tokens, self.context, session.len(), &later, t);
            let mut ids = session.generate(budget, &lm.eos_ids, &|_| false, &mut |_| {})?;
            let decode_s = t1.elapsed().as_secs_f64();
            gpu_lap(self.ctx, &mut timings, |g| &mut g.decode_s)?;
            let ended = ids.last().is_some_and(|i| lm.eos_ids.contains(i));
            let answer_ids = if ended { &ids[..ids.len() - 1] } else { &ids[..] };
            let answer = lm.decode(answer_ids)?.trim().to_string();
            timings.prefill_s += prefill_s;
            timings.decode_s += decode_s;
            timings.generated_tokens += ids.len();
            history.push(Part::Tokens(ids.clone()));
            if !ended {
                // Cut at max_new_tokens: close the answer as the model would have.
                history.push(Part::Tokens(vec![eos]));
                if t + 1 < QUESTIONS.len() && self.options.turn_mode == TurnMode::KvCache {
                    session.prefill(&[Segment::Tokens(&[eos])])?;
                }
                ids.push(eos);
            }
            if t + 1 < QUESTIONS.len() {
                history.push(Part::Tokens(later[t].clone()));
            }
            turns.push(Turn {
                question: question.to_string(),
                answer,
                ids,
                truncated: !ended,
                context_before,
                prefill_s,
                decode_s,
            });
        }
        timings.decode_tokens_per_s = timings.generated_tokens as f64 / timings.decode_s.max(1e-9);
        timings.total_s = timings.preprocess_s + start.elapsed().as_secs_f64();
        let control = turns[2].answer.clone();
        let parsed = ragdrive_metrics::signal::parse_signal(&control);
        Ok(Inference {
            id,
            examples,
            action: turns[0].answer.clone(),
            justification: turns[1].answer.clone(),
            speed: parsed.map(|s| s.speed),
            course: parsed.map(|s| s.course),
            control,
            turns,
            prompt: stats,
            turn_mode: self.options.turn_mode,
            timings,
        })
    }

    /// Fails, with the token counts, unless the prompt, the later questions and three
    /// answers of at least one token plus their EOS fit the context.
    fn check_fits(&self, stats: &PromptStats, later: &[Vec<u32>]) -> Result<()> {
        let questions: usize = later.iter().map(Vec::len).sum();
        let needed = stats.positions + questions + 2 * QUESTIONS.len();
        if needed > self.context {
            bail!(
                "the conversation does not fit the context of {} positions: the first prompt takes {} ({} text tokens + {} videos x {} rows) \
                 and the later questions {questions} tokens, {} with the shortest answers; \
                 use fewer examples (--k), a smaller video-token budget (--video-pool, --video-frames), or a larger --context",
                self.context,
                stats.positions,
                stats.text_tokens,
                stats.videos,
                stats.rows_per_video,
                needed
            );
        }
        Ok(())
    }
}

/// Most tokens turn `turn` may generate: `max_new`, or its fair share of what the context
/// has left after the later turns' questions and one EOS per remaining answer.
fn turn_budget(max_new: usize, context: usize, used: usize, later: &[Vec<u32>], turn: usize) -> usize {
    let remaining_turns = QUESTIONS.len() - turn;
    let reserved: usize = later[turn..].iter().map(Vec::len).sum::<usize>() + remaining_turns;
    let free = context.saturating_sub(used + reserved);
    max_new.min(free / remaining_turns).max(1)
}
