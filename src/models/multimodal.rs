//! A Video-LLaVA model as RAG-Driver runs it: the LLaMA decoder, the video tower with its
//! projector, and the video-token budget, plus the two ways of splicing projected video
//! rows into the LLM input (REFERENCE.md section 2):
//! - at `<video>` markers in prompt text (original Video-LLaVA): the text is split on the
//!   marker, each piece tokenized separately, only the first with BOS, and each marker
//!   replaced by one video's rows ([`MultimodalModel::text_parts`]);
//! - at runs of `video_token_index` in token ids (HF port, `masked_scatter` of the rows into
//!   those positions in order; each run must be exactly one video's rows)
//!   ([`MultimodalModel::id_parts`]).

use std::path::Path;

use anyhow::{bail, Context, Result};
use ragdrive_data::frames::PreprocessConfig;
use ragdrive_data::prompt::VIDEO_MARKER;

use super::llama::{LanguageModel, Segment};
use super::video_features::{VideoTokenBudget, VideoTokens};
use super::vision::VisionModel;
use crate::gpu::{GpuBuffer, GpuContext, WeightFormat};
use crate::models::fingerprint::model_fingerprint;

/// One part of a multimodal prompt: token ids, or the rows of the `n`-th video.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Part {
    Tokens(Vec<u32>),
    Video(usize),
}

/// Positions a prompt takes: its token count plus `rows_per_video` per video part.
pub fn positions(parts: &[Part], rows_per_video: usize) -> usize {
    parts
        .iter()
        .map(|p| match p {
            Part::Tokens(t) => t.len(),
            Part::Video(_) => rows_per_video,
        })
        .sum()
}

/// What the video tower and projector give for a batch of videos.
pub struct EncodedVideos {
    /// [videos * rows_per_video, llm_hidden]: the projected rows, video-major.
    pub projected: Vec<f32>,
    /// [videos, tower_width]: the pooled clip embeddings (the retriever's video key).
    pub pooled: Vec<f32>,
    pub videos: usize,
}

/// Projected rows of one video on the GPU, ready to be a prefill segment.
pub struct VideoRows {
    pub buf: GpuBuffer,
    pub rows: usize,
}

pub struct MultimodalModel {
    pub lm: LanguageModel,
    pub vision: VisionModel,
    /// The budget resolved for this tower: which rows stand for a video.
    pub tokens: VideoTokens,
    /// HF port: the id whose runs receive video rows.
    pub video_token_index: Option<u32>,
    /// `fingerprint::model_fingerprint` of the tower and projector: what a memory built with
    /// this model records.
    pub fingerprint: String,
    /// Identifies the weights, their storage and the budget that produce a video's rows
    /// (the key of the memory's cache of encoded example videos).
    pub video_fingerprint: String,
}

impl MultimodalModel {
    /// Opens a Video-LLaVA directory (HF `video_llava` or original layout; see
    /// `vision::model_dir`). The projector's output width must be the LLM's hidden size.
    /// `format` stores the language model's weights, `tower_format` the video tower's and
    /// projector's (queries of a memory need the tower its keys were computed with).
    pub fn open(
        ctx: &GpuContext,
        dir: &Path,
        video_tower: Option<&Path>,
        format: WeightFormat,
        tower_format: WeightFormat,
        budget: VideoTokenBudget,
    ) -> Result<Self> {
        let vision = VisionModel::open(ctx, dir, video_tower, tower_format)?;
        let Some(projector) = &vision.projector else {
            bail!(
                "{}: a video tower alone, with no projector and no language model; give a Video-LLaVA model directory",
                dir.display()
            );
        };
        let lm = LanguageModel::open(ctx, dir, format)?;
        if projector.out_width() != lm.model.cfg.hidden_size {
            bail!(
                "{}: the projector gives rows of {} but the language model's hidden size is {}",
                dir.display(),
                projector.out_width(),
                lm.model.cfg.hidden_size
            );
        }
        let tokens = budget.layout(&vision.tower.cfg, vision.tower.cfg.frames_per_video())?;
        let video_token_index = match lm.config_json.get("video_token_index") {
            None | Some(serde_json::Value::Null) => None,
            Some(v) => Some(v.as_u64().and_then(|v| u32::try_from(v).ok()).with_context(|| {
                format!("{}/config.json: `video_token_index` = {v} is not a token id", dir.display())
            })?),
        };
        let fingerprint = model_fingerprint(&vision, dir)?;
        let video_fingerprint = format!("{fingerprint} {budget:?} {tower_format:?}");
        Ok(Self { lm, vision, tokens, video_token_index, fingerprint, video_fingerprint })
    }

    /// How clips are prepared for this model's tower.
    pub fn preprocess(&self) -> PreprocessConfig {
        self.vision.tower.cfg.preprocess()
    }

    pub fn frames_per_video(&self) -> usize {
        self.vision.tower.cfg.frames_per_video()
    }

    pub fn rows_per_video(&self) -> usize {
        self.tokens.rows_per_video()
    }

    /// Runs the tower over `videos` clips (pixels [videos * frames, 3, S, S], normalised,
    /// one submit) and projects each video's selected rows.
    pub fn encode_videos(&self, ctx: &GpuContext, pixels: &[f32], videos: usize) -> Result<EncodedVideos> {
        let out = self.vision.tower.forward_clips(ctx, pixels, videos, self.frames_per_video())?;
        let rows = self.tokens.select(&out.hidden, videos)?;
        let projector = self.vision.projector.as_ref().expect("checked at open");
        let projected = projector.forward(ctx, &rows, videos * self.rows_per_video())?;
        Ok(EncodedVideos { projected, pooled: out.pooled, videos })
    }

    /// Uploads one video's projected rows ([rows_per_video, hidden]).
    pub fn upload_rows(&self, ctx: &GpuContext, projected: &[f32]) -> Result<VideoRows> {
        let rows = self.rows_per_video();
        let width = self.lm.model.cfg.hidden_size;
        if projected.len() != rows * width {
            bail!("a video's rows hold {} values, expected {rows} x {width} (a cached encoding of another model or budget?)", projected.len());
        }
        Ok(VideoRows { buf: ctx.upload(projected)?, rows })
    }

    /// Splits prompt text on `<video>` and tokenizes the pieces (BOS on the first only if
    /// `bos`); the n-th marker becomes `Part::Video(n)`. Empty pieces are left out.
    pub fn text_parts(&self, text: &str, bos: bool) -> Result<Vec<Part>> {
        let mut parts = Vec::new();
        for (n, piece) in text.split(VIDEO_MARKER).enumerate() {
            if n > 0 {
                parts.push(Part::Video(n - 1));
            }
            let ids = self.lm.encode(piece, bos && n == 0)?;
            if !ids.is_empty() {
                parts.push(Part::Tokens(ids));
            }
        }
        Ok(parts)
    }

    /// Token ids with runs of `video_token_index`: each run becomes the next video's rows
    /// and must be exactly `rows_per_video` long.
    pub fn id_parts(&self, ids: &[u32]) -> Result<Vec<Part>> {
        let Some(video_id) = self.video_token_index else {
            return Ok(vec![Part::Tokens(ids.to_vec())]);
        };
        let rows = self.rows_per_video();
        let mut parts = Vec::new();
        let mut text = Vec::new();
        let mut i = 0;
        while i < ids.len() {
            if ids[i] != video_id {
                text.push(ids[i]);
                i += 1;
                continue;
            }
            let run = ids[i..].iter().take_while(|&&t| t == video_id).count();
            if run != rows {
                bail!(
                    "positions {i}..{}: a run of {run} video tokens ({video_id}), but a video gives {rows} rows under the video-token budget \
                     ({} frames x {} rows; `--video-cls keep --video-pool 1` is upstream Video-LLaVA's frames x (patches + 1))",
                    i + run - 1,
                    self.tokens.frame_ids().len(),
                    self.tokens.rows_per_frame()
                );
            }
            if !text.is_empty() {
                parts.push(Part::Tokens(std::mem::take(&mut text)));
            }
            parts.push(Part::Video(parts.iter().filter(|p| matches!(p, Part::Video(_))).count()));
            i += run;
        }
        if !text.is_empty() {
            parts.push(Part::Tokens(text));
        }
        Ok(parts)
    }
}

/// Prefill segments of `parts`, with `videos[n]` standing for `Part::Video(n)`.
pub fn segments<'a>(parts: &'a [Part], videos: &'a [VideoRows]) -> Result<Vec<Segment<'a>>> {
    parts
        .iter()
        .map(|p| match p {
            Part::Tokens(t) => Ok(Segment::Tokens(t)),
            Part::Video(n) => {
                let v = videos
                    .get(*n)
                    .with_context(|| format!("the prompt has {} videos but {} were given", n + 1, videos.len()))?;
                Ok(Segment::Embeddings { buf: &v.buf, rows: v.rows })
            }
        })
        .collect()
}

/// Fails unless every video part has a video and every video is used.
pub fn check_video_count(parts: &[Part], videos: usize) -> Result<()> {
    let markers = parts.iter().filter(|p| matches!(p, Part::Video(_))).count();
    if markers != videos {
        bail!("the prompt has {markers} video place(s) but {videos} video(s) were given");
    }
    Ok(())
}
