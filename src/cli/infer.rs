//! `ragdrive infer`: RA-ICL on one query clip; prints the answers, the retrieved examples
//! and the stage timings (`--json`: one object with all of it), optionally an HTML report.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use ragdrive::gpu::GpuContext;
use ragdrive::pipeline::open::Pipeline;
use ragdrive::pipeline::query_source::QueryClip;
use ragdrive::pipeline::report::{example_frames, write_report, GroundTruth, ReportItem};
use ragdrive::pipeline::Query;
use ragdrive_core::{errln, outln};

use super::inputs::QueryArgs;
use super::pipeline_args::PipelineArgs;
use super::print::{print_inference, print_opened};
use super::progress::Bars;

#[derive(Args, Debug)]
pub struct InferArgs {
    #[command(flatten)]
    pub pipeline: PipelineArgs,
    #[command(flatten)]
    pub query: QueryArgs,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// Also write a self-contained HTML page with the frames, examples and answers.
    #[arg(long)]
    pub report: Option<PathBuf>,
}

pub fn run(args: &InferArgs, adapter: Option<&str>) -> Result<()> {
    let query = QueryClip::load(&args.query.source()?)?;
    let ctx = GpuContext::new(adapter)?;
    let pipeline = Pipeline::open(&ctx, args.pipeline.options(), &Bars::loading())?;
    print_opened(&ctx, &pipeline);
    let scheduler = pipeline.scheduler(&ctx)?;
    let q = Query::from_clip(&pipeline.model, &query.clip)?;
    if let Some(note) = q.frames.note() {
        errln!("note: {note}");
    }
    let inference = scheduler.infer(&q)?;
    let truth = GroundTruth::of_clip(&query.clip, query.target_known);
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&inference)?);
    } else {
        print_inference(&inference, &truth);
    }
    if let Some(path) = &args.report {
        let examples = example_frames(pipeline.memory.as_ref(), &inference)?;
        let item = ReportItem::new(format!("query {}", query.clip.id), &q, &examples, &inference, truth);
        write_report(path, "ragdrive infer", &ctx.describe(), &[item])?;
        errln!("wrote {}", path.display());
    }
    Ok(())
}
