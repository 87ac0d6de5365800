//! `ragdrive eval`: RA-ICL over a test manifest, scored like the paper.
//!
//! Writes into `--out`:
//! - `run.json`: what produced the results (model fingerprint, memory, k, key, budget, ...);
//!   resuming with other settings is an error rather than a silent mix;
//! - `results.jsonl`: one inference per finished clip, rewritten atomically after each
//!   clip, so an interrupted run keeps its finished clips and skips them on restart;
//! - `pred_action.json`, `pred_justification.json`, `pred_control_signal.json` and the
//!   matching `ref_*.json` (`[{"image_id", "caption"}]`, the scorer's format);
//! - `metrics.json`: the scores of the three, as `ragdrive score --json` gives them.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use ragdrive_data::manifest::Clip;
use ragdrive_data::prompt::control_answer;
use ragdrive_metrics::{score_files, Kind};
use serde::Serialize;
use serde_json::{json, Value};

use super::memory::ManifestClips;
use super::ra_icl::PipelineArgs;
use crate::gpu::GpuContext;
use crate::io::write_atomic;
use crate::pipeline::report::{example_frames, write_report, GroundTruth, ReportItem};
use crate::pipeline::{Inference, Query, Scheduler};

#[derive(Args, Debug)]
pub struct EvalArgs {
    #[command(flatten)]
    pub pipeline: PipelineArgs,
    /// Test manifest (JSON lines; every clip needs its action and justification).
    #[arg(long)]
    pub data: PathBuf,
    /// Output directory (created; an earlier run of the same settings is resumed).
    #[arg(long)]
    pub out: PathBuf,
    /// Only the first N clips of the manifest.
    #[arg(long)]
    pub limit: Option<usize>,
    /// METEOR 1.5 jar (else $RAGDRIVE_METEOR_JAR or a pycocoevalcap install).
    #[arg(long)]
    pub meteor_jar: Option<PathBuf>,
    /// Also write a self-contained HTML page of every clip.
    #[arg(long)]
    pub report: Option<PathBuf>,
}

const RESULTS: &str = "results.jsonl";
const RUN: &str = "run.json";

/// Everything that changes the answers (compared on resume).
#[derive(Serialize)]
struct RunConfig {
    model_fingerprint: String,
    memory: Option<String>,
    memory_generation: Option<u64>,
    k: usize,
    key: String,
    turns: String,
    video_budget: String,
    max_new_tokens: usize,
    context: usize,
    data: String,
}

fn run_config(args: &EvalArgs, scheduler: &Scheduler) -> Value {
    let memory = scheduler.retrieval.as_ref().map(|r| r.memory);
    let p = &args.pipeline;
    serde_json::to_value(RunConfig {
        model_fingerprint: scheduler.model.vision.fingerprint.clone(),
        memory: memory.map(|m| m.dir().display().to_string()),
        memory_generation: memory.map(|m| m.generation()),
        k: scheduler.options.k,
        key: if scheduler.options.k == 0 { "none".into() } else { p.key.to_string() },
        turns: format!("{:?}", p.turns),
        video_budget: format!("{:?}", p.budget.budget()),
        max_new_tokens: p.max_new_tokens,
        context: scheduler.context,
        data: std::fs::canonicalize(&args.data).unwrap_or(args.data.clone()).display().to_string(),
    })
    .expect("plain data serialises")
}

/// Finished clips: each result with its line of `results.jsonl` as written (kept verbatim
/// when the file is rewritten).
struct Finished {
    lines: Vec<String>,
    results: Vec<Inference>,
}

impl Finished {
    fn push(&mut self, result: Inference) -> Result<()> {
        self.lines.push(serde_json::to_string(&result)?);
        self.results.push(result);
        Ok(())
    }

    fn save(&self, out: &Path) -> Result<()> {
        let mut text = String::new();
        for line in &self.lines {
            text.push_str(line);
            text.push('\n');
        }
        write_atomic(&out.join(RESULTS), text.as_bytes())
    }
}

/// The run's directory: creates it with `run.json`, or checks that the stored settings are
/// these, and loads the finished results.
fn open_out(out: &Path, config: &Value) -> Result<Finished> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let run_path = out.join(RUN);
    if run_path.exists() {
        let text = std::fs::read_to_string(&run_path).with_context(|| format!("reading {}", run_path.display()))?;
        let stored: Value = serde_json::from_str(&text).with_context(|| format!("parsing {}", run_path.display()))?;
        if &stored != config {
            bail!(
                "{} holds results of other settings ({}); these are {}; use another --out or delete it",
                out.display(),
                stored,
                config
            );
        }
    } else {
        write_atomic(&run_path, format!("{}\n", serde_json::to_string_pretty(config)?).as_bytes())?;
    }
    let mut finished = Finished { lines: Vec::new(), results: Vec::new() };
    let path = out.join(RESULTS);
    if !path.exists() {
        return Ok(finished);
    }
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let result = serde_json::from_str(line).with_context(|| {
            format!("{}:{}: not a result line (delete the file to start over)", path.display(), i + 1)
        })?;
        finished.lines.push(line.to_string());
        finished.results.push(result);
    }
    Ok(finished)
}

fn caption_file(entries: impl Iterator<Item = (String, String)>) -> Vec<u8> {
    let list: Vec<Value> = entries.map(|(id, caption)| json!({ "image_id": id, "caption": caption })).collect();
    let mut text = serde_json::to_string_pretty(&list).expect("plain data serialises");
    text.push('\n');
    text.into_bytes()
}

/// Writes the prediction and reference files and `metrics.json`; prints the tables.
fn score(out: &Path, clips: &[&Clip], results: &HashMap<&str, &Inference>, meteor_jar: Option<&Path>) -> Result<()> {
    type Field = fn(&Inference) -> &str;
    let fields: [(&str, Field, Kind); 3] = [
        ("action", |r| &r.action, Kind::Caption),
        ("justification", |r| &r.justification, Kind::Caption),
        ("control_signal", |r| &r.control, Kind::Signal),
    ];
    let mut metrics = serde_json::Map::new();
    for (name, field, kind) in fields {
        let pred = out.join(format!("pred_{name}.json"));
        let reference = out.join(format!("ref_{name}.json"));
        write_atomic(
            &pred,
            &caption_file(clips.iter().map(|c| (c.id.clone(), field(results[c.id.as_str()]).to_string()))),
        )?;
        let truth = |c: &Clip| match name {
            "action" => c.action.clone().unwrap_or_default(),
            "justification" => c.justification.clone().unwrap_or_default(),
            _ => control_answer(&c.signals),
        };
        write_atomic(&reference, &caption_file(clips.iter().map(|c| (c.id.clone(), truth(c)))))?;
        let scores = score_files(&pred, &reference, kind, meteor_jar).with_context(|| format!("scoring {name}"))?;
        println!("{name}\n{}", scores.render_table());
        metrics.insert(name.to_string(), scores.to_json());
    }
    let metrics = Value::Object(metrics);
    write_atomic(&out.join("metrics.json"), format!("{}\n", serde_json::to_string_pretty(&metrics)?).as_bytes())
}

pub fn run(args: &EvalArgs, adapter: Option<&str>) -> Result<()> {
    let manifest = ManifestClips::read_explained(&args.data)?;
    let clips: Vec<&Clip> = manifest.clips.iter().take(args.limit.unwrap_or(usize::MAX)).collect();
    let ctx = GpuContext::new(adapter)?;
    let opened = args.pipeline.open(&ctx)?;
    let scheduler = args.pipeline.scheduler(&ctx, &opened)?;
    let mut finished = open_out(&args.out, &run_config(args, &scheduler))?;
    let done: std::collections::HashSet<String> = finished.results.iter().filter_map(|r| r.id.clone()).collect();
    let todo: Vec<&Clip> = clips.iter().copied().filter(|c| !done.contains(&c.id)).collect();
    if !done.is_empty() {
        eprintln!(
            "{}: resuming, {} of {} clips already done",
            args.out.display(),
            clips.len() - todo.len(),
            clips.len()
        );
    }
    let bar = ProgressBar::new(clips.len() as u64).with_style(
        ProgressStyle::with_template("eval [{bar:30}] {pos}/{len} clips, {per_sec}, ETA {eta} {msg}")
            .expect("static template")
            .progress_chars("=> "),
    );
    bar.set_position((clips.len() - todo.len()) as u64);
    bar.reset_eta();
    for clip in todo {
        bar.set_message(clip.id.clone());
        let inference = scheduler.infer_clip(clip).with_context(|| format!("clip {:?}", clip.id))?;
        finished.push(inference)?;
        finished.save(&args.out)?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    let by_id: HashMap<&str, &Inference> =
        finished.results.iter().filter_map(|r| r.id.as_deref().map(|id| (id, r))).collect();
    score(&args.out, &clips, &by_id, args.meteor_jar.as_deref())?;
    if let Some(path) = &args.report {
        write_eval_report(path, "ragdrive eval", &opened, &clips, &by_id, &ctx.describe())?;
        eprintln!("wrote {}", path.display());
    }
    eprintln!("wrote predictions, references and metrics.json to {}", args.out.display());
    Ok(())
}

/// The report of every clip (frames reloaded from the clips' sources and the memory).
pub fn write_eval_report(
    path: &Path,
    title: &str,
    opened: &super::ra_icl::Opened,
    clips: &[&Clip],
    results: &HashMap<&str, &Inference>,
    summary: &str,
) -> Result<()> {
    let mut frames = Vec::new();
    for clip in clips {
        let query = Query::from_clip(&opened.model, clip)?;
        let examples = example_frames(opened.memory.as_ref(), results[clip.id.as_str()])?;
        frames.push((query, examples));
    }
    let items: Vec<ReportItem> = clips
        .iter()
        .zip(&frames)
        .map(|(clip, (query, examples))| {
            let truth = GroundTruth {
                action: clip.action.clone(),
                justification: clip.justification.clone(),
                control: Some(control_answer(&clip.signals)),
            };
            ReportItem::new(clip.id.clone(), query, examples, results[clip.id.as_str()], truth)
        })
        .collect();
    write_report(path, title, summary, &items)
}
