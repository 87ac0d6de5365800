//! `ragdrive probe vision`: runs the video tower (and the projector, when the model has one)
//! on given pixels and writes what it computed, for checking against a reference.
//!
//! Input, one video: `--pixels`, a safetensors file with f32 `pixel_values` [frames, C, H, W]
//! (or `pixel_values_videos` [1, frames, C, H, W], as HF's processor names it), already
//! normalised; or `--frames DIR | FILE...` / `--video MP4`, preprocessed by `ragdrive-data`
//! (T = the tower's `num_frames`, else Video-LLaVA's 8, picked with floor(linspace); short
//! side scaled to `image_size`, centre crop, CLIP mean/std). Output (f32 safetensors,
//! written atomically): the tensors of `ragdrive::pipeline::probes::VisionProbe`
//! (`hidden`, `pooled`, `pooled_per_frame`, `projected` with a projector, under the
//! video-token budget flags, `--video-cls keep --video-pool 1` for upstream's
//! frames x tokens rows; `pixel_values` with `--frames` / `--video`).

use std::path::PathBuf;

use anyhow::Result;
use ragdrive::gpu::GpuContext;
use ragdrive::pipeline::probes::vision;
use ragdrive::weights::write_f32_tensors;
use ragdrive_core::errln;

use super::args::{probe_model, VideoBudgetArgs, VideoTowerArgs, WeightsArgs};
use super::inputs::PixelInput;

#[derive(clap::Args, Debug, Clone)]
#[command(group(clap::ArgGroup::new("video_input").required(true).args(["pixels", "frames", "video"])))]
pub struct ProbeVisionArgs {
    /// Model directory: HF video_llava, original Video-LLaVA, or a LanguageBind / CLIP tower.
    #[arg(long)]
    pub model: PathBuf,
    #[command(flatten)]
    pub input: PixelInput,
    /// Output safetensors file.
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub tower: VideoTowerArgs,
    #[command(flatten)]
    pub weights: WeightsArgs,
    #[command(flatten)]
    pub budget: VideoBudgetArgs,
}

pub fn run(args: &ProbeVisionArgs, adapter: Option<&str>) -> Result<()> {
    let ctx = GpuContext::new(adapter)?;
    let model = probe_model(&args.model, &args.tower, &args.weights, &args.budget);
    let probe = vision(&ctx, &model, &args.input.required()?)?;
    if let Some(note) = &probe.note {
        errln!("note: {note}");
    }
    write_f32_tensors(&args.out, &probe.tensors())?;
    errln!(
        "{:?} tower: {} frames x {} tokens x {}{}; wrote {}",
        probe.layout,
        probe.frames,
        probe.tokens,
        probe.width,
        probe.projected.as_ref().map_or(String::new(), |(s, _)| format!(", projected {} x {}", s[0], s[1])),
        args.out.display()
    );
    Ok(())
}
