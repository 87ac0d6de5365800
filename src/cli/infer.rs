//! `ragdrive infer`: RA-ICL on one query clip; prints the answers, the retrieved examples
//! and the stage timings (`--json`: one object with all of it), optionally an HTML report.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use ragdrive_data::prompt::control_answer;

use super::query_input::QueryArgs;
use super::ra_icl::PipelineArgs;
use crate::gpu::GpuContext;
use crate::pipeline::report::{example_frames, write_report, GroundTruth, ReportItem};
use crate::pipeline::{Inference, Query};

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

/// Prints one inference as text, with the ground truth where known.
pub fn print_inference(inf: &Inference, truth: &GroundTruth) {
    for (n, ex) in inf.examples.iter().enumerate() {
        println!(
            "example {n}: {} (similarity {:.4}{})",
            ex.id,
            ex.similarity,
            if ex.cached { ", cached video" } else { "" }
        );
        println!("    action:        {}", ex.action);
        println!("    justification: {}", ex.justification);
    }
    if inf.examples.is_empty() {
        println!("(no retrieval)");
    }
    let line = |label: &str, answer: &str, truth: &Option<String>| match truth {
        Some(t) => println!("{label:<14} {answer}\n{:<14} {t}", "  truth"),
        None => println!("{label:<14} {answer}"),
    };
    for turn in inf.turns.iter().filter(|t| t.truncated) {
        println!(
            "note: the answer to {:?} was cut at {} tokens (raise --max-new-tokens or --context)",
            turn.question,
            turn.ids.len() - 1
        );
    }
    line("action", &inf.action, &truth.action);
    line("justification", &inf.justification, &truth.justification);
    line("control", &inf.control, &truth.control);
    let t = &inf.timings;
    println!(
        "timings        preprocess {:.3} s, query video {:.3} s, retrieval {:.3} s, example videos {:.3} s, prefill {:.3} s, decode {:.3} s ({} tokens, {:.1} tokens/s), total {:.3} s",
        t.preprocess_s, t.query_video_s, t.retrieval_s, t.example_videos_s, t.prefill_s, t.decode_s, t.generated_tokens, t.decode_tokens_per_s, t.total_s
    );
    if let Some(g) = &t.gpu {
        println!(
            "GPU time       query video {:.3} s, retrieval {:.3} s, example videos {:.3} s, prefill {:.3} s, decode {:.3} s (timestamp queries)",
            g.query_video_s, g.retrieval_s, g.example_videos_s, g.prefill_s, g.decode_s
        );
    }
    println!(
        "prompt         {} positions: {} text tokens + {} videos x {} rows (context {})",
        inf.prompt.positions, inf.prompt.text_tokens, inf.prompt.videos, inf.prompt.rows_per_video, inf.prompt.context
    );
}

pub fn run(args: &InferArgs, adapter: Option<&str>) -> Result<()> {
    let query = args.query.load()?;
    let ctx = GpuContext::new(adapter)?;
    let opened = args.pipeline.open(&ctx)?;
    let scheduler = args.pipeline.scheduler(&ctx, &opened)?;
    let q = Query::from_clip(&opened.model, &query.clip)?;
    let inference = scheduler.infer(&q)?;
    let truth = GroundTruth {
        action: query.clip.action.clone(),
        justification: query.clip.justification.clone(),
        control: query.target_known.then(|| control_answer(&query.clip.signals)),
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&inference)?);
    } else {
        print_inference(&inference, &truth);
    }
    if let Some(path) = &args.report {
        let examples = example_frames(opened.memory.as_ref(), &inference)?;
        let item = ReportItem::new(format!("query {}", query.clip.id), &q, &examples, &inference, truth);
        write_report(path, "ragdrive infer", &ctx.describe(), &[item])?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}
