//! `ragdrive inspect`: a model directory's layout, parts, sizes and warnings
//! (`ragdrive::pipeline::inspect`), as text or JSON. Reads only configs and checkpoint
//! headers: no GPU.

use std::path::PathBuf;

use anyhow::Result;
use ragdrive::pipeline::inspect::inspect;
use ragdrive_core::outln;

use super::args::VideoTowerArgs;

#[derive(clap::Args, Debug, Clone)]
pub struct InspectArgs {
    /// Model directory: LLaMA, HF video_llava, original Video-LLaVA, or a LanguageBind / CLIP tower.
    #[arg(long)]
    pub model: PathBuf,
    #[command(flatten)]
    pub tower: VideoTowerArgs,
    /// Print the report as one JSON object.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: &InspectArgs) -> Result<()> {
    let report = inspect(&args.model, args.tower.video_tower.as_deref())?;
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        for line in report.lines() {
            outln!("{line}");
        }
    }
    Ok(())
}
