//! Text output shared by several commands.

use std::path::Path;

use ragdrive::gpu::GpuContext;
use ragdrive::pipeline::memory_ops::Reembedded;
use ragdrive::pipeline::open::Pipeline;
use ragdrive::pipeline::report::GroundTruth;
use ragdrive::pipeline::Inference;
use ragdrive_core::{errln, outln};

/// The adapter and weight formats of an opened pipeline, on stderr.
pub fn print_opened(ctx: &GpuContext, pipeline: &Pipeline) {
    let tower = if pipeline.tower_weights == pipeline.weights {
        String::new()
    } else {
        format!(" (video tower {:?}, as the memory's keys were made)", pipeline.tower_weights)
    };
    errln!("{}; weights {:?}{tower}", ctx.describe(), pipeline.weights);
}

/// Prints one inference as text, with the ground truth where known.
pub fn print_inference(inf: &Inference, truth: &GroundTruth) {
    for note in inf.examples.iter().filter_map(|e| e.cache_note.as_ref()) {
        errln!("note: {note}");
    }
    for (n, ex) in inf.examples.iter().enumerate() {
        outln!(
            "example {n}: {} (similarity {:.4}{})",
            ex.id,
            ex.similarity,
            if ex.cached { ", cached video" } else { "" }
        );
        outln!("    action:        {}", ex.action);
        outln!("    justification: {}", ex.justification);
    }
    if inf.examples.is_empty() {
        outln!("(no retrieval)");
    }
    let line = |label: &str, answer: &str, truth: &Option<String>| match truth {
        Some(t) => outln!("{label:<14} {answer}\n{:<14} {t}", "  truth"),
        None => outln!("{label:<14} {answer}"),
    };
    for turn in inf.turns.iter().filter(|t| t.truncated) {
        outln!(
            "note: the answer to {:?} was cut at {} tokens (raise --max-new-tokens or --context)",
            turn.question,
            turn.ids.len() - 1
        );
    }
    line("action", &inf.action, &truth.action);
    line("justification", &inf.justification, &truth.justification);
    line("control", &inf.control, &truth.control);
    let t = &inf.timings;
    outln!(
        "timings        preprocess {:.3} s, query video {:.3} s, retrieval {:.3} s, example videos {:.3} s, prefill {:.3} s, decode {:.3} s ({} tokens, {:.1} tokens/s), total {:.3} s",
        t.preprocess_s, t.query_video_s, t.retrieval_s, t.example_videos_s, t.prefill_s, t.decode_s, t.generated_tokens, t.decode_tokens_per_s, t.total_s
    );
    if let Some(g) = &t.gpu {
        outln!(
            "GPU time       query video {:.3} s, retrieval {:.3} s, example videos {:.3} s, prefill {:.3} s, decode {:.3} s (timestamp queries)",
            g.query_video_s, g.retrieval_s, g.example_videos_s, g.prefill_s, g.decode_s
        );
    }
    outln!(
        "prompt         {} positions: {} text tokens + {} videos x {} rows (context {})",
        inf.prompt.positions,
        inf.prompt.text_tokens,
        inf.prompt.videos,
        inf.prompt.rows_per_video,
        inf.prompt.context
    );
}

/// What `memory reembed` (or `retriever train --reembed`) did, on stderr.
pub fn print_reembedded(memory: &Path, retriever: &Path, done: &Reembedded) {
    errln!(
        "re-embedded {} entries of {} with {} ({}-value embeddings){}",
        done.entries,
        memory.display(),
        retriever.display(),
        done.embedding_dim,
        match done.rebuilt {
            0 => String::new(),
            n => format!("; rebuilt {n} damaged or missing embedding file(s)"),
        }
    );
}
