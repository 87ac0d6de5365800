//! `ragdrive prompt`: the first prompt of a query exactly as the model will see it (text
//! with `<video>` markers), the retrieved examples, and the token count of every part, for
//! checking the format without running the language model.

use anyhow::Result;
use clap::Args;
use ragdrive::gpu::GpuContext;
use ragdrive::models::multimodal::Part;
use ragdrive::pipeline::open::Pipeline;
use ragdrive::pipeline::query_source::QueryClip;
use ragdrive::pipeline::{Query, Timings};
use ragdrive_core::outln;
use serde::Serialize;

use super::inputs::QueryArgs;
use super::pipeline_args::PipelineArgs;
use super::print::print_opened;
use super::progress::Bars;

#[derive(Args, Debug)]
pub struct PromptArgs {
    #[command(flatten)]
    pub pipeline: PipelineArgs,
    #[command(flatten)]
    pub query: QueryArgs,
    /// Print one JSON object {text, examples, parts, positions, context}.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct PartReport {
    kind: &'static str,
    /// Text tokens, or the video's rows.
    positions: usize,
    /// For a video: the example's id, or "query".
    video: Option<String>,
}

#[derive(Serialize)]
struct PromptReport {
    text: String,
    examples: Vec<(String, f32)>,
    parts: Vec<PartReport>,
    text_tokens: usize,
    positions: usize,
    context: usize,
}

pub fn run(args: &PromptArgs, adapter: Option<&str>) -> Result<()> {
    let query = QueryClip::load(&args.query.source()?)?;
    let ctx = GpuContext::new(adapter)?;
    let pipeline = Pipeline::open(&ctx, args.pipeline.options(), &Bars::loading())?;
    print_opened(&ctx, &pipeline);
    let scheduler = pipeline.scheduler(&ctx)?;
    let q = Query::from_clip(&pipeline.model, &query.clip)?;
    let prepared = scheduler.prepare(&q, &mut Timings::default())?;
    let rows = pipeline.model.rows_per_video();
    let video_name = |n: usize| prepared.examples.get(n).map_or_else(|| "query".to_string(), |e| e.id.clone());
    let parts = prepared
        .parts
        .iter()
        .map(|p| match p {
            Part::Tokens(t) => PartReport { kind: "text", positions: t.len(), video: None },
            Part::Video(n) => PartReport { kind: "video", positions: rows, video: Some(video_name(*n)) },
        })
        .collect();
    let report = PromptReport {
        text: prepared.conversation.turn_prefix(0),
        examples: prepared.examples.iter().map(|e| (e.id.clone(), e.similarity)).collect(),
        parts,
        text_tokens: prepared.stats.text_tokens,
        positions: prepared.stats.positions,
        context: prepared.stats.context,
    };
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    outln!("{}", report.text);
    outln!("----");
    for (id, score) in &report.examples {
        outln!("retrieved {id} (similarity {score:.4})");
    }
    for (n, p) in report.parts.iter().enumerate() {
        match &p.video {
            Some(v) => outln!("part {n}: video {v}, {} rows", p.positions),
            None => outln!("part {n}: text, {} tokens", p.positions),
        }
    }
    outln!(
        "total: {} positions ({} text tokens) of a context of {}",
        report.positions,
        report.text_tokens,
        report.context
    );
    Ok(())
}
