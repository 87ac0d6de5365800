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

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Args;
use ragdrive_data::manifest::{read_manifest, Clip};
use ragdrive_data::prompt::control_answer;
use ragdrive_metrics::caption::{score_captions, CaptionSegment};
use ragdrive_metrics::signal::score_signals;
use serde::Deserialize;

use super::eval::write_eval_report;
use super::infer::print_inference;
use super::ra_icl::PipelineArgs;
use super::video_budget::VideoBudgetArgs;
use crate::gpu::GpuContext;
use crate::pipeline::report::GroundTruth;
use crate::pipeline::{Inference, TurnMode};
use crate::retrieval::RetrievalKey;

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
    #[arg(long, default_value_t = 40)]
    pub max_new_tokens: usize,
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
fn summary(clips: &[Clip], results: &HashMap<&str, &Inference>) -> Result<String> {
    let mut out = String::new();
    type Answer = (&'static str, fn(&Inference) -> &str, fn(&Clip) -> Option<&str>);
    let answers: [Answer; 2] = [
        ("action", |r| &r.action, |c| c.action.as_deref()),
        ("justification", |r| &r.justification, |c| c.justification.as_deref()),
    ];
    for (name, answer, truth) in answers {
        let segments: Vec<CaptionSegment> = clips
            .iter()
            .map(|c| CaptionSegment {
                hypothesis: answer(results[c.id.as_str()]).to_string(),
                references: vec![truth(c).unwrap_or_default().to_string()],
            })
            .collect();
        let s = score_captions(&segments, None)?;
        out.push_str(&format!(
            "  {name:<14} BLEU-4 {:>5.1}  ROUGE-L {:>5.1}  CIDEr {:>6.1}  (x100)\n",
            s.bleu[3] * 100.0,
            s.rouge_l * 100.0,
            s.cider * 100.0
        ));
    }
    let triples: Vec<(String, String, String)> = clips
        .iter()
        .map(|c| (c.id.clone(), results[c.id.as_str()].control.clone(), control_answer(&c.signals)))
        .collect();
    let s = score_signals(&triples)?;
    let rmse = |r: Option<f64>| r.map_or("n/a".to_string(), |v| format!("{v:.2}"));
    out.push_str(&format!(
        "  control        speed RMSE {} m/s (A1.0 {:.0}%), course RMSE {} deg (A1.0 {:.0}%), {} unparsed\n",
        rmse(s.speed.rmse),
        s.speed.accuracy[2] * 100.0,
        rmse(s.course.rmse),
        s.course.accuracy[2] * 100.0,
        s.unparsed
    ));
    Ok(out)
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
    let pipeline = PipelineArgs {
        model: Some(assets.join("model")),
        memory: Some(assets.join("memory")),
        retriever: None,
        video_tower: None,
        k: args.k,
        no_retrieval: args.k == 0,
        key: RetrievalKey::Hybrid,
        max_new_tokens: args.max_new_tokens,
        context: None,
        turns: TurnMode::KvCache,
        weights: None,
        budget: VideoBudgetArgs::default(),
    };
    let ctx = GpuContext::new(adapter)?;
    let opened = pipeline.open(&ctx)?;
    let scheduler = pipeline.scheduler(&ctx, &opened)?;
    let memory_len = opened.memory.as_ref().map_or(0, |m| m.len());
    println!("ragdrive demo: {} (memory of {memory_len} explained clips, k = {})", assets.display(), args.k);
    let mut all_clips = Vec::new();
    let mut all_results = Vec::new();
    let mut summaries = String::new();
    for domain in &config.domains {
        let manifest = assets.join(&domain.manifest);
        let clips: Vec<Clip> = read_manifest(&manifest)?.into_iter().take(args.clips.unwrap_or(usize::MAX)).collect();
        println!("\n=== {}: {} ({} clips)", domain.name, domain.description, clips.len());
        let mut results = Vec::new();
        for clip in &clips {
            println!("\n--- {}", clip.id);
            let inference = scheduler.infer_clip(clip).with_context(|| format!("clip {:?}", clip.id))?;
            let truth = GroundTruth {
                action: clip.action.clone(),
                justification: clip.justification.clone(),
                control: Some(control_answer(&clip.signals)),
            };
            print_inference(&inference, &truth);
            results.push(inference);
        }
        let by_id: HashMap<&str, &Inference> =
            results.iter().filter_map(|r| r.id.as_deref().map(|id| (id, r))).collect();
        let text = summary(&clips, &by_id)?;
        summaries.push_str(&format!("{} ({}):\n{text}", domain.name, domain.description));
        all_clips.extend(clips);
        all_results.extend(results);
    }
    println!("\n=== summary\n{summaries}");
    let by_id: HashMap<&str, &Inference> =
        all_results.iter().filter_map(|r| r.id.as_deref().map(|id| (id, r))).collect();
    let clip_refs: Vec<&Clip> = all_clips.iter().collect();
    write_eval_report(
        &args.report,
        "ragdrive demo: RA-ICL on the bundled tiny RAG-Driver",
        &opened,
        &clip_refs,
        &by_id,
        &format!("{} | {}", ctx.describe(), summaries.replace('\n', " ")),
    )?;
    println!("wrote {} ({} clips) in {:.1} s", args.report.display(), all_clips.len(), start.elapsed().as_secs_f64());
    Ok(())
}
