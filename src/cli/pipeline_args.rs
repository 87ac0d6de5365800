//! The flags of `ragdrive prompt`, `infer` and `eval`: model, memory and retrieval, and how
//! queries run; they map onto [`PipelineOptions`].

use std::path::PathBuf;

use clap::{Args, ValueEnum};
use ragdrive::pipeline::open::PipelineOptions;
use ragdrive::pipeline::{Options, TurnMode};

use super::args::{KeyArgs, MemorySourcesArgs, VideoBudgetArgs, WeightsArgs};
use super::values::at_least_one;

/// How turns 2 and 3 run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TurnsArg {
    /// Append each new question to the KV cache of the previous turns.
    KvCache,
    /// Re-encode the whole conversation from position 0 for every turn.
    Recompute,
}

impl From<TurnsArg> for TurnMode {
    fn from(t: TurnsArg) -> Self {
        match t {
            TurnsArg::KvCache => TurnMode::KvCache,
            TurnsArg::Recompute => TurnMode::Recompute,
        }
    }
}

#[derive(Args, Debug, Clone)]
pub struct PipelineArgs {
    /// Memory database of explained clips (not needed with --no-retrieval).
    #[arg(long)]
    pub memory: Option<PathBuf>,
    #[command(flatten)]
    pub sources: MemorySourcesArgs,
    /// Retrieved examples per query.
    #[arg(long, default_value_t = 2)]
    pub k: usize,
    /// The base model without examples (no memory needed).
    #[arg(long)]
    pub no_retrieval: bool,
    #[command(flatten)]
    pub key: KeyArgs,
    /// Most tokens per answer.
    #[arg(long, default_value_t = 64, value_parser = at_least_one)]
    pub max_new_tokens: usize,
    /// KV-cache positions [default: the model's max_position_embeddings].
    #[arg(long)]
    pub context: Option<usize>,
    /// How turns 2 and 3 run: on the KV cache of the earlier turns, or re-encoded from scratch.
    #[arg(long, value_enum, default_value_t = TurnsArg::KvCache)]
    pub turns: TurnsArg,
    #[command(flatten)]
    pub weights: WeightsArgs,
    #[command(flatten)]
    pub budget: VideoBudgetArgs,
}

impl PipelineArgs {
    pub fn options(&self) -> PipelineOptions {
        PipelineOptions {
            memory: self.memory.clone(),
            sources: self.sources.sources(),
            key: self.key.key(),
            weights: self.weights.format(),
            budget: self.budget.budget(),
            context: self.context,
            run: Options {
                k: if self.no_retrieval { 0 } else { self.k },
                max_new_tokens: self.max_new_tokens,
                turn_mode: self.turns.into(),
            },
        }
    }
}
