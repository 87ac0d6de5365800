//! `ragdrive eval`: RA-ICL over a test manifest, scored like the paper, resumable (the
//! output directory's files: `ragdrive::pipeline::eval`); prints the score tables.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use ragdrive::gpu::GpuContext;
use ragdrive::pipeline::eval::EvalRun;
use ragdrive::pipeline::manifest::ManifestClips;
use ragdrive::pipeline::open::Pipeline;
use ragdrive::pipeline::report::{write_clips_report, ReportFrames};

use super::pipeline_args::PipelineArgs;
use super::print::print_opened;
use super::progress::Bars;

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

pub fn run(args: &EvalArgs, adapter: Option<&str>) -> Result<()> {
    let manifest = ManifestClips::read_explained(&args.data)?;
    let clips = manifest.clips.iter().take(args.limit.unwrap_or(usize::MAX)).collect();
    let ctx = GpuContext::new(adapter)?;
    let pipeline = Pipeline::open(&ctx, args.pipeline.options(), &Bars::loading())?;
    print_opened(&ctx, &pipeline);
    let mut run = EvalRun::open(&ctx, &pipeline, clips, &args.data, &args.out)?;
    let (done, total) = (run.done(), run.clips().len());
    if done > 0 {
        eprintln!("{}: resuming, {done} of {total} clips already done", args.out.display());
    }
    run.run(&Bars::new(0))?;
    for (name, scores) in run.score(args.meteor_jar.as_deref())? {
        println!("{name}\n{}", scores.render_table());
    }
    if let Some(path) = &args.report {
        write_clips_report(
            path,
            "ragdrive eval",
            &ctx.describe(),
            &ReportFrames::of(&pipeline),
            run.clips(),
            &run.results(),
        )?;
        eprintln!("wrote {}", path.display());
    }
    eprintln!("wrote predictions, references and metrics.json to {}", args.out.display());
    Ok(())
}
