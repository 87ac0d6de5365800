//! `ragdrive convert`: a model directory rewritten with safetensors weights
//! (`ragdrive::pipeline::convert`), with a progress bar and a summary of what was written.

use std::path::PathBuf;

use anyhow::Result;
use ragdrive::pipeline::convert::{convert, parse_size, ConvertOptions, DEFAULT_SHARD_BYTES};
use ragdrive_core::outln;

use super::progress::Bars;

#[derive(clap::Args, Debug, Clone)]
pub struct ConvertArgs {
    /// Model directory to read (safetensors or PyTorch .bin weights, single or sharded).
    #[arg(long)]
    pub model: PathBuf,
    /// Directory to write; must not exist or be empty, unless --force.
    #[arg(long)]
    pub out: PathBuf,
    /// Largest shard (e.g. 5GB, 500MB, 2GiB); above it the weights are sharded with an index.
    #[arg(long, value_parser = parse_size, default_value_t = DEFAULT_SHARD_BYTES)]
    pub shard_size: u64,
    /// Replace --out if it exists and is not empty (the whole directory).
    #[arg(long)]
    pub force: bool,
}

pub fn run(args: &ConvertArgs) -> Result<()> {
    let options = ConvertOptions { shard_bytes: args.shard_size, force: args.force };
    let done = convert(&args.model, &args.out, &options, &Bars::loading())?;
    outln!(
        "{}: {} tensors, {} bytes in {}; copied {}",
        args.out.display(),
        done.tensors,
        done.bytes,
        done.weight_files.join(", "),
        if done.copied.is_empty() { "nothing else".to_string() } else { done.copied.join(", ") }
    );
    for dir in &done.skipped_dirs {
        outln!("not copied: the directory {} (convert it on its own if it holds weights)", dir.display());
    }
    Ok(())
}
