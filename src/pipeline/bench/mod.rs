//! `ragdrive bench`: what an adapter does with ragdrive, in the manner of llama-bench
//! (docs/benchmarks.md). A model directory, or random weights of a named shape built in
//! memory; prefill (`pp`) and decode (`tg`) rates with their spread, load time and peak
//! memory, and the same run's measured limits of the adapter (copy bandwidth, weight-read
//! peak, FMA peak) to put the rates in proportion; optionally the video tower, top-k
//! retrieval and an RA-ICL query's shape.

pub mod limits;
pub mod llm;
pub mod parts;
pub mod rss_limit;
pub mod shapes;
pub mod stats;

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Result};
use serde::Serialize;

use crate::gpu::{GpuContext, WeightFormat};
use crate::models::llama::{choose_format, LanguageModel, Llama};
use crate::models::model_dir::ModelDir;
use crate::models::var_builder::VarBuilder;
use crate::models::video_features::VideoTokenBudget;
use crate::models::vision::{VisionConfig, VisionModel, VisionTower};
use crate::progress::Progress;
use crate::weights::random::RandomWeights;
use limits::Limits;
use llm::{RaIclShape, RaIclTimes};
use parts::{TopkFigures, TowerFigures};
use shapes::{llama_tensors, tower_tensors, ModelShape};

/// Which model to measure.
#[derive(Clone, Debug)]
pub enum BenchModel {
    /// A model directory (its decoder; its video tower for `tower`).
    Dir(PathBuf),
    /// Random weights of a shape, `layers` decoder layers instead of the shape's own count.
    Random { shape: ModelShape, layers: Option<usize> },
}

#[derive(Clone, Debug)]
pub struct BenchOptions {
    pub model: BenchModel,
    /// None: the adapter's default ([`choose_format`]).
    pub weights: Option<WeightFormat>,
    /// Prompt tokens of the prefill test (0 skips it).
    pub prompt_tokens: usize,
    /// Tokens of the decode test (0 skips it).
    pub gen_tokens: usize,
    /// Timed runs of each test, after one warm-up.
    pub reps: usize,
    pub tower: bool,
    /// Rows of the random memory for the top-k test.
    pub topk_rows: Option<usize>,
    /// Time an RA-ICL query's shape.
    pub ra_icl: bool,
}

/// One run's figures; `--json` prints this object.
#[derive(Clone, Debug, Serialize)]
pub struct BenchReport {
    pub adapter: String,
    pub driver: String,
    pub backend: String,
    pub device_type: String,
    /// The kernel policy's choices: family, matrix-vector reduction and input, f16 loads
    /// (Debug names), weight storage (`buffer` or `texture`).
    pub kernels: String,
    pub matvec: String,
    pub matvec_input: String,
    pub f16_loads: String,
    pub weight_storage: &'static str,
    /// Whether the device has SHADER_F16 (`RAGDRIVE_F16=native` can run).
    pub shader_f16: bool,
    /// The model directory, or `random <shape>`.
    pub model: String,
    pub weights: &'static str,
    pub layers: usize,
    pub hidden_size: usize,
    /// Bytes of decoder weight matrices on the GPU (what one decode step reads).
    pub weight_bytes: u64,
    /// Bytes of every decoder weight on the GPU (`weight_bytes`, an untied embedding table,
    /// the norms): what loading moves.
    pub loaded_weight_bytes: u64,
    /// Seconds to build the decoder on the GPU (read a directory, or generate random weights).
    pub load_s: f64,
    /// `loaded_weight_bytes / load_s`, in GB/s.
    pub load_gb_per_s: f64,
    /// Peak resident memory of the process (VmHWM) once the decoder is loaded; null where
    /// unknown.
    pub load_peak_rss_bytes: Option<u64>,
    /// What `load_peak_rss_bytes` should stay under: `loaded_weight_bytes` x 1.3 + 1 GB on
    /// CPU and integrated adapters, x 0.3 + 1 GB on discrete ones (`rss_limit`).
    pub rss_limit_bytes: u64,
    /// `load_peak_rss_bytes / rss_limit_bytes` (over 1: over the limit).
    pub load_rss_fraction_of_limit: Option<f64>,
    /// Peak resident memory of the process (VmHWM) at the end of the run; null where unknown.
    pub peak_rss_bytes: Option<u64>,
    pub reps: usize,
    pub limits: Limits,
    pub pp_tokens: usize,
    pub pp_tokens_per_s: Option<f64>,
    pub pp_stddev: Option<f64>,
    /// Matrix-product GFLOPS of the prefill (2 x weights x tokens, attention not counted).
    pub pp_matmul_gflops: Option<f64>,
    pub pp_fraction_of_fma_peak: Option<f64>,
    pub tg_tokens: usize,
    pub tg_tokens_per_s: Option<f64>,
    pub tg_stddev: Option<f64>,
    /// Weight bytes read per second while decoding, in GB/s.
    pub tg_weight_gb_per_s: Option<f64>,
    pub tg_fraction_of_copy_bandwidth: Option<f64>,
    /// `tg_weight_gb_per_s` over the weight-read peak (`limits.weight_read_gb_per_s`).
    pub tg_fraction_of_weight_reads: Option<f64>,
    pub tower: Option<TowerFigures>,
    pub topk: Option<TopkFigures>,
    pub ra_icl: Option<RaIclTimes>,
}

/// The decoder and, when asked, the video tower, with the seconds the decoder took to build
/// and the peak RSS then.
struct Loaded {
    llama: Llama,
    tower: Option<VisionTower>,
    load_s: f64,
    load_peak_rss: Option<u64>,
    name: String,
    /// Rows per video of the RA-ICL query at the default budget.
    rows_per_video: usize,
}

/// Rows per video of a tower at the default video-token budget (CLS dropped, 2 x 2
/// pooling, all frames: 512 for ViT-L/14 at 224 px).
fn default_rows_per_video(tower: &VisionConfig) -> Result<usize> {
    Ok(VideoTokenBudget::default().layout(tower, tower.frames_per_video())?.rows_per_video())
}

fn load(ctx: &GpuContext, opts: &BenchOptions, format: WeightFormat, progress: &dyn Progress) -> Result<Loaded> {
    match &opts.model {
        BenchModel::Dir(path) => {
            let dir = ModelDir::open(path, None)?;
            let start = Instant::now();
            let lm = LanguageModel::load(ctx, &dir, format, progress)?;
            let load_s = start.elapsed().as_secs_f64();
            let load_peak_rss = stats::peak_rss_bytes();
            let tower = if opts.tower { Some(VisionModel::load(ctx, &dir, format)?.tower) } else { None };
            // A plain LLaMA directory has no tower: Video-LLaVA-7B's then.
            let rows_per_video = default_rows_per_video(dir.vision().unwrap_or(&ModelShape::SevenB.tower()))?;
            let name = path.display().to_string();
            Ok(Loaded { llama: lm.model, tower, load_s, load_peak_rss, name, rows_per_video })
        }
        BenchModel::Random { shape, layers } => {
            let cfg = shape.llama(*layers);
            if cfg.num_layers == 0 {
                bail!("--layers 0: the decoder needs at least one layer");
            }
            let start = Instant::now();
            let weights = RandomWeights::new(llama_tensors(&cfg), 0)?;
            progress.start("random weights", Llama::tensor_count(&cfg));
            let llama = Llama::load(&VarBuilder::random(ctx, &weights, format).with_progress(progress), cfg);
            progress.finish();
            let llama = llama?;
            let load_s = start.elapsed().as_secs_f64();
            let load_peak_rss = stats::peak_rss_bytes();
            let tower_cfg = shape.tower();
            let rows_per_video = default_rows_per_video(&tower_cfg)?;
            let tower = if opts.tower {
                let weights = RandomWeights::new(tower_tensors(&tower_cfg), 1)?;
                Some(VisionTower::load(&VarBuilder::random(ctx, &weights, format), tower_cfg)?)
            } else {
                None
            };
            let name = format!("random {shape:?} ({} layers)", llama.cfg.num_layers).to_lowercase();
            Ok(Loaded { llama, tower, load_s, load_peak_rss, name, rows_per_video })
        }
    }
}

/// Runs one test as a job of one step on `progress`.
fn stage<T>(progress: &dyn Progress, name: &str, test: impl FnOnce() -> Result<T>) -> Result<T> {
    progress.start(name, 1);
    let result = test();
    progress.advance(1, "");
    progress.finish();
    result
}

/// Runs the tests `opts` asks for on `ctx`, reporting each stage to `progress`.
pub fn run(ctx: &GpuContext, opts: &BenchOptions, progress: &dyn Progress) -> Result<BenchReport> {
    if opts.reps == 0 {
        bail!("--reps 0: at least one timed run is needed");
    }
    let format = choose_format(ctx, opts.weights);
    let loaded = load(ctx, opts, format, progress)?;
    let model = &loaded.llama;
    let limits = stage(progress, "adapter limits", || limits::measure(ctx, opts.reps.max(3)))?;
    let weight_bytes = model.weight_bytes();
    let loaded_weight_bytes = model.loaded_bytes();
    let rss_limit_bytes = rss_limit::rss_limit_bytes(loaded_weight_bytes, &ctx.adapter.device_type);
    let pp = (opts.prompt_tokens > 0)
        .then(|| stage(progress, "prefill", || llm::prefill(ctx, model, opts.prompt_tokens, opts.reps)))
        .transpose()?;
    let tg = (opts.gen_tokens > 0)
        .then(|| stage(progress, "decode", || llm::decode(ctx, model, opts.gen_tokens, opts.reps)))
        .transpose()?;
    let tower = loaded.tower.as_ref().map(|t| stage(progress, "video tower", || parts::tower(ctx, t, opts.reps)));
    let topk = opts.topk_rows.map(|rows| stage(progress, "top-k", || parts::topk_memory(ctx, rows, opts.reps)));
    let ra_icl = opts.ra_icl.then(|| {
        let shape = RaIclShape::rag_driver(loaded.rows_per_video);
        stage(progress, "RA-ICL query", || llm::ra_icl(ctx, model, shape, opts.reps))
    });
    // 2 flops per weight: every layer matrix once per token, the head once (last row).
    let cfg = &model.cfg;
    let layer_weights = (cfg.num_layers
        * cfg.hidden_size
        * (2 * cfg.q_width() + 2 * cfg.kv_width() + 3 * cfg.intermediate_size)) as f64;
    let head_weights = (cfg.vocab_size * cfg.hidden_size) as f64;
    let pp_gflops = pp.map(|r| {
        let p = opts.prompt_tokens as f64;
        2.0 * (layer_weights * p + head_weights) / (p / r.median) / 1e9
    });
    let tg_gbs = tg.map(|r| weight_bytes as f64 * r.median / 1e9);
    let a = &ctx.adapter;
    Ok(BenchReport {
        adapter: a.name.clone(),
        driver: format!("{} {}", a.driver, a.driver_info).trim().to_string(),
        backend: a.backend.clone(),
        device_type: a.device_type.clone(),
        kernels: format!("{:?}", ctx.policy.family),
        matvec: format!("{:?}", ctx.policy.matvec),
        matvec_input: format!("{:?}", ctx.policy.matvec_input),
        f16_loads: format!("{:?}", ctx.policy.f16_loads),
        weight_storage: ctx.policy.weight_storage.name(),
        shader_f16: ctx.device.features().contains(wgpu::Features::SHADER_F16),
        model: loaded.name.clone(),
        weights: format.variant_name(),
        layers: model.cfg.num_layers,
        hidden_size: model.cfg.hidden_size,
        weight_bytes,
        loaded_weight_bytes,
        load_s: loaded.load_s,
        load_gb_per_s: loaded_weight_bytes as f64 / loaded.load_s / 1e9,
        load_peak_rss_bytes: loaded.load_peak_rss,
        rss_limit_bytes,
        load_rss_fraction_of_limit: loaded.load_peak_rss.map(|b| b as f64 / rss_limit_bytes as f64),
        peak_rss_bytes: stats::peak_rss_bytes(),
        reps: opts.reps,
        limits,
        pp_tokens: opts.prompt_tokens,
        pp_tokens_per_s: pp.map(|r| r.median),
        pp_stddev: pp.map(|r| r.stddev),
        pp_matmul_gflops: pp_gflops,
        pp_fraction_of_fma_peak: pp_gflops.map(|g| g / limits.fma_gflops),
        tg_tokens: opts.gen_tokens,
        tg_tokens_per_s: tg.map(|r| r.median),
        tg_stddev: tg.map(|r| r.stddev),
        tg_weight_gb_per_s: tg_gbs,
        tg_fraction_of_copy_bandwidth: tg_gbs.map(|g| g / limits.copy_gb_per_s),
        tg_fraction_of_weight_reads: tg_gbs.map(|g| g / limits.weight_read_gb_per_s),
        tower: tower.transpose()?,
        topk: topk.transpose()?,
        ra_icl: ra_icl.transpose()?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The RA-ICL query's videos at the default budget: 512 rows per 7B video (8 frames of
    /// an 8 x 8 pooled grid), 32 per demo video.
    #[test]
    fn rows_per_video_at_the_default_budget() {
        assert_eq!(default_rows_per_video(&ModelShape::SevenB.tower()).unwrap(), 512);
        assert_eq!(default_rows_per_video(&ModelShape::Tiny.tower()).unwrap(), 32);
        assert_eq!(RaIclShape::rag_driver(512).positions(), 3 * 512 + 700 + 3 * (16 + 20));
    }
}
