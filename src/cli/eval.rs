//! `ragdrive eval`: RA-ICL over a test manifest (or one shard of it, `--shard i/n`), scored
//! like the paper, resumable; `ragdrive eval merge`: the shards' directories combined into
//! the results of the whole test set (the output directory's files:
//! `ragdrive::pipeline::eval`). Both print the score tables.

use std::path::{Path, PathBuf};

use anyhow::Result;
use clap::{Args, Subcommand};
use ragdrive::gpu::GpuContext;
use ragdrive::pipeline::eval::merge::ShardDirs;
use ragdrive::pipeline::eval::{EvalDir, EvalRun, Shard};
use ragdrive::pipeline::manifest::ManifestClips;
use ragdrive::pipeline::open::Pipeline;
use ragdrive::pipeline::report::{write_clips_report, ReportFrames};
use ragdrive::pipeline::sources::MemorySources;
use ragdrive_core::{errln, outln};
use ragdrive_data::manifest::Clip;

use super::args::VideoTowerArgs;
use super::pipeline_args::PipelineArgs;
use super::print::print_opened;
use super::progress::Bars;

/// `ragdrive eval [FLAGS]` runs (a shard of) a test set; `ragdrive eval merge` merges shards.
#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct EvalArgs {
    #[command(subcommand)]
    pub command: Option<EvalCommand>,
    #[command(flatten)]
    pub run: EvalRunArgs,
}

#[derive(Subcommand, Debug)]
pub enum EvalCommand {
    /// Combine the output directories of the shards of one evaluation (`--shard i/n`) into
    /// the results, scores and report of the whole test set, as one unsharded run gives them.
    Merge(MergeArgs),
}

#[derive(Args, Debug)]
pub struct EvalRunArgs {
    #[command(flatten)]
    pub pipeline: PipelineArgs,
    /// Test manifest (JSON lines; every clip needs its action and justification).
    // Required unless `merge` is given: an `Option` for clap's derive to leave unset then.
    #[arg(long, required = true)]
    pub data: Option<PathBuf>,
    /// Output directory (created; an earlier run of the same settings is resumed).
    #[arg(long, required = true)]
    pub out: Option<PathBuf>,
    /// Only the first N clips of the manifest (N >= 1).
    #[arg(long, value_parser = clip_count)]
    pub limit: Option<usize>,
    /// Only shard I of N of the clips, counting from 0 (e.g. `$SLURM_ARRAY_TASK_ID/4`): a
    /// clip belongs to shard fnv1a64(id) mod N; merge the shards' --out with `eval merge`.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<Shard>,
    #[command(flatten)]
    pub scoring: ScoringArgs,
}

#[derive(Args, Debug)]
pub struct MergeArgs {
    /// The output directories of the shards (all shards of the test set, each finished).
    #[arg(required = true, value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// Output directory of the whole evaluation (created; not one of the shards').
    #[arg(long)]
    pub out: PathBuf,
    /// The --limit the shards ran with (the first N clips of the manifest).
    #[arg(long, value_parser = clip_count)]
    pub limit: Option<usize>,
    #[command(flatten)]
    pub scoring: ScoringArgs,
    /// For --report: the memory whose stored frames show the examples [default: the
    /// shards' memory, as their run.json names it].
    #[arg(long)]
    pub memory: Option<PathBuf>,
    /// For --report: the model whose preprocessing shows the clips' frames [default: the
    /// memory's, from MEM/sources.json].
    #[arg(long)]
    pub model: Option<PathBuf>,
    #[command(flatten)]
    pub tower: VideoTowerArgs,
}

/// How the results are scored and shown.
#[derive(Args, Debug)]
pub struct ScoringArgs {
    /// METEOR 1.5 jar (else $RAGDRIVE_METEOR_JAR or a pycocoevalcap install).
    #[arg(long)]
    pub meteor_jar: Option<PathBuf>,
    /// Also write a self-contained HTML page of every clip.
    #[arg(long)]
    pub report: Option<PathBuf>,
}

/// A `--limit`: a clip count of at least 1 (0 would select no clips to run or score).
fn clip_count(text: &str) -> Result<usize, String> {
    match text.parse::<usize>() {
        Ok(0) => Err("0 selects no clips; give N >= 1, or leave --limit out for every clip".into()),
        Ok(n) => Ok(n),
        Err(e) => Err(format!("{e}")),
    }
}

pub fn run(args: &EvalArgs, adapter: Option<&str>) -> Result<()> {
    match &args.command {
        Some(EvalCommand::Merge(merge)) => run_merge(merge),
        None => run_eval(&args.run, adapter),
    }
}

/// The first `limit` clips of a manifest (all without one).
fn first_clips(manifest: &ManifestClips, limit: Option<usize>) -> Vec<&Clip> {
    manifest.clips.iter().take(limit.unwrap_or(usize::MAX)).collect()
}

fn run_eval(args: &EvalRunArgs, adapter: Option<&str>) -> Result<()> {
    let (Some(data), Some(out)) = (&args.data, &args.out) else {
        unreachable!("clap requires --data and --out without a subcommand");
    };
    let manifest = ManifestClips::read_explained(data)?;
    let clips = first_clips(&manifest, args.limit);
    let selected = clips.len();
    let ctx = GpuContext::new(adapter)?;
    let pipeline = Pipeline::open(&ctx, args.pipeline.options(), &Bars::loading())?;
    print_opened(&ctx, &pipeline);
    let mut run = EvalRun::open(&ctx, &pipeline, clips, args.shard, data, out)?;
    if let Some(torn) = run.torn_line() {
        errln!("warning: {torn}");
    }
    let (done, total) = (run.dir().done(), run.dir().clips().len());
    if let Some(shard) = args.shard {
        errln!("shard {shard}: {total} of the {selected} clips");
        if total == 0 {
            errln!("{}: nothing to run or score in this shard", out.display());
            return Ok(());
        }
    }
    if done > 0 {
        errln!("{}: resuming, {done} of {total} clips already done", out.display());
    }
    run.run(&Bars::new(0))?;
    print_scores(run.dir(), &args.scoring)?;
    if let Some(path) = &args.scoring.report {
        write_report(path, &ReportFrames::of(&pipeline), &ctx.describe(), run.dir())?;
    }
    wrote(run.dir());
    Ok(())
}

fn run_merge(args: &MergeArgs) -> Result<()> {
    let shards = ShardDirs::read(&args.dirs)?;
    // What the report needs is checked before anything is written.
    let report_sources = match &args.scoring.report {
        Some(_) => {
            let sources = MemorySources {
                model: args.model.clone(),
                video_tower: args.tower.video_tower.clone(),
                retriever: None,
            };
            Some(shards.report_sources(args.memory.as_deref(), &sources)?)
        }
        None => None,
    };
    let manifest = ManifestClips::read_explained(&shards.data())?;
    let merged = shards.merge(first_clips(&manifest, args.limit), &args.out)?;
    errln!("merged {} shard directories: {} clips", args.dirs.len(), merged.clips().len());
    print_scores(&merged, &args.scoring)?;
    if let (Some(path), Some((preprocess, memory))) = (&args.scoring.report, report_sources) {
        let dirs: Vec<String> = args.dirs.iter().map(|d| d.display().to_string()).collect();
        let summary = format!("merged from {}", dirs.join(", "));
        write_report(path, &ReportFrames { preprocess, memory: memory.as_ref() }, &summary, &merged)?;
    }
    wrote(&merged);
    Ok(())
}

/// Scores `dir` (writing its prediction, reference and metrics files) and prints the tables.
fn print_scores(dir: &EvalDir, args: &ScoringArgs) -> Result<()> {
    for (name, scores) in dir.score(args.meteor_jar.as_deref())? {
        outln!("{name}\n{}", scores.render_table());
    }
    Ok(())
}

fn write_report(path: &Path, frames: &ReportFrames, summary: &str, dir: &EvalDir) -> Result<()> {
    write_clips_report(path, "ragdrive eval", summary, frames, dir.clips(), &dir.results())?;
    errln!("wrote {}", path.display());
    Ok(())
}

fn wrote(dir: &EvalDir) {
    errln!("wrote predictions, references and metrics.json to {}", dir.out().display());
}
