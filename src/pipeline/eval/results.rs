//! `results.jsonl`: one inference per finished clip, rewritten atomically after each clip,
//! so an interrupted run keeps its finished clips; finished lines are kept verbatim (with
//! their timings) whenever the file is rewritten.

use std::collections::{HashMap, HashSet};
use std::fmt;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use ragdrive_core::atomic::write_atomic;
use ragdrive_data::manifest::Clip;
use ragdrive_metrics::Scores;

use super::by_id;
use super::score::write_scores;
use crate::pipeline::scheduler::Inference;

pub const RESULTS_FILE: &str = "results.jsonl";

/// One finished clip: its line of `results.jsonl` as written, and what it holds.
struct Finished {
    line: String,
    inference: Inference,
}

/// An unparsable last line of `results.jsonl`, which [`EvalDir::open`] leaves out: what a
/// write cut short (a crash while a copy was written, an editor) leaves behind. Its clip
/// counts as not done.
#[derive(Debug, Clone)]
pub struct TornLine {
    pub path: PathBuf,
    /// 1-based.
    pub line: usize,
    pub text: String,
}

impl fmt::Display for TornLine {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        const SHOWN: usize = 60;
        let shown: String = self.text.chars().take(SHOWN).collect();
        let more = if self.text.chars().count() > SHOWN { "..." } else { "" };
        write!(
            f,
            "{}:{}: the last line is not a result (cut short?) and is dropped; its clip runs again: {shown:?}{more}",
            self.path.display(),
            self.line
        )
    }
}

/// The clips an output directory evaluates and their finished results.
pub struct EvalDir<'a> {
    out: PathBuf,
    clips: Vec<&'a Clip>,
    finished: Vec<Finished>,
}

impl<'a> EvalDir<'a> {
    /// The results in `out/results.jsonl` (none if there is no such file) of a run over
    /// `clips`, and the last line left out if it did not parse. Any other line that does
    /// not parse is an error naming it. Writes nothing.
    pub fn open(out: &Path, clips: Vec<&'a Clip>) -> Result<(Self, Option<TornLine>)> {
        let mut dir = Self { out: out.to_path_buf(), clips, finished: Vec::new() };
        let path = out.join(RESULTS_FILE);
        if !path.exists() {
            return Ok((dir, None));
        }
        let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
        let lines: Vec<(usize, &str)> = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()).collect();
        let mut torn = None;
        for (n, &(i, line)) in lines.iter().enumerate() {
            match serde_json::from_str(line) {
                Ok(inference) => dir.finished.push(Finished { line: line.to_string(), inference }),
                Err(_) if n + 1 == lines.len() => {
                    torn = Some(TornLine { path: path.clone(), line: i + 1, text: line.to_string() })
                }
                Err(e) => {
                    return Err(e).with_context(|| {
                        format!("{}:{}: not a result line (delete the file to start over)", path.display(), i + 1)
                    })
                }
            }
        }
        Ok((dir, torn))
    }

    /// The directory `out` over `clips` with the given finished lines (e.g. of other
    /// directories), not saved yet.
    pub(super) fn with_lines(out: &Path, clips: Vec<&'a Clip>, lines: Vec<(String, Inference)>) -> Self {
        let finished = lines.into_iter().map(|(line, inference)| Finished { line, inference }).collect();
        Self { out: out.to_path_buf(), clips, finished }
    }

    pub fn out(&self) -> &Path {
        &self.out
    }

    pub fn clips(&self) -> &[&'a Clip] {
        &self.clips
    }

    fn done_ids(&self) -> HashSet<&str> {
        self.finished.iter().filter_map(|f| f.inference.id.as_deref()).collect()
    }

    /// Clips of this run finished earlier.
    pub fn done(&self) -> usize {
        let done = self.done_ids();
        self.clips.iter().filter(|c| done.contains(c.id.as_str())).count()
    }

    /// The clips of this run not finished yet, in order.
    pub fn todo(&self) -> Vec<&'a Clip> {
        let done = self.done_ids();
        self.clips.iter().copied().filter(|c| !done.contains(c.id.as_str())).collect()
    }

    /// The finished results by clip id.
    pub fn results(&self) -> HashMap<&str, &Inference> {
        by_id(self.finished.iter().map(|f| &f.inference))
    }

    /// The finished clips' lines of `results.jsonl` and results, by clip id.
    pub(super) fn finished_by_id(&self) -> HashMap<&str, (&str, &Inference)> {
        let with_id = self.finished.iter().filter_map(|f| Some((f.inference.id.as_deref()?, f)));
        with_id.map(|(id, f)| (id, (f.line.as_str(), &f.inference))).collect()
    }

    /// Adds a finished result and saves `results.jsonl`.
    pub fn push(&mut self, inference: Inference) -> Result<()> {
        let line = serde_json::to_string(&inference)?;
        self.finished.push(Finished { line, inference });
        self.save()
    }

    /// Rewrites `results.jsonl` atomically with every finished line.
    pub fn save(&self) -> Result<()> {
        let mut text = String::new();
        for f in &self.finished {
            text.push_str(&f.line);
            text.push('\n');
        }
        Ok(write_atomic(&self.out.join(RESULTS_FILE), text.as_bytes())?)
    }

    /// Writes the prediction and reference files of the three answers and `metrics.json`
    /// ([`write_scores`]); every clip needs its result.
    pub fn score(&self, meteor_jar: Option<&Path>) -> Result<Vec<(&'static str, Scores)>> {
        write_scores(&self.out, &self.clips, &self.results(), meteor_jar)
    }
}
