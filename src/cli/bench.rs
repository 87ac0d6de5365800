//! `ragdrive bench`: the adapter's figures with a model directory or a model shape of random
//! weights, as a table or one JSON object (`ragdrive::pipeline::bench`).

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, ValueEnum};
use ragdrive::gpu::GpuContext;
use ragdrive::pipeline::bench::rss_limit::per_weight_byte;
use ragdrive::pipeline::bench::shapes::ModelShape;
use ragdrive::pipeline::bench::{run, BenchModel, BenchOptions, BenchReport};
use ragdrive_core::{errln, outln};

use super::args::WeightsArgs;
use super::progress::Bars;
use super::values::at_least_one;

/// A model shape of random weights.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ShapeArg {
    /// Vicuna-7B (32 layers) with the LanguageBind ViT-L/14 tower.
    #[value(name = "7b")]
    SevenB,
    /// Vicuna-7B cut to 2 layers.
    #[value(name = "7b-2l")]
    SevenB2,
    /// Vicuna-7B cut to 8 layers.
    #[value(name = "7b-8l")]
    SevenB8,
    /// The bundled demo model (assets/model) and its tower.
    Tiny,
}

impl ShapeArg {
    fn shape(self) -> (ModelShape, Option<usize>) {
        match self {
            ShapeArg::SevenB => (ModelShape::SevenB, None),
            ShapeArg::SevenB2 => (ModelShape::SevenB, Some(2)),
            ShapeArg::SevenB8 => (ModelShape::SevenB, Some(8)),
            ShapeArg::Tiny => (ModelShape::Tiny, None),
        }
    }
}

#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Model directory to measure [default: random weights of --shape, built in memory].
    #[arg(long, conflicts_with_all = ["shape", "layers"])]
    pub model: Option<PathBuf>,
    /// Shape of the random model.
    #[arg(long, value_enum, default_value_t = ShapeArg::SevenB)]
    pub shape: ShapeArg,
    /// Decoder layers of the random model, instead of the shape's count.
    #[arg(long, value_parser = at_least_one)]
    pub layers: Option<usize>,
    /// Prompt tokens of the prefill test (pp; 0 skips it).
    #[arg(short = 'p', long = "prompt-tokens", default_value_t = 512)]
    pub prompt_tokens: usize,
    /// Tokens of the decode test (tg; 0 skips it).
    #[arg(short = 'n', long = "gen-tokens", default_value_t = 32)]
    pub gen_tokens: usize,
    #[command(flatten)]
    pub weights: WeightsArgs,
    /// Also time the video tower on one clip (8 frames).
    #[arg(long)]
    pub tower: bool,
    /// Also time top-2 retrieval over a random memory of N x 1024 embeddings.
    #[arg(long, value_name = "N", value_parser = at_least_one)]
    pub topk: Option<usize>,
    /// Also time an RA-ICL query: 3 videos of projected rows + 700 text tokens in one
    /// prefill, then 3 answers of 20 tokens.
    #[arg(long)]
    pub ra_icl: bool,
    /// Timed runs of each test, after one warm-up.
    #[arg(long, default_value_t = 3, value_parser = at_least_one)]
    pub reps: usize,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
}

pub fn run_bench(args: &BenchArgs, adapter: Option<&str>) -> Result<()> {
    let ctx = GpuContext::new(adapter)?;
    let model = match &args.model {
        Some(dir) => BenchModel::Dir(dir.clone()),
        None => {
            let (shape, layers) = args.shape.shape();
            BenchModel::Random { shape, layers: args.layers.or(layers) }
        }
    };
    let opts = BenchOptions {
        model,
        weights: args.weights.format(),
        prompt_tokens: args.prompt_tokens,
        gen_tokens: args.gen_tokens,
        reps: args.reps,
        tower: args.tower,
        topk_rows: args.topk,
        ra_icl: args.ra_icl,
    };
    if !args.json {
        errln!("{}", ctx.describe());
    }
    let report = run(&ctx, &opts, &Bars::shown_if(!args.json))?;
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_table(&report);
    }
    Ok(())
}

fn gib(bytes: u64) -> String {
    format!("{:.2} GiB", bytes as f64 / (1u64 << 30) as f64)
}

fn print_table(r: &BenchReport) {
    outln!("adapter  {} ({}, {}), driver {}", r.adapter, r.backend, r.device_type, r.driver);
    outln!(
        "kernels  {}, matvec {} from {} input, weights in {}s, f16 loads {}",
        r.kernels,
        r.matvec,
        r.matvec_input,
        r.weight_storage,
        r.f16_loads
    );
    outln!(
        "model    {}, {} weights, {} of matrices ({} in all), on the GPU in {:.2} s ({:.2} GB/s)",
        r.model,
        r.weights,
        gib(r.weight_bytes),
        gib(r.loaded_weight_bytes),
        r.load_s,
        r.load_gb_per_s,
    );
    let rss = |b: Option<u64>| b.map_or("unknown".to_string(), gib);
    let verdict = r
        .load_rss_fraction_of_limit
        .map_or(String::new(), |f| format!(": {f:.2} of it, {}", if f <= 1.0 { "within" } else { "over" }));
    outln!(
        "memory   peak RSS {} once loaded, {} at the end; load limit {} (weights x {} + 1 GB){verdict}",
        rss(r.load_peak_rss_bytes),
        rss(r.peak_rss_bytes),
        gib(r.rss_limit_bytes),
        per_weight_byte(&r.device_type),
    );
    outln!(
        "limits   buffer copy {:.2} GB/s (read + written), weight reads {:.2} GB/s (from a {}), FMA peak {:.1} GFLOPS (f32)",
        r.limits.copy_gb_per_s,
        r.limits.weight_read_gb_per_s,
        r.weight_storage,
        r.limits.fma_gflops
    );
    outln!("");
    outln!("| test | rate | stddev | effective | fraction of limit |");
    outln!("| --- | --- | --- | --- | --- |");
    if let (Some(t), Some(sd), Some(g), Some(f)) =
        (r.pp_tokens_per_s, r.pp_stddev, r.pp_matmul_gflops, r.pp_fraction_of_fma_peak)
    {
        outln!("| pp{} | {t:.2} tokens/s | {sd:.2} | {g:.1} GFLOPS (matmul) | {f:.3} of FMA peak |", r.pp_tokens);
    }
    if let (Some(t), Some(sd), Some(g), Some(f), Some(fr)) = (
        r.tg_tokens_per_s,
        r.tg_stddev,
        r.tg_weight_gb_per_s,
        r.tg_fraction_of_copy_bandwidth,
        r.tg_fraction_of_weight_reads,
    ) {
        outln!(
            "| tg{} | {t:.2} tokens/s | {sd:.2} | {g:.2} GB/s (weights) | {f:.3} of copy bandwidth, {fr:.3} of weight reads |",
            r.tg_tokens
        );
    }
    if let Some(t) = &r.tower {
        outln!(
            "| tower {} layers x {} wide, {} frames of {} px | {:.3} clips/s | {:.3} | | |",
            t.layers,
            t.width,
            t.frames,
            t.image_size,
            t.clips_per_s.median,
            t.clips_per_s.stddev
        );
    }
    if let Some(t) = &r.topk {
        outln!(
            "| top-{} of {} x {} ({}) | {:.2} queries/s | {:.2} | {:.2} GB/s (embeddings) | {:.3} of copy bandwidth |",
            t.k,
            t.rows,
            t.dim,
            t.format,
            t.queries_per_s.median,
            t.queries_per_s.stddev,
            t.gb_per_s,
            t.gb_per_s / r.limits.copy_gb_per_s
        );
    }
    if let Some(q) = &r.ra_icl {
        let s = &q.shape;
        outln!(
            "| RA-ICL {} videos x {} rows + {} tokens, {} answers of {} | {:.2} s (prefill {:.2} s, answers {:.2} s) | | {:.2} tokens/s prefill | |",
            s.videos,
            s.rows_per_video,
            s.text_tokens,
            s.turns,
            s.answer_tokens,
            q.total_s,
            q.prefill_s,
            q.answers_s,
            q.prefill_tokens_per_s
        );
    }
}
