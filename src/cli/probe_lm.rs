//! `ragdrive probe lm`: logits for every position, for comparison with a reference.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use super::progress::Bars;
use super::{ids_from_args, WeightsArg};
use crate::gpu::{GpuContext, WeightFormat};
use crate::models::llama::{LanguageModel, Sampling, Segment, Session};
use crate::weights::write_f32_tensors;

#[derive(Debug, Args)]
pub struct ProbeLmArgs {
    #[arg(long)]
    pub model: PathBuf,
    /// Token ids, comma-separated.
    #[arg(long)]
    pub ids: Option<String>,
    /// safetensors file with an int64 tensor `ids`.
    #[arg(long)]
    pub ids_file: Option<PathBuf>,
    /// Output safetensors file with f32 `logits` [n_tokens, vocab].
    #[arg(long)]
    pub out: PathBuf,
    /// Weight storage on the GPU (default f32 here: probes are for parity checks).
    #[arg(long, value_enum, default_value = "f32")]
    pub weights: WeightsArg,
}

pub fn run(args: &ProbeLmArgs, adapter: Option<&str>) -> Result<()> {
    let ctx = GpuContext::new(adapter)?;
    let lm = LanguageModel::open(&ctx, &args.model, WeightFormat::from(args.weights), &Bars::loading())?;
    let ids = ids_from_args(args.ids.as_deref(), args.ids_file.as_deref())?;
    let mut session = Session::new(&ctx, &lm.model, lm.model.cfg.max_position_embeddings, Sampling::default())?;
    session.prefill(&[Segment::Tokens(&ids)])?;
    let logits = session.logits(ids.len())?;
    write_f32_tensors(&args.out, &[("logits", vec![ids.len(), lm.model.cfg.vocab_size], &logits)])?;
    eprintln!("wrote logits [{}, {}] to {}", ids.len(), lm.model.cfg.vocab_size, args.out.display());
    Ok(())
}
