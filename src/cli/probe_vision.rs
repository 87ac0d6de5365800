//! `ragdrive probe vision`: runs the video tower (and the projector, when the model has one)
//! on given pixels and writes what it computed, for checking against a reference.
//!
//! Input, one video: `--pixels`, a safetensors file with f32 `pixel_values` [frames, C, H, W]
//! (or `pixel_values_videos` [1, frames, C, H, W], as HF's processor names it), already
//! normalised; or `--frames DIR | FILE...` / `--video MP4`, preprocessed by `ragdrive-data`
//! (T = the tower's `num_frames`, else Video-LLaVA's 8, picked with floor(linspace); short
//! side scaled to `image_size`, centre crop, CLIP mean/std). Output (f32 safetensors,
//! written atomically):
//! - `hidden` [frames, tokens, width]: the config's feature layer, all tokens, CLS first;
//! - `pooled` [width]: mean over frames of post_layernorm(CLS of the last layer);
//! - `pooled_per_frame` [frames, width];
//! - `projected` [rows, llm_hidden] (only with a projector): the video's LLM rows under the
//!   video-token budget flags (`--video-cls keep --video-pool 1` for upstream's
//!   frames x tokens rows);
//! - `pixel_values` [frames, C, S, S]: the preprocessed input (with `--frames` / `--video`).

use std::path::PathBuf;

use anyhow::Result;

use super::pixel_input::PixelInput;
use super::video_budget::VideoBudgetArgs;

use super::WeightsArg;
use crate::gpu::GpuContext;
use crate::models::vision::VisionModel;
use crate::weights::write_f32_tensors;

/// Storage format of the weight matrices on the GPU.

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
    /// Tower directory of an original Video-LLaVA model (default: the config's `mm_video_tower`).
    #[arg(long)]
    pub video_tower: Option<PathBuf>,
    /// Weight storage on the GPU.
    #[arg(long, value_enum, default_value_t = WeightsArg::F32)]
    pub weights: WeightsArg,
    #[command(flatten)]
    pub budget: VideoBudgetArgs,
}

pub fn run(args: &ProbeVisionArgs, adapter: Option<&str>) -> Result<()> {
    let ctx = GpuContext::new(adapter)?;
    let model = VisionModel::open(&ctx, &args.model, args.video_tower.as_deref(), args.weights.into())?;
    let cfg = &model.tower.cfg;
    let (pixels, frames, preprocessed) = args.input.load(cfg)?;
    let tokens = model.projector.as_ref().map(|_| args.budget.budget().layout(cfg, frames)).transpose()?;
    let features = model.forward(&ctx, &pixels, frames, tokens.as_ref())?;
    let out = &features.tower;
    let mut tensors: Vec<(&str, Vec<usize>, &[f32])> = vec![
        ("hidden", vec![out.frames, out.tokens, out.width], &out.hidden),
        ("pooled", vec![out.width], &out.pooled),
        ("pooled_per_frame", vec![out.frames, out.width], &out.pooled_frames),
    ];
    let projected = match (&features.projected, &model.projector, &tokens) {
        (Some(data), Some(projector), Some(tokens)) => {
            Some((vec![tokens.rows_per_video(), projector.out_width()], data))
        }
        _ => None,
    };
    if let Some((shape, data)) = &projected {
        tensors.push(("projected", shape.clone(), data));
    }
    if preprocessed {
        tensors.push(("pixel_values", vec![frames, cfg.num_channels, cfg.image_size, cfg.image_size], &pixels));
    }
    write_f32_tensors(&args.out, &tensors)?;
    eprintln!(
        "{:?} tower: {frames} frames x {} tokens x {}{}; wrote {}",
        model.layout,
        out.tokens,
        out.width,
        projected.as_ref().map_or(String::new(), |(s, _)| format!(", projected {} x {}", s[0], s[1])),
        args.out.display()
    );
    Ok(())
}
