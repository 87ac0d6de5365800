//! The decoder's figures, as llama-bench measures them: prefill of `p` tokens into an empty
//! cache (`pp`), and `n` greedy tokens decoded one at a time after a short prompt (`tg`);
//! and an RA-ICL query's shape (three videos of projected rows and the prompt text in one
//! prefill, then three answers on the same cache).

use anyhow::{bail, Result};
use ragdrive_core::rng::SplitMix64;
use serde::Serialize;

use super::stats::{median, time_runs, Rate};
use crate::gpu::GpuContext;
use crate::models::llama::{Llama, Sampling, Segment, Session};

/// The prompt `tg` decodes after.
const TG_PROMPT: usize = 4;

/// `n` token ids drawn from the vocabulary (above the special ids 0..3).
fn random_ids(rng: &mut SplitMix64, vocab: usize, n: usize) -> Vec<u32> {
    (0..n).map(|_| (3 + rng.below(vocab - 3)) as u32).collect()
}

fn check_context(model: &Llama, positions: usize, what: &str) -> Result<()> {
    let max = model.cfg.max_position_embeddings;
    if positions > max {
        bail!("{what} needs {positions} positions, more than the model's {max} (max_position_embeddings)");
    }
    Ok(())
}

/// Prefill tokens per second over `p` tokens (the last position's logits included).
pub fn prefill(ctx: &GpuContext, model: &Llama, p: usize, reps: usize) -> Result<Rate> {
    check_context(model, p, &format!("-p {p}"))?;
    let ids = random_ids(&mut SplitMix64::new(1), model.cfg.vocab_size, p);
    let mut session = Session::new(ctx, model, p, Sampling::default())?;
    let seconds = time_runs(reps, || {
        session.rewind(0);
        session.prefill(&[Segment::Tokens(&ids)])?;
        session.logits(1).map(drop)
    })?;
    Ok(Rate::of(p as f64, &seconds))
}

/// Decoded tokens per second over `n` greedy tokens after a 4-token prompt.
pub fn decode(ctx: &GpuContext, model: &Llama, n: usize, reps: usize) -> Result<Rate> {
    check_context(model, TG_PROMPT + n, &format!("-n {n} after a {TG_PROMPT}-token prompt"))?;
    let ids = random_ids(&mut SplitMix64::new(2), model.cfg.vocab_size, TG_PROMPT);
    let mut session = Session::new(ctx, model, TG_PROMPT + n, Sampling::default())?;
    let prompt = |session: &mut Session| -> Result<()> {
        session.rewind(0);
        session.prefill(&[Segment::Tokens(&ids)])?;
        ctx.wait()
    };
    let mut seconds = Vec::new();
    for rep in 0..=reps {
        prompt(&mut session)?;
        let start = std::time::Instant::now();
        for _ in 0..n {
            session.next_token()?;
        }
        if rep > 0 {
            seconds.push(start.elapsed().as_secs_f64());
        }
    }
    Ok(Rate::of(n as f64, &seconds))
}

/// The shape of one RA-ICL query (docs/benchmarks.md): the prompt of two retrieved examples
/// and the query, each a video of `rows_per_video` projected rows, around `text_tokens`
/// tokens of text, prefilled at once; then three turns, each a short question and an answer
/// of `answer_tokens` greedy tokens on the same cache.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct RaIclShape {
    pub videos: usize,
    pub rows_per_video: usize,
    pub text_tokens: usize,
    pub turns: usize,
    pub question_tokens: usize,
    pub answer_tokens: usize,
}

impl RaIclShape {
    /// RAG-Driver's query at the default video-token budget: 3 videos, ~700 text tokens,
    /// 3 answers of 20 tokens.
    pub fn rag_driver(rows_per_video: usize) -> Self {
        Self { videos: 3, rows_per_video, text_tokens: 700, turns: 3, question_tokens: 16, answer_tokens: 20 }
    }

    pub fn positions(&self) -> usize {
        self.videos * self.rows_per_video + self.text_tokens + self.turns * (self.question_tokens + self.answer_tokens)
    }
}

/// Seconds of one RA-ICL query's language-model work.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct RaIclTimes {
    pub shape: RaIclShape,
    /// Median seconds of the first prefill (videos and text).
    pub prefill_s: f64,
    /// Median seconds of the three turns (questions and answers).
    pub answers_s: f64,
    pub total_s: f64,
    pub prefill_tokens_per_s: f64,
}

/// Times the RA-ICL shape: random video rows already on the GPU, random text ids.
pub fn ra_icl(ctx: &GpuContext, model: &Llama, shape: RaIclShape, reps: usize) -> Result<RaIclTimes> {
    let positions = shape.positions();
    check_context(model, positions, "the RA-ICL query")?;
    let h = model.cfg.hidden_size;
    let mut rng = SplitMix64::new(3);
    let rows: Vec<f32> = (0..shape.rows_per_video * h).map(|_| (rng.uniform() * 2.0 - 1.0) as f32).collect();
    let video = ctx.upload(&rows)?;
    let text = random_ids(&mut rng, model.cfg.vocab_size, shape.text_tokens);
    // The text in videos + 1 pieces around the videos, as the prompt format interleaves them.
    let piece = shape.text_tokens.div_ceil(shape.videos + 1);
    let questions: Vec<Vec<u32>> =
        (0..shape.turns).map(|_| random_ids(&mut rng, model.cfg.vocab_size, shape.question_tokens)).collect();
    let mut session = Session::new(ctx, model, positions, Sampling::default())?;
    let (mut prefill_s, mut answers_s) = (Vec::new(), Vec::new());
    for rep in 0..=reps {
        session.rewind(0);
        let start = std::time::Instant::now();
        let mut segments = Vec::new();
        for (i, chunk) in text.chunks(piece).enumerate() {
            segments.push(Segment::Tokens(chunk));
            if i < shape.videos {
                segments.push(Segment::Embeddings { buf: &video, rows: shape.rows_per_video });
            }
        }
        session.prefill(&segments)?;
        ctx.wait()?;
        let prefilled = start.elapsed().as_secs_f64();
        let start = std::time::Instant::now();
        for question in &questions {
            session.prefill(&[Segment::Tokens(question)])?;
            for _ in 0..shape.answer_tokens {
                session.next_token()?;
            }
        }
        if rep > 0 {
            prefill_s.push(prefilled);
            answers_s.push(start.elapsed().as_secs_f64());
        }
    }
    let (prefill_s, answers_s) = (median(&prefill_s), median(&answers_s));
    Ok(RaIclTimes {
        shape,
        prefill_s,
        answers_s,
        total_s: prefill_s + answers_s,
        prefill_tokens_per_s: (positions - shape.turns * (shape.question_tokens + shape.answer_tokens)) as f64
            / prefill_s,
    })
}
