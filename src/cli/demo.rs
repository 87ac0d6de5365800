//! `ragdrive demo`: the whole RA-ICL pipeline on the bundled assets (a tiny RAG-Driver
//! trained on a synthetic sunny-suburb domain, its retriever and memory, and held-out clips
//! of that domain and of an unseen rainy night city), offline, on the default adapter.
//!
//! Assets (`assets/`, see `assets/README.md` and `tools/demo_model/`):
//! - `model/`: the model in the original Video-LLaVA layout (LanguageBind tower in
//!   `model/video_tower/`), f16;
//! - `memory/`: the memory database (its `sources.json` names `../model` and `../retriever`);
//! - `retriever/`: the hybrid-embedding retriever the memory was embedded with;
//! - `demo.json`: the held-out clip sets, in order, with a description of each:
//!   `{"domains": [{"name", "description", "manifest"}]}` (manifest relative to assets/).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Args;
use ragdrive::gpu::GpuContext;
use ragdrive::pipeline::eval::{by_id, quick_scores, QuickScores};
use ragdrive::pipeline::open::{Pipeline, PipelineOptions};
use ragdrive::pipeline::report::{write_clips_report, GroundTruth, ReportFrames};
use ragdrive::pipeline::sources::MemorySources;
use ragdrive::pipeline::Options;
use ragdrive_core::outln;
use ragdrive_data::manifest::{read_manifest, Clip};
use serde::Deserialize;

use super::args::WeightsArgs;
use super::print::{print_inference, print_opened};
use super::progress::Bars;
use super::values::at_least_one;

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// The bundled assets [default: `assets/` of the ragdrive source tree, else ./assets].
    #[arg(long)]
    pub assets: Option<PathBuf>,
    /// Where to write the HTML report.
    #[arg(long, default_value = "demo-report.html")]
    pub report: PathBuf,
    /// Only the first N clips of each held-out set.
    #[arg(long)]
    pub clips: Option<usize>,
    /// Retrieved examples per clip.
    #[arg(long, default_value_t = 2)]
    pub k: usize,
    /// Most tokens per answer.
    #[arg(long, default_value_t = 40, value_parser = at_least_one)]
    pub max_new_tokens: usize,
    #[command(flatten)]
    pub weights: WeightsArgs,
}

#[derive(Deserialize)]
struct DemoDomain {
    name: String,
    description: String,
    manifest: PathBuf,
}

#[derive(Deserialize)]
struct DemoConfig {
    domains: Vec<DemoDomain>,
}

fn assets_dir(flag: Option<&Path>) -> Result<PathBuf> {
    if let Some(dir) = flag {
        return Ok(dir.to_path_buf());
    }
    let candidates = [Path::new(env!("CARGO_MANIFEST_DIR")).join("assets"), PathBuf::from("assets")];
    candidates.iter().find(|d| d.join("demo.json").is_file()).cloned().with_context(|| {
        format!(
            "no bundled assets found (looked for demo.json in {}); pass --assets DIR",
            candidates.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(", ")
        )
    })
}

/// BLEU-4, ROUGE-L and CIDEr of the action and justification answers and the control
/// errors of one clip set, one line each (METEOR needs Java and is left to `ragdrive eval`).
fn summary(s: &QuickScores) -> String {
    let mut out = String::new();
    for (name, c) in [("action", &s.action), ("justification", &s.justification)] {
        out.push_str(&format!(
            "  {name:<14} BLEU-4 {:>5.1}  ROUGE-L {:>5.1}  CIDEr {:>6.1}  (x100)\n",
            c.bleu[3] * 100.0,
            c.rouge_l * 100.0,
            c.cider * 100.0
        ));
    }
    let c = &s.control;
    let rmse = |r: Option<f64>| r.map_or("n/a".to_string(), |v| format!("{v:.2}"));
    out.push_str(&format!(
        "  control        speed RMSE {} m/s (A1.0 {:.0}%), course RMSE {} deg (A1.0 {:.0}%), {} unparsed\n",
        rmse(c.speed.rmse),
        c.speed.accuracy[2] * 100.0,
        rmse(c.course.rmse),
        c.course.accuracy[2] * 100.0,
        c.unparsed
    ));
    out
}

pub fn run(args: &DemoArgs, adapter: Option<&str>) -> Result<()> {
    let start = Instant::now();
    let assets = assets_dir(args.assets.as_deref())?;
    let config_path = assets.join("demo.json");
    let config: DemoConfig = serde_json::from_str(
        &std::fs::read_to_string(&config_path).with_context(|| format!("reading {}", config_path.display()))?,
    )
    .with_context(|| format!("parsing {}", config_path.display()))?;
    if config.domains.is_empty() {
        bail!("{}: no clip sets", config_path.display());
    }
    let options = PipelineOptions {
        memory: Some(assets.join("memory")),
        sources: MemorySources { model: Some(assets.join("model")), ..Default::default() },
        weights: args.weights.format(),
        run: Options { k: args.k, max_new_tokens: args.max_new_tokens, ..Default::default() },
        ..Default::default()
    };
    let ctx = GpuContext::new(adapter)?;
    let pipeline = Pipeline::open(&ctx, options, &Bars::loading())?;
    print_opened(&ctx, &pipeline);
    let scheduler = pipeline.scheduler(&ctx)?;
    let memory_len = pipeline.memory.as_ref().map_or(0, |m| m.len());
    outln!("ragdrive demo: {} (memory of {memory_len} explained clips, k = {})", assets.display(), args.k);
    let mut all_clips = Vec::new();
    let mut all_results = Vec::new();
    let mut summaries = String::new();
    for domain in &config.domains {
        let manifest = assets.join(&domain.manifest);
        let clips: Vec<Clip> = read_manifest(&manifest)?.into_iter().take(args.clips.unwrap_or(usize::MAX)).collect();
        outln!("\n=== {}: {} ({} clips)", domain.name, domain.description, clips.len());
        let mut results = Vec::new();
        for clip in &clips {
            outln!("\n--- {}", clip.id);
            let inference = scheduler.infer_clip(clip).with_context(|| format!("clip {:?}", clip.id))?;
            print_inference(&inference, &GroundTruth::of_clip(clip, true));
            results.push(inference);
        }
        let text = summary(&quick_scores(&clips, &by_id(&results))?);
        summaries.push_str(&format!("{} ({}):\n{text}", domain.name, domain.description));
        all_clips.extend(clips);
        all_results.extend(results);
    }
    outln!("\n=== summary\n{summaries}");
    let clip_refs: Vec<&Clip> = all_clips.iter().collect();
    write_clips_report(
        &args.report,
        "ragdrive demo: RA-ICL on the bundled tiny RAG-Driver",
        &format!("{} | {}", ctx.describe(), summaries.replace('\n', " ")),
        &ReportFrames::of(&pipeline),
        &clip_refs,
        &by_id(&all_results),
    )?;
    outln!("wrote {} ({} clips) in {:.1} s", args.report.display(), all_clips.len(), start.elapsed().as_secs_f64());
    Ok(())
}
