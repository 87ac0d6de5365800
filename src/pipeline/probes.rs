//! Intermediate results for parity checks against reference implementations
//! (`ragdrive probe lm | vision | mllm | topk`): each probe computes what the command
//! writes, here as named f32 tensors or top-k lists.

use std::path::{Path, PathBuf};

use anyhow::{bail, Result};
use serde::Serialize;

use super::video_input::{one_video_prompt, PromptInput, VideoInput};
use crate::gpu::{GpuContext, WeightFormat};
use crate::kernels::topk::MAX_K;
use crate::kernels::Matrix;
use crate::models::llama::{choose_format, LanguageModel, Sampling, Segment, Session};
use crate::models::model_dir::Layout;
use crate::models::multimodal::{positions, segments, LoadOptions, MultimodalModel};
use crate::models::retriever::io::read_matrix;
use crate::models::video_features::VideoTokenBudget;
use crate::models::vision::VisionModel;
use crate::progress::Progress;
use crate::retrieval::{exact_topk, normalise_rows};

/// A model directory as the probes open it.
#[derive(Debug, Clone)]
pub struct ProbeModel {
    pub dir: PathBuf,
    /// Tower directory of an original Video-LLaVA model (default: the config's `mm_video_tower`).
    pub video_tower: Option<PathBuf>,
    /// Weight storage (default: f16 where the adapter can unpack it).
    pub weights: Option<WeightFormat>,
    pub budget: VideoTokenBudget,
}

/// Logits [positions, vocab] of every position of a prompt.
pub struct Logits {
    pub logits: Vec<f32>,
    pub positions: usize,
    pub vocab: usize,
    /// Rows of each video in the prompt (0 without a video).
    pub rows_per_video: usize,
}

/// `probe lm`: the logits of the language model in `model_dir` for every position of `ids`.
pub fn lm_logits(
    ctx: &GpuContext,
    model_dir: &Path,
    weights: Option<WeightFormat>,
    ids: &[u32],
    progress: &dyn Progress,
) -> Result<Logits> {
    let lm = LanguageModel::open(ctx, model_dir, choose_format(ctx, weights), progress)?;
    let mut session = Session::new(ctx, &lm.model, lm.model.cfg.max_position_embeddings, Sampling::default())?;
    session.prefill(&[Segment::Tokens(ids)])?;
    let logits = session.logits(ids.len())?;
    Ok(Logits { logits, positions: ids.len(), vocab: lm.model.cfg.vocab_size, rows_per_video: 0 })
}

/// `probe mllm`: a Video-LLaVA model's logits for every position of a prompt with one video.
pub fn mllm_logits(
    ctx: &GpuContext,
    model: &ProbeModel,
    prompt: &PromptInput,
    video: &VideoInput,
    progress: &dyn Progress,
) -> Result<Logits> {
    let format = choose_format(ctx, model.weights);
    let options = LoadOptions { progress, ..LoadOptions::new(format, model.budget) };
    let mut mm = MultimodalModel::open(ctx, &model.dir, model.video_tower.as_deref(), &options)?;
    let (parts, videos) = one_video_prompt(ctx, &mut mm, prompt, video)?;
    let n = positions(&parts, mm.rows_per_video());
    let mut session = Session::new(ctx, &mm.lm.model, n, Sampling::default())?;
    session.prefill(&segments(&parts, &videos)?)?;
    let logits = session.logits(n)?;
    Ok(Logits { logits, positions: n, vocab: mm.lm.model.cfg.vocab_size, rows_per_video: mm.rows_per_video() })
}

/// What `probe vision` computes for one video.
pub struct VisionProbe {
    pub layout: Layout,
    pub frames: usize,
    pub tokens: usize,
    pub width: usize,
    /// [frames, tokens, width]: the config's feature layer, all tokens, CLS first.
    pub hidden: Vec<f32>,
    /// [width]: mean over frames of post_layernorm(CLS of the last layer).
    pub pooled: Vec<f32>,
    /// [frames, width].
    pub pooled_per_frame: Vec<f32>,
    /// [rows, llm_hidden] (only with a projector): the video's LLM rows under the budget.
    pub projected: Option<(Vec<usize>, Vec<f32>)>,
    /// [frames, C, S, S]: the preprocessed input (only for frames or a video).
    pub pixel_values: Option<(Vec<usize>, Vec<f32>)>,
    /// How the video was decoded, when worth telling (`VideoPixels::note`).
    pub note: Option<String>,
}

impl VisionProbe {
    /// The tensors `probe vision` writes, by name.
    pub fn tensors(&self) -> Vec<(&'static str, Vec<usize>, &[f32])> {
        let mut tensors: Vec<(&str, Vec<usize>, &[f32])> = vec![
            ("hidden", vec![self.frames, self.tokens, self.width], &self.hidden),
            ("pooled", vec![self.width], &self.pooled),
            ("pooled_per_frame", vec![self.frames, self.width], &self.pooled_per_frame),
        ];
        if let Some((shape, data)) = &self.projected {
            tensors.push(("projected", shape.clone(), data));
        }
        if let Some((shape, data)) = &self.pixel_values {
            tensors.push(("pixel_values", shape.clone(), data));
        }
        tensors
    }
}

/// `probe vision`: the video tower (and the projector, where the model has one) on one video.
pub fn vision(ctx: &GpuContext, model: &ProbeModel, video: &VideoInput) -> Result<VisionProbe> {
    let format = choose_format(ctx, model.weights).for_tower();
    let vm = VisionModel::open(ctx, &model.dir, model.video_tower.as_deref(), format)?;
    let cfg = &vm.tower.cfg;
    let input = video.load(cfg)?;
    let tokens = vm.projector.as_ref().map(|_| model.budget.layout(cfg, input.frames)).transpose()?;
    let features = vm.forward(ctx, &input.pixels, input.frames, tokens.as_ref())?;
    let out = features.tower;
    let projected = match (features.projected, &vm.projector, &tokens) {
        (Some(data), Some(projector), Some(tokens)) => {
            Some((vec![tokens.rows_per_video(), projector.out_width()], data))
        }
        _ => None,
    };
    let note = input.note.clone();
    let pixel_values = input
        .preprocessed
        .then(|| (vec![input.frames, cfg.num_channels, cfg.image_size, cfg.image_size], input.pixels));
    Ok(VisionProbe {
        layout: vm.layout,
        frames: out.frames,
        tokens: out.tokens,
        width: out.width,
        hidden: out.hidden,
        pooled: out.pooled,
        pooled_per_frame: out.pooled_frames,
        projected,
        pixel_values,
        note,
    })
}

/// Per query, best first: row indices and cosine similarities.
#[derive(Debug, Serialize, PartialEq)]
pub struct TopkResult {
    pub index: Vec<Vec<usize>>,
    pub score: Vec<Vec<f32>>,
}

/// Reads the 2-D tensor `name` and scales every row to unit L2 norm (in f64); a zero or
/// non-finite row is an error naming it.
fn read_unit_rows(path: &Path, name: &str) -> Result<(Vec<f32>, usize, usize)> {
    let (mut data, rows, cols) = read_matrix(path, name)?;
    if rows == 0 || cols == 0 {
        bail!("{}: tensor `{name}` is empty ({rows} x {cols})", path.display());
    }
    normalise_rows(&mut data, cols, &format!("`{name}` in {}", path.display()))?;
    Ok((data, rows, cols))
}

/// `probe topk`: exact cosine top-k of the rows of tensor `queries` in `queries_file`
/// against the rows of tensor `db` in `db_file`, the db rows stored in `format`.
pub fn topk(
    ctx: &GpuContext,
    db_file: &Path,
    queries_file: &Path,
    k: usize,
    format: WeightFormat,
) -> Result<TopkResult> {
    if format.is_quantised() {
        bail!(
            "--weights {}: top-k searches embeddings in f32 or f16, as the memory database stores them; \
             block quantisation is for model weights",
            format.variant_name()
        );
    }
    let (db, n, dim) = read_unit_rows(db_file, "db")?;
    let (queries, _, q_dim) = read_unit_rows(queries_file, "queries")?;
    if q_dim != dim {
        bail!("queries have {q_dim} columns, db rows have {dim}");
    }
    if k == 0 || k > MAX_K.min(n) {
        bail!("-k must be in 1..={} (at most {MAX_K} and the {n} db rows), got {k}", MAX_K.min(n));
    }
    let matrix = Matrix::upload(ctx, &db, n, dim, format)?;
    drop(db);
    let hits = exact_topk(ctx, &matrix, &queries, k, &[])?;
    Ok(TopkResult {
        index: hits.iter().map(|h| h.iter().map(|h| h.index).collect()).collect(),
        score: hits.iter().map(|h| h.iter().map(|h| h.score).collect()).collect(),
    })
}
