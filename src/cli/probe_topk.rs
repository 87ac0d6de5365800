//! `ragdrive probe topk`: exact cosine top-k of query rows against a matrix of rows, on
//! the GPU (`ragdrive::kernels::topk`).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use ragdrive::gpu::GpuContext;
use ragdrive::pipeline::probes::topk;
use ragdrive_core::outln;

use super::args::WeightsArg;

/// `ragdrive probe topk --db DB.safetensors --queries Q.safetensors -k K [--out OUT.json]`.
#[derive(Args, Debug)]
pub struct ProbeTopkArgs {
    /// safetensors file with tensor `db` [N, D] (f32, f16 or bf16).
    #[arg(long)]
    pub db: PathBuf,
    /// safetensors file with tensor `queries` [Q, D].
    #[arg(long)]
    pub queries: PathBuf,
    /// Hits per query (1..=32).
    #[arg(short = 'k', long = "k")]
    pub k: usize,
    /// Format of the database rows on the GPU (f32 or f16, as memories store them).
    #[arg(long, value_enum, default_value = "f32", alias = "storage")]
    pub weights: WeightsArg,
    /// Write the JSON here (atomically) instead of printing it.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(args: &ProbeTopkArgs, adapter: Option<&str>) -> Result<()> {
    let ctx = GpuContext::new(adapter)?;
    let result = topk(&ctx, &args.db, &args.queries, args.k, args.weights.into())?;
    let json = serde_json::to_string(&result).context("serialising the top-k result")?;
    match &args.out {
        Some(path) => Ok(ragdrive_core::atomic::write_atomic(path, format!("{json}\n").as_bytes())?),
        None => {
            outln!("{json}");
            Ok(())
        }
    }
}
