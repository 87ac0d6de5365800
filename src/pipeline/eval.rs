//! RA-ICL over a test set, scored like the paper (`ragdrive eval`; `ragdrive demo` uses
//! [`quick_scores`]).
//!
//! An [`EvalRun`] lives in an output directory:
//! - `run.json`: what produced the results (model fingerprint, memory, k, key, budget, ...);
//!   resuming with other settings is an error rather than a silent mix;
//! - `results.jsonl`: one inference per finished clip, rewritten atomically after each
//!   clip, so an interrupted run keeps its finished clips and skips them on restart;
//! - [`EvalRun::score`]: `pred_action.json`, `pred_justification.json`,
//!   `pred_control_signal.json` and the matching `ref_*.json` (`[{"image_id", "caption"}]`,
//!   the scorer's format), and `metrics.json`: the scores of the three, as
//!   `ragdrive score --json` gives them.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use ragdrive_data::manifest::Clip;
use ragdrive_data::prompt::control_answer;
use ragdrive_metrics::caption::{score_captions, CaptionScores, CaptionSegment};
use ragdrive_metrics::signal::{score_signals, SignalScores};
use ragdrive_metrics::{score_files, Kind, Scores};
use serde::Serialize;
use serde_json::{json, Value};

use super::open::Pipeline;
use super::scheduler::{Inference, Scheduler};
use crate::progress::Progress;
use ragdrive_core::atomic::write_atomic;

pub const RESULTS_FILE: &str = "results.jsonl";
pub const RUN_FILE: &str = "run.json";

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

fn run_config(pipeline: &Pipeline, scheduler: &Scheduler, data: &Path) -> Value {
    let memory = scheduler.retrieval.as_ref().map(|r| r.memory);
    let o = &pipeline.options;
    serde_json::to_value(RunConfig {
        model_fingerprint: scheduler.model.vision.fingerprint.clone(),
        memory: memory.map(|m| m.dir().display().to_string()),
        memory_generation: memory.map(|m| m.generation()),
        k: scheduler.options.k,
        key: if scheduler.options.k == 0 { "none".into() } else { o.key.to_string() },
        turns: format!("{:?}", scheduler.options.turn_mode),
        video_budget: format!("{:?}", o.budget),
        max_new_tokens: scheduler.options.max_new_tokens,
        context: scheduler.context,
        data: std::fs::canonicalize(data).unwrap_or(data.to_path_buf()).display().to_string(),
    })
    .expect("plain data serialises")
}

/// A resumable evaluation of `clips` in an output directory.
pub struct EvalRun<'a> {
    scheduler: Scheduler<'a>,
    out: PathBuf,
    clips: Vec<&'a Clip>,
    /// Each finished result with its line of `results.jsonl` as written (kept verbatim
    /// when the file is rewritten).
    lines: Vec<String>,
    results: Vec<Inference>,
}

impl<'a> EvalRun<'a> {
    /// Creates `out` with `run.json`, or checks that the settings stored there are these
    /// (`data` names the manifest `clips` come from) and loads the finished results.
    pub fn open(
        ctx: &'a crate::gpu::GpuContext,
        pipeline: &'a Pipeline,
        clips: Vec<&'a Clip>,
        data: &Path,
        out: &Path,
    ) -> Result<Self> {
        let scheduler = pipeline.scheduler(ctx)?;
        let config = run_config(pipeline, &scheduler, data);
        std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        let run_path = out.join(RUN_FILE);
        if run_path.exists() {
            let text = std::fs::read_to_string(&run_path).with_context(|| format!("reading {}", run_path.display()))?;
            let stored: Value =
                serde_json::from_str(&text).with_context(|| format!("parsing {}", run_path.display()))?;
            if stored != config {
                bail!(
                    "{} holds results of other settings ({}); these are {}; use another --out or delete it",
                    out.display(),
                    stored,
                    config
                );
            }
        } else {
            write_atomic(&run_path, format!("{}\n", serde_json::to_string_pretty(&config)?).as_bytes())?;
        }
        let mut run = Self { scheduler, out: out.to_path_buf(), clips, lines: Vec::new(), results: Vec::new() };
        let path = out.join(RESULTS_FILE);
        if path.exists() {
            let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
            for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
                let result = serde_json::from_str(line).with_context(|| {
                    format!("{}:{}: not a result line (delete the file to start over)", path.display(), i + 1)
                })?;
                run.lines.push(line.to_string());
                run.results.push(result);
            }
        }
        Ok(run)
    }

    pub fn clips(&self) -> &[&'a Clip] {
        &self.clips
    }

    fn done_ids(&self) -> HashSet<&str> {
        self.results.iter().filter_map(|r| r.id.as_deref()).collect()
    }

    /// Clips of this run finished earlier.
    pub fn done(&self) -> usize {
        let done = self.done_ids();
        self.clips.iter().filter(|c| done.contains(c.id.as_str())).count()
    }

    /// Runs the clips not finished yet, saving `results.jsonl` after each.
    pub fn run(&mut self, progress: &dyn Progress) -> Result<()> {
        let done = self.done_ids();
        let todo: Vec<&'a Clip> = self.clips.iter().copied().filter(|c| !done.contains(c.id.as_str())).collect();
        progress.start("eval clips", todo.len() as u64);
        let result = (|| {
            for clip in todo {
                let inference = self.scheduler.infer_clip(clip).with_context(|| format!("clip {:?}", clip.id))?;
                for note in inference.examples.iter().filter_map(|e| e.cache_note.as_ref()) {
                    progress.note(note);
                }
                self.lines.push(serde_json::to_string(&inference)?);
                self.results.push(inference);
                self.save()?;
                progress.advance(1, &clip.id);
            }
            Ok(())
        })();
        progress.finish();
        result
    }

    fn save(&self) -> Result<()> {
        let mut text = String::new();
        for line in &self.lines {
            text.push_str(line);
            text.push('\n');
        }
        Ok(write_atomic(&self.out.join(RESULTS_FILE), text.as_bytes())?)
    }

    /// The finished results by clip id.
    pub fn results(&self) -> HashMap<&str, &Inference> {
        by_id(&self.results)
    }

    /// Writes the prediction and reference files of the three answers and `metrics.json`;
    /// returns the scores by answer (`action`, `justification`, `control_signal`).
    pub fn score(&self, meteor_jar: Option<&Path>) -> Result<Vec<(&'static str, Scores)>> {
        let results = self.results();
        if let Some(missing) = self.clips.iter().find(|c| !results.contains_key(c.id.as_str())) {
            bail!("clip {:?} has no result yet", missing.id);
        }
        type Field = fn(&Inference) -> &str;
        let fields: [(&str, Field, Kind); 3] = [
            ("action", |r| &r.action, Kind::Caption),
            ("justification", |r| &r.justification, Kind::Caption),
            ("control_signal", |r| &r.control, Kind::Signal),
        ];
        let mut all = Vec::new();
        let mut metrics = serde_json::Map::new();
        for (name, field, kind) in fields {
            let pred = self.out.join(format!("pred_{name}.json"));
            let reference = self.out.join(format!("ref_{name}.json"));
            let clips = self.clips.iter();
            write_atomic(
                &pred,
                &caption_file(clips.map(|c| (c.id.clone(), field(results[c.id.as_str()]).to_string()))),
            )?;
            let truth = |c: &Clip| match name {
                "action" => c.action.clone().unwrap_or_default(),
                "justification" => c.justification.clone().unwrap_or_default(),
                _ => control_answer(&c.signals),
            };
            write_atomic(&reference, &caption_file(self.clips.iter().map(|c| (c.id.clone(), truth(c)))))?;
            let scores = score_files(&pred, &reference, kind, meteor_jar).with_context(|| format!("scoring {name}"))?;
            metrics.insert(name.to_string(), scores.to_json());
            all.push((name, scores));
        }
        let metrics = Value::Object(metrics);
        write_atomic(
            &self.out.join("metrics.json"),
            format!("{}\n", serde_json::to_string_pretty(&metrics)?).as_bytes(),
        )?;
        Ok(all)
    }
}

/// Results by clip id (results without an id are left out).
pub fn by_id(results: &[Inference]) -> HashMap<&str, &Inference> {
    results.iter().filter_map(|r| r.id.as_deref().map(|id| (id, r))).collect()
}

fn caption_file(entries: impl Iterator<Item = (String, String)>) -> Vec<u8> {
    let list: Vec<Value> = entries.map(|(id, caption)| json!({ "image_id": id, "caption": caption })).collect();
    let mut text = serde_json::to_string_pretty(&list).expect("plain data serialises");
    text.push('\n');
    text.into_bytes()
}

/// The scores of a clip set that need no Java (METEOR is left to [`EvalRun::score`]).
pub struct QuickScores {
    pub action: CaptionScores,
    pub justification: CaptionScores,
    pub control: SignalScores,
}

/// BLEU, ROUGE-L and CIDEr of the action and justification answers against the clips'
/// human ones, and the control errors; every clip needs a result in `results`.
pub fn quick_scores(clips: &[Clip], results: &HashMap<&str, &Inference>) -> Result<QuickScores> {
    let result =
        |c: &Clip| results.get(c.id.as_str()).copied().with_context(|| format!("clip {:?} has no result", c.id));
    let captions = |answer: fn(&Inference) -> &str, truth: fn(&Clip) -> Option<&str>| -> Result<CaptionScores> {
        let segments = clips
            .iter()
            .map(|c| {
                Ok(CaptionSegment {
                    hypothesis: answer(result(c)?).to_string(),
                    references: vec![truth(c).unwrap_or_default().to_string()],
                })
            })
            .collect::<Result<Vec<_>>>()?;
        score_captions(&segments, None)
    };
    let action = captions(|r| &r.action, |c| c.action.as_deref())?;
    let justification = captions(|r| &r.justification, |c| c.justification.as_deref())?;
    let triples = clips
        .iter()
        .map(|c| Ok((c.id.clone(), result(c)?.control.clone(), control_answer(&c.signals))))
        .collect::<Result<Vec<_>>>()?;
    Ok(QuickScores { action, justification, control: score_signals(&triples)? })
}
