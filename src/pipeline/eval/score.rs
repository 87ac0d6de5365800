//! Scores of a test set's results: the files `ragdrive eval` writes and scores like the
//! paper (METEOR included), and the quick scores `ragdrive demo` prints (no Java).

use std::collections::HashMap;
use std::path::Path;

use anyhow::{bail, Context, Result};
use ragdrive_core::atomic::write_atomic;
use ragdrive_data::manifest::Clip;
use ragdrive_data::prompt::control_answer;
use ragdrive_metrics::caption::{score_captions, CaptionScores, CaptionSegment};
use ragdrive_metrics::signal::{score_signals, SignalScores};
use ragdrive_metrics::{score_files, Kind, Scores};
use serde_json::{json, Value};

use crate::pipeline::scheduler::Inference;

/// Writes to `out` the prediction and reference files of the three answers,
/// `pred_action.json`, `pred_justification.json`, `pred_control_signal.json` and the
/// matching `ref_*.json` (`[{"image_id", "caption"}]`, the scorer's format, in the order of
/// `clips`), scores them and writes `metrics.json` (the scores of the three, as `ragdrive
/// score --json` gives them); returns the scores by answer (`action`, `justification`,
/// `control_signal`). Every clip needs a result in `results`.
pub fn write_scores(
    out: &Path,
    clips: &[&Clip],
    results: &HashMap<&str, &Inference>,
    meteor_jar: Option<&Path>,
) -> Result<Vec<(&'static str, Scores)>> {
    if let Some(missing) = clips.iter().find(|c| !results.contains_key(c.id.as_str())) {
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
        metrics.insert(name.to_string(), scores.to_json());
        all.push((name, scores));
    }
    let metrics = Value::Object(metrics);
    write_atomic(&out.join("metrics.json"), format!("{}\n", serde_json::to_string_pretty(&metrics)?).as_bytes())?;
    Ok(all)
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
