//! Opening what RA-ICL runs on (`ragdrive prompt | infer | eval | demo`): the model, the
//! memory and its retriever, checked to fit together, and the [`Scheduler`] over them.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use ragdrive_memory::Memory;

use super::encoder::frame_geometry;
use super::scheduler::{Options, Retrieval, Scheduler};
use super::sources::{check_built_with, memory_weights, MemorySources};
use crate::gpu::{GpuContext, WeightFormat};
use crate::models::llama::choose_format;
use crate::models::multimodal::{LoadOptions, MultimodalModel};
use crate::models::retriever::Retriever;
use crate::models::video_features::VideoTokenBudget;
use crate::progress::Progress;
use crate::retrieval::RetrievalKey;

/// Where the model, memory and retriever come from and how queries run.
#[derive(Debug, Clone, Default)]
pub struct PipelineOptions {
    /// The memory of explained clips (not needed with `run.k == 0`, the base model).
    pub memory: Option<PathBuf>,
    /// Model, tower and retriever directories (default: the memory's).
    pub sources: MemorySources,
    pub key: RetrievalKey,
    /// Storage of the weights on the GPU (default: f16 where the adapter can unpack it).
    /// The video tower of a run with a memory is loaded in the memory's recorded format
    /// instead, so that query keys are computed as the memory's were; without a memory the
    /// tower takes `for_tower()` of this (q4_0 becomes q8_0).
    pub weights: Option<WeightFormat>,
    pub budget: VideoTokenBudget,
    /// KV-cache positions (default: the model's max_position_embeddings).
    pub context: Option<usize>,
    pub run: Options,
}

/// The opened model, memory and retriever of an RA-ICL run.
pub struct Pipeline {
    pub model: MultimodalModel,
    /// `None` for the base model (no examples).
    pub memory: Option<Memory>,
    /// The memory's retriever (hybrid key only).
    pub retriever: Option<Retriever>,
    /// The decoder's weight storage.
    pub weights: WeightFormat,
    /// The video tower's (and projector's) weight storage.
    pub tower_weights: WeightFormat,
    pub options: PipelineOptions,
}

impl Pipeline {
    /// Opens the model and (for `run.k > 0`) the memory and retriever, checking that the
    /// memory was built with this model's tower and its embeddings with this retriever.
    /// Opens model, memory and retriever; `progress` receives the decoder's loading.
    pub fn open(ctx: &GpuContext, options: PipelineOptions, progress: &dyn Progress) -> Result<Self> {
        let memory = match (&options.memory, options.run.k) {
            (_, 0) => None,
            (Some(dir), _) => Some(Memory::open(dir)?),
            (None, _) => bail!("retrieval needs --memory MEM (or pass --no-retrieval for the base model)"),
        };
        let (model_dir, video_tower) = match (&options.memory, &options.sources.model) {
            (Some(dir), _) => options.sources.model_dirs(dir)?,
            (None, Some(dir)) => (dir.clone(), options.sources.video_tower.clone()),
            (None, None) => bail!("give --model DIR (or --memory MEM, whose sources.json names its model)"),
        };
        let weights = choose_format(ctx, options.weights);
        let tower_weights = match &memory {
            Some(memory) => memory_weights(memory.dir())?,
            None => weights.for_tower(),
        };
        let load = LoadOptions { decoder: weights, tower: tower_weights, budget: options.budget, progress };
        let model = MultimodalModel::open(ctx, &model_dir, video_tower.as_deref(), &load)
            .with_context(|| format!("opening model {}", model_dir.display()))?;
        let retriever = match &memory {
            Some(memory) => {
                check_built_with(memory, &model_dir, &model.vision.fingerprint, frame_geometry(&model.preprocess()))?;
                match options.key {
                    RetrievalKey::Hybrid => Some(options.sources.retriever(ctx, memory)?),
                    RetrievalKey::Video => None,
                }
            }
            None => None,
        };
        Ok(Self { model, memory, retriever, weights, tower_weights, options })
    }

    /// The scheduler over the opened model and memory.
    pub fn scheduler<'a>(&'a self, ctx: &'a GpuContext) -> Result<Scheduler<'a>> {
        let retrieval = match &self.memory {
            Some(memory) => Some(Retrieval::new(ctx, memory, self.options.key, self.retriever.as_ref())?),
            None => None,
        };
        Scheduler::new(ctx, &self.model, retrieval, self.options.run.clone(), self.options.context)
    }
}
