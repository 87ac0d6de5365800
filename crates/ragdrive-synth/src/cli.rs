//! `ragdrive data synth`: command-line arguments and entry point.

use crate::domain::Domain;
use crate::{synth, SynthOptions, DEFAULT_SIZE};
use anyhow::Result;
use clap::Args;
use ragdrive_core::outln;
use std::path::PathBuf;

/// Render procedural driving clips (8 frames, control signals, action and
/// justification) and write them as a clip manifest.
#[derive(Debug, Clone, Args)]
pub struct SynthArgs {
    /// Output directory (created if missing); gets manifest.jsonl and one folder per clip.
    #[arg(long)]
    pub out: PathBuf,
    /// Number of clips.
    #[arg(long)]
    pub clips: usize,
    /// Visual domain.
    #[arg(long, value_enum)]
    pub domain: Domain,
    /// Random seed; the same seed gives byte-identical output.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Frame width and height in pixels.
    #[arg(long, default_value_t = DEFAULT_SIZE)]
    pub size: u32,
}

pub fn run(args: &SynthArgs) -> Result<()> {
    let summary = synth(&SynthOptions {
        out: args.out.clone(),
        clips: args.clips,
        domain: args.domain,
        seed: args.seed,
        size: args.size,
    })?;
    let kinds: Vec<String> = summary.kinds.iter().map(|(k, n)| format!("{k} {n}")).collect();
    outln!(
        "wrote {} clips ({} frames, {}x{} px, domain {}) to {}",
        summary.clips,
        summary.frames,
        args.size,
        args.size,
        args.domain.name(),
        summary.manifest.display()
    );
    outln!("kinds: {}", kinds.join(", "));
    Ok(())
}
