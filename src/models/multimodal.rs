//! A Video-LLaVA model as RAG-Driver runs it: the LLaMA decoder, the video tower with its
//! projector, and the video-token budget, plus the two ways of splicing projected video
//! rows into the LLM input (docs/prompt.md):
//! - at `<video>` markers in prompt text (original Video-LLaVA): the text is split on the
//!   marker, each piece tokenized separately, only the first with BOS, and each marker
//!   replaced by one video's rows ([`MultimodalModel::text_parts`]);
//! - at runs of `video_token_index` in token ids (HF port, `masked_scatter` of the rows into
//!   those positions in order; each run must be exactly one video's rows, under the
//!   video-token budget or in the HF processor's frames x (patches + 1) layout)
//!   ([`MultimodalModel::id_parts`]).

use std::path::Path;

use anyhow::{bail, Context, Result};
use ragdrive_data::frames::PreprocessConfig;
use ragdrive_data::prompt::VIDEO_MARKER;

use super::llama::{LanguageModel, Segment};
use super::model_dir::ModelDir;
use super::video_features::{VideoTokenBudget, VideoTokens};
use super::vision::VisionModel;
use crate::gpu::{GpuBuffer, GpuContext, Recorder, WeightFormat};
use crate::progress::{Progress, Silent};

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
    /// Each video's projected rows, on the GPU.
    pub rows: Vec<VideoRows>,
    /// [videos, tower_width]: the pooled clip embeddings (the retriever's video key), read
    /// back.
    pub pooled: Vec<f32>,
}

/// Projected rows of one video on the GPU, ready to be a prefill segment.
pub struct VideoRows {
    /// [rows, llm_hidden].
    pub buf: GpuBuffer,
    pub rows: usize,
}

impl VideoRows {
    /// The rows, read back (e.g. for the memory's cache of encoded videos).
    pub fn read(&self, ctx: &GpuContext) -> Result<Vec<f32>> {
        ctx.read(&self.buf, 0, self.buf.len)
    }
}

/// How [`MultimodalModel::open`] loads a model.
pub struct LoadOptions<'a> {
    /// Storage of the decoder's weight matrices.
    pub decoder: WeightFormat,
    /// Storage of the tower's and the projector's weight matrices.
    pub tower: WeightFormat,
    pub budget: VideoTokenBudget,
    /// Receives the decoder's loading (one step per tensor).
    pub progress: &'a dyn Progress,
}

impl LoadOptions<'static> {
    /// The decoder's weight matrices in `format`, the tower's in `format.for_tower()`, silently.
    pub fn new(format: WeightFormat, budget: VideoTokenBudget) -> Self {
        Self { decoder: format, tower: format.for_tower(), budget, progress: &Silent }
    }
}

pub struct MultimodalModel {
    pub lm: LanguageModel,
    pub vision: VisionModel,
    /// The budget resolved for this tower: which rows stand for a video.
    pub tokens: VideoTokens,
    /// HF port: the id whose runs receive video rows.
    pub video_token_index: Option<u32>,
    /// Identifies the weights and the budget that produce a video's rows (the key of the
    /// memory's cache of encoded example videos).
    pub video_fingerprint: String,
    /// Storage of the tower's weight matrices (part of `video_fingerprint`).
    tower_format: WeightFormat,
}

impl MultimodalModel {
    /// Opens a Video-LLaVA directory (HF `video_llava` or original layout; see
    /// `models::model_dir`). The projector's output width must be the LLM's hidden size.
    pub fn open(ctx: &GpuContext, dir: &Path, video_tower: Option<&Path>, options: &LoadOptions) -> Result<Self> {
        Self::load(ctx, &ModelDir::open(dir, video_tower)?, options)
    }

    /// Loads the decoder, the tower and the projector of an opened directory.
    pub fn load(ctx: &GpuContext, dir: &ModelDir, options: &LoadOptions) -> Result<Self> {
        if dir.projector().is_none() {
            bail!(
                "{}: a video tower alone, with no projector and no language model; give a Video-LLaVA model directory",
                dir.path.display()
            );
        }
        for note in dir.notes() {
            options.progress.note(note);
        }
        let vision = VisionModel::load(ctx, dir, options.tower)?;
        let lm = LanguageModel::load(ctx, dir, options.decoder, options.progress)?;
        let projector = vision.projector.as_ref().expect("checked above");
        if projector.out_width() != lm.model.cfg.hidden_size {
            bail!(
                "{}: the projector gives rows of {} but the language model's hidden size is {}",
                dir.path.display(),
                projector.out_width(),
                lm.model.cfg.hidden_size
            );
        }
        let budget = options.budget;
        let tokens = budget.layout(&vision.tower.cfg, vision.tower.cfg.frames_per_video())?;
        let video_fingerprint = format!("{} {budget:?} {:?}", vision.fingerprint, options.tower);
        Ok(Self {
            lm,
            vision,
            tokens,
            video_token_index: dir.video_token_index,
            video_fingerprint,
            tower_format: options.tower,
        })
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

    /// Runs the tower over `videos` clips (pixels [videos * frames, 3, S, S], normalised)
    /// and projects each video's rows, in one submit: the rows stay on the GPU, only the
    /// pooled embeddings come back.
    pub fn encode_videos(&self, ctx: &GpuContext, pixels: &[f32], videos: usize) -> Result<EncodedVideos> {
        let frames = self.frames_per_video();
        let pixels = self.vision.tower.upload_pixels(ctx, pixels, videos, frames)?;
        let mut rec = Recorder::new(ctx);
        let states = self.vision.tower.record(ctx, &mut rec, &pixels, videos, frames)?;
        let projected = self.vision.record_projected(ctx, &mut rec, &states, &self.tokens)?;
        let (rows, per_video) = (self.rows_per_video(), self.rows_per_video() * self.lm.model.cfg.hidden_size);
        let rows = if videos == 1 {
            vec![VideoRows { buf: projected, rows }]
        } else {
            (0..videos)
                .map(|v| {
                    let buf = ctx.scratch(per_video)?;
                    rec.copy(&projected, v * per_video, &buf, 0, per_video);
                    Ok(VideoRows { buf, rows })
                })
                .collect::<Result<_>>()?
        };
        rec.submit()?;
        Ok(EncodedVideos { rows, pooled: states.pooled(ctx)? })
    }

    /// Uploads one video's projected rows ([rows_per_video, hidden]), e.g. from the
    /// memory's cache of encoded videos.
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

    /// Token ids with runs of `video_token_index`: each run becomes the next video's rows.
    /// Every run must be one video's rows under the video-token budget, or every run the HF
    /// port's processor layout, frames x (patches + 1) (its config's `video_seq_length`:
    /// CLS kept, no pooling); in the second case the model switches to that layout for its
    /// videos (so encode them after this call).
    pub fn id_parts(&mut self, ids: &[u32]) -> Result<Vec<Part>> {
        let Some(video_id) = self.video_token_index else {
            return Ok(vec![Part::Tokens(ids.to_vec())]);
        };
        // (start, length) of each run of the video id.
        let mut runs = Vec::new();
        let mut i = 0;
        while i < ids.len() {
            let run = ids[i..].iter().take_while(|&&t| t == video_id).count();
            if run > 0 {
                runs.push((i, run));
            }
            i += run.max(1);
        }
        self.choose_id_layout(&runs, video_id)?;
        let mut parts = Vec::new();
        let mut from = 0;
        for (n, &(start, run)) in runs.iter().enumerate() {
            if start > from {
                parts.push(Part::Tokens(ids[from..start].to_vec()));
            }
            parts.push(Part::Video(n));
            from = start + run;
        }
        if from < ids.len() {
            parts.push(Part::Tokens(ids[from..].to_vec()));
        }
        Ok(parts)
    }

    /// Keeps the budget's layout when every run is that long, else switches to the HF
    /// port's layout when every run is that long; any other run is an error naming it.
    fn choose_id_layout(&mut self, runs: &[(usize, usize)], video_id: u32) -> Result<()> {
        let rows = self.rows_per_video();
        if runs.iter().all(|&(_, run)| run == rows) {
            return Ok(());
        }
        let cfg = &self.vision.tower.cfg;
        let hf = VideoTokenBudget::upstream().layout(cfg, cfg.frames_per_video())?;
        if let Some(&(start, run)) = runs.iter().find(|&&(_, run)| run != hf.rows_per_video()) {
            bail!(
                "positions {start}..{}: a run of {run} video tokens ({video_id}), but a video gives {rows} rows under the video-token budget \
                 ({} frames x {} rows) and {} in the HF port's layout ({} frames x (patches + 1))",
                start + run - 1,
                self.tokens.frame_ids().len(),
                self.tokens.rows_per_frame(),
                hf.rows_per_video(),
                hf.frame_ids().len(),
            );
        }
        self.video_fingerprint =
            format!("{} {:?} {:?}", self.vision.fingerprint, VideoTokenBudget::upstream(), self.tower_format);
        self.tokens = hf;
        Ok(())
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
