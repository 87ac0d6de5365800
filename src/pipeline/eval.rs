//! RA-ICL over a test set, scored like the paper (`ragdrive eval`; `ragdrive demo` uses
//! [`quick_scores`]).
//!
//! An [`EvalRun`] lives in an output directory:
//! - `run.json` ([`settings`]): what produced the results (model fingerprint, memory, k,
//!   key, budget, shard, ...); resuming with other settings is an error rather than a
//!   silent mix;
//! - `results.jsonl` ([`results`]): one inference per finished clip, rewritten atomically
//!   after each clip, so an interrupted run keeps its finished clips and skips them on
//!   restart;
//! - [`EvalDir::score`] ([`score`]): the prediction and reference files of the three
//!   answers and `metrics.json`.
//!
//! A run may evaluate one [`shard`] of the test set; [`merge`] combines the shards'
//! directories into the directory of the whole evaluation.

pub mod merge;
pub mod results;
pub mod score;
pub mod settings;
pub mod shard;

use std::collections::HashMap;
use std::path::Path;

use anyhow::{Context, Result};
use ragdrive_data::manifest::Clip;

pub use results::{EvalDir, TornLine, RESULTS_FILE};
pub use score::{quick_scores, QuickScores};
pub use settings::{RunConfig, RUN_FILE};
pub use shard::Shard;

use super::open::Pipeline;
use super::scheduler::{Inference, Scheduler};
use crate::progress::Progress;

/// A resumable evaluation of a test set (or one shard of it) in an output directory.
pub struct EvalRun<'a> {
    scheduler: Scheduler<'a>,
    dir: EvalDir<'a>,
    torn: Option<TornLine>,
}

impl<'a> EvalRun<'a> {
    /// Creates `out` with `run.json`, or checks that the settings stored there are these,
    /// and loads the finished results (an unparsable last line of `results.jsonl` is
    /// dropped, see [`EvalRun::torn_line`]). The run evaluates those of `clips` (from the
    /// manifest `data`) that `shard` holds, all of them without one.
    pub fn open(
        ctx: &'a crate::gpu::GpuContext,
        pipeline: &'a Pipeline,
        clips: Vec<&'a Clip>,
        shard: Option<Shard>,
        data: &Path,
        out: &Path,
    ) -> Result<Self> {
        let scheduler = pipeline.scheduler(ctx)?;
        RunConfig::of(pipeline, &scheduler, data, shard).create_or_check(out)?;
        let clips = clips.into_iter().filter(|c| shard.is_none_or(|s| s.holds(&c.id))).collect();
        let (dir, torn) = EvalDir::open(out, clips)?;
        if torn.is_some() {
            dir.save()?;
        }
        Ok(Self { scheduler, dir, torn })
    }

    /// The output directory: its clips, finished results and scores.
    pub fn dir(&self) -> &EvalDir<'a> {
        &self.dir
    }

    /// The last line of `results.jsonl` that did not parse when the run was opened, now
    /// dropped from the file (its clip runs again).
    pub fn torn_line(&self) -> Option<&TornLine> {
        self.torn.as_ref()
    }

    /// Runs the clips not finished yet, saving `results.jsonl` after each.
    pub fn run(&mut self, progress: &dyn Progress) -> Result<()> {
        let todo = self.dir.todo();
        progress.start("eval clips", todo.len() as u64);
        let result = (|| {
            for clip in todo {
                let inference = self.scheduler.infer_clip(clip).with_context(|| format!("clip {:?}", clip.id))?;
                for note in inference.examples.iter().filter_map(|e| e.cache_note.as_ref()) {
                    progress.note(note);
                }
                self.dir.push(inference)?;
                progress.advance(1, &clip.id);
            }
            Ok(())
        })();
        progress.finish();
        result
    }
}

/// Results by clip id (results without an id are left out).
pub fn by_id<'r>(results: impl IntoIterator<Item = &'r Inference>) -> HashMap<&'r str, &'r Inference> {
    results.into_iter().filter_map(|r| r.id.as_deref().map(|id| (id, r))).collect()
}
