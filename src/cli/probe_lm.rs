//! `ragdrive probe lm`: logits for every position, for comparison with a reference.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use ragdrive::gpu::GpuContext;
use ragdrive::pipeline::probes::lm_logits;
use ragdrive::weights::write_f32_tensors;
use ragdrive_core::errln;

use super::args::WeightsArgs;
use super::inputs::prompt_ids;
use super::progress::Bars;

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
    #[command(flatten)]
    pub weights: WeightsArgs,
}

pub fn run(args: &ProbeLmArgs, adapter: Option<&str>) -> Result<()> {
    let ctx = GpuContext::new(adapter)?;
    let ids = prompt_ids(args.ids.as_deref(), args.ids_file.as_deref())?;
    let out = lm_logits(&ctx, &args.model, args.weights.format(), &ids, &Bars::loading())?;
    write_f32_tensors(&args.out, &[("logits", vec![out.positions, out.vocab], &out.logits)])?;
    errln!("wrote logits [{}, {}] to {}", out.positions, out.vocab, args.out.display());
    Ok(())
}
