//! What `ragdrive prompt`, `infer`, `eval` and `demo` share: the model, memory and retrieval
//! flags, and opening all of it into a [`Scheduler`].

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;
use ragdrive_memory::Memory;

use super::memory::{check_built_with, frame_geometry, memory_retriever, resolve_model_dirs};
use super::progress::Bars;
use super::video_budget::VideoBudgetArgs;
use super::WeightsArg;
use crate::gpu::GpuContext;
use crate::models::llama::choose_format;
use crate::models::multimodal::{LoadOptions, MultimodalModel};
use crate::pipeline::{Options, Retrieval, Scheduler, TurnMode};
use crate::retrieval::RetrievalKey;

#[derive(Args, Debug, Clone)]
pub struct PipelineArgs {
    /// Video-LLaVA / RAG-Driver model directory [default: the model the memory was built with].
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Memory database of explained clips (not needed with --no-retrieval).
    #[arg(long)]
    pub memory: Option<PathBuf>,
    /// Retriever directory [default: the one the memory's embeddings were made with].
    #[arg(long)]
    pub retriever: Option<PathBuf>,
    /// Tower directory of an original Video-LLaVA model (default: the config's `mm_video_tower`).
    #[arg(long)]
    pub video_tower: Option<PathBuf>,
    /// Retrieved examples per query.
    #[arg(long, default_value_t = 2)]
    pub k: usize,
    /// The base model without examples (no memory needed).
    #[arg(long)]
    pub no_retrieval: bool,
    /// Retrieval key: RAG-Driver's hybrid embedding, or the pooled video embedding alone.
    #[arg(long, value_enum, default_value_t = RetrievalKey::Hybrid)]
    pub key: RetrievalKey,
    /// Most tokens per answer.
    #[arg(long, default_value_t = 64)]
    pub max_new_tokens: usize,
    /// KV-cache positions [default: the model's max_position_embeddings].
    #[arg(long)]
    pub context: Option<usize>,
    /// How turns 2 and 3 run: on the KV cache of the earlier turns, or re-encoded from scratch.
    #[arg(long, value_enum, default_value_t = TurnMode::KvCache)]
    pub turns: TurnMode,
    /// Weight storage on the GPU [default: f16 where the adapter can unpack it].
    #[arg(long, value_enum)]
    pub weights: Option<WeightsArg>,
    #[command(flatten)]
    pub budget: VideoBudgetArgs,
}

/// The opened model and memory of a pipeline command.
pub struct Opened {
    pub model: MultimodalModel,
    pub memory: Option<Memory>,
}

impl PipelineArgs {
    fn examples(&self) -> usize {
        if self.no_retrieval {
            0
        } else {
            self.k
        }
    }

    /// Opens the model and (unless --no-retrieval) the memory, checking that the memory was
    /// built with this model's tower.
    pub fn open(&self, ctx: &GpuContext) -> Result<Opened> {
        let memory = match (&self.memory, self.examples()) {
            (_, 0) => None,
            (Some(dir), _) => Some(Memory::open(dir)?),
            (None, _) => bail!("retrieval needs --memory MEM (or pass --no-retrieval for the base model)"),
        };
        let (model_dir, video_tower) = match (&self.memory, &self.model) {
            (Some(dir), _) => resolve_model_dirs(dir, self.model.as_deref(), self.video_tower.as_deref())?,
            (None, Some(dir)) => (dir.clone(), self.video_tower.clone()),
            (None, None) => bail!("give --model DIR (or --memory MEM, whose sources.json names its model)"),
        };
        let format = choose_format(ctx, self.weights.map(Into::into));
        eprintln!("{}; weights {format:?}", ctx.describe());
        let options = LoadOptions { progress: &Bars::loading(), ..LoadOptions::new(format, self.budget.budget()) };
        let model = MultimodalModel::open(ctx, &model_dir, video_tower.as_deref(), &options)
            .with_context(|| format!("opening model {}", model_dir.display()))?;
        if let Some(memory) = &memory {
            check_built_with(memory, &model_dir, &model.vision.fingerprint, frame_geometry(&model.preprocess()))?;
        }
        Ok(Opened { model, memory })
    }

    /// The scheduler over what [`PipelineArgs::open`] gave.
    pub fn scheduler<'a>(&self, ctx: &'a GpuContext, opened: &'a Opened) -> Result<Scheduler<'a>> {
        let retrieval = match &opened.memory {
            Some(memory) => {
                let retriever = match self.key {
                    RetrievalKey::Hybrid => Some(memory_retriever(ctx, memory, self.retriever.as_deref())?),
                    RetrievalKey::Video => None,
                };
                Some(Retrieval::new(ctx, memory, self.key, retriever)?)
            }
            None => None,
        };
        let options = Options { k: self.examples(), max_new_tokens: self.max_new_tokens, turn_mode: self.turns };
        Scheduler::new(ctx, &opened.model, retrieval, options, self.context)
    }
}
