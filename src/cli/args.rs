//! Flag groups shared by several commands, one per concern, each with one default; and the
//! command line's names of the engine's enums, mapped onto them.

use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};
use ragdrive::gpu::WeightFormat;
use ragdrive::models::video_features::{ClsPolicy, VideoTokenBudget};
use ragdrive::pipeline::probes::ProbeModel;
use ragdrive::pipeline::sources::MemorySources;
use ragdrive::retrieval::RetrievalKey;

/// How weights are stored on the GPU.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum WeightsArg {
    F32,
    F16,
    #[value(name = "q8_0")]
    Q8_0,
    #[value(name = "q4_0")]
    Q4_0,
}

impl From<WeightsArg> for WeightFormat {
    fn from(w: WeightsArg) -> Self {
        match w {
            WeightsArg::F32 => WeightFormat::F32,
            WeightsArg::F16 => WeightFormat::F16,
            WeightsArg::Q8_0 => WeightFormat::Q8_0,
            WeightsArg::Q4_0 => WeightFormat::Q4_0,
        }
    }
}

/// `--weights`.
#[derive(Args, Debug, Clone)]
pub struct WeightsArgs {
    /// Weight storage on the GPU [default: f16 where the adapter can unpack it, else f32].
    /// `memory build` records its video tower's format in MEM/sources.json; the commands
    /// that encode clips for that memory later (add, search --clip, prompt, infer, eval,
    /// demo) load the tower in that format, whatever this says. q8_0 and q4_0 are ggml's
    /// block formats for the decoder (every Linear, the LM head and the embedding table);
    /// the tower takes q8_0 for either, and memories are built with f32 or f16 only.
    #[arg(long, value_enum)]
    pub weights: Option<WeightsArg>,
}

impl WeightsArgs {
    /// The requested format (`None`: the adapter's default).
    pub fn format(&self) -> Option<WeightFormat> {
        self.weights.map(Into::into)
    }
}

/// `--video-tower`.
#[derive(Args, Debug, Clone)]
pub struct VideoTowerArgs {
    /// Tower directory of an original Video-LLaVA model [default: the config's `mm_video_tower`].
    #[arg(long)]
    pub video_tower: Option<PathBuf>,
}

/// `--clips-per-forward`.
#[derive(Args, Debug, Clone)]
pub struct ClipsPerForwardArgs {
    /// Clips per video-tower forward [default: up to 8, fewer where the adapter's binding
    /// limit requires].
    #[arg(long)]
    pub clips_per_forward: Option<usize>,
}

/// `--model`, `--retriever`, `--video-tower` of a command on an existing memory.
#[derive(Args, Debug, Clone)]
pub struct MemorySourcesArgs {
    /// Video-LLaVA / RAG-Driver model directory [default: the one the memory was built
    /// with, from MEM/sources.json].
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Retriever directory [default: the one the memory's embeddings were made with, from
    /// MEM/sources.json].
    #[arg(long)]
    pub retriever: Option<PathBuf>,
    #[command(flatten)]
    pub tower: VideoTowerArgs,
}

impl MemorySourcesArgs {
    pub fn sources(&self) -> MemorySources {
        MemorySources {
            model: self.model.clone(),
            video_tower: self.tower.video_tower.clone(),
            retriever: self.retriever.clone(),
        }
    }
}

/// Which key retrieval compares.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum KeyArg {
    /// The retriever's hybrid embedding of video and signals (RAG-Driver).
    Hybrid,
    /// Cosine over the pooled video embedding alone (the paper's visual-only ablation).
    Video,
}

impl From<KeyArg> for RetrievalKey {
    fn from(k: KeyArg) -> Self {
        match k {
            KeyArg::Hybrid => RetrievalKey::Hybrid,
            KeyArg::Video => RetrievalKey::Video,
        }
    }
}

/// `--key`.
#[derive(Args, Debug, Clone)]
pub struct KeyArgs {
    /// Retrieval key: RAG-Driver's hybrid embedding, or the pooled video embedding alone.
    #[arg(long, value_enum, default_value_t = KeyArg::Hybrid)]
    pub key: KeyArg,
}

impl KeyArgs {
    pub fn key(&self) -> RetrievalKey {
        self.key.into()
    }
}

/// Whether a video's rows start with each frame's CLS token.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ClsArg {
    Keep,
    Drop,
    /// As the config's feature selection says (`vision_feature_select_strategy`,
    /// `mm_vision_select_feature`), which upstream applies to images only.
    Config,
}

impl From<ClsArg> for ClsPolicy {
    fn from(c: ClsArg) -> Self {
        match c {
            ClsArg::Keep => ClsPolicy::Keep,
            ClsArg::Drop => ClsPolicy::Drop,
            ClsArg::Config => ClsPolicy::Config,
        }
    }
}

impl From<ClsPolicy> for ClsArg {
    fn from(c: ClsPolicy) -> Self {
        match c {
            ClsPolicy::Keep => ClsArg::Keep,
            ClsPolicy::Drop => ClsArg::Drop,
            ClsPolicy::Config => ClsArg::Config,
        }
    }
}

/// `--video-cls`, `--video-pool`, `--video-frames`: the video-token budget (see
/// `ragdrive::models::video_features` for what each does and why the defaults fit
/// RAG-Driver's 4096-token context).
#[derive(Args, Debug, Clone)]
pub struct VideoBudgetArgs {
    /// Each frame's CLS row in a video's LLM rows: keep, drop, or as the config's feature
    /// selection says. `--video-cls keep --video-pool 1` is upstream Video-LLaVA.
    #[arg(long, value_enum, default_value_t = ClsArg::from(VideoTokenBudget::default().cls))]
    pub video_cls: ClsArg,
    /// Average-pool the patch grid in N x N windows (1 = no pooling); N must divide the grid.
    #[arg(long, default_value_t = VideoTokenBudget::default().pool)]
    pub video_pool: usize,
    /// Keep this many frames per video, picked as floor(linspace(0, T - 1, N)) [default: all].
    #[arg(long)]
    pub video_frames: Option<usize>,
}

impl VideoBudgetArgs {
    pub fn budget(&self) -> VideoTokenBudget {
        VideoTokenBudget { cls: self.video_cls.into(), pool: self.video_pool, frames: self.video_frames }
    }
}

/// What the probes of a model directory share: the tower, weight and budget flags.
pub fn probe_model(dir: &Path, tower: &VideoTowerArgs, weights: &WeightsArgs, budget: &VideoBudgetArgs) -> ProbeModel {
    ProbeModel {
        dir: dir.to_path_buf(),
        video_tower: tower.video_tower.clone(),
        weights: weights.format(),
        budget: budget.budget(),
    }
}
