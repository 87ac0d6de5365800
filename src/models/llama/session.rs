//! A decoding session: a model, its KV cache, and the token ids generated on the GPU.
//! Prefill takes a sequence of segments (token ids, or embedding rows such as projected
//! video features); decode feeds each chosen token back without leaving the GPU: a greedy
//! step (logits, argmax, embedding of the chosen id, decoder) is one submit that also copies
//! the chosen id back, and the following step is recorded and submitted while it runs (its
//! inputs are all on the GPU), so the host waits only for the id. Sampling with a
//! temperature reads the last logits row back and samples on the host with a seeded RNG.

use anyhow::{bail, Result};
use ragdrive_core::rng::SplitMix64;

use super::model::{KvCache, Llama};
use crate::gpu::{GpuBuffer, GpuContext, ReadBack, Recorder};
use crate::kernels::argmax::{argmax, NON_FINITE};

/// One part of a prompt.
pub enum Segment<'a> {
    Tokens(&'a [u32]),
    /// `rows` rows of hidden_size values already on the GPU (e.g. projected video rows).
    Embeddings {
        buf: &'a GpuBuffer,
        rows: usize,
    },
}

impl Segment<'_> {
    pub fn len(&self) -> usize {
        match self {
            Segment::Tokens(t) => t.len(),
            Segment::Embeddings { rows, .. } => *rows,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Greedy at temperature 0; otherwise softmax(logits / T) restricted to the top-p nucleus.
#[derive(Clone, Debug)]
pub struct Sampling {
    pub temperature: f32,
    pub top_p: f32,
    pub seed: u64,
}

impl Default for Sampling {
    fn default() -> Self {
        Self { temperature: 0.0, top_p: 1.0, seed: 0 }
    }
}

/// Samples from logits with temperature and top-p (ties in probability broken by index).
fn sample(logits: &[f32], temperature: f32, top_p: f32, rng: &mut SplitMix64) -> u32 {
    let max = logits.iter().cloned().fold(f32::MIN, f32::max) as f64;
    let mut probs: Vec<(f64, usize)> =
        logits.iter().enumerate().map(|(i, &l)| (((l as f64 - max) / temperature as f64).exp(), i)).collect();
    let total: f64 = probs.iter().map(|p| p.0).sum();
    probs.iter_mut().for_each(|p| p.0 /= total);
    probs.sort_by(|a, b| b.0.partial_cmp(&a.0).unwrap_or(std::cmp::Ordering::Equal).then(a.1.cmp(&b.1)));
    let mut kept = 0;
    let mut mass = 0.0;
    for p in &probs {
        kept += 1;
        mass += p.0;
        if mass >= top_p as f64 {
            break;
        }
    }
    let mut u = rng.uniform() * mass;
    for p in &probs[..kept] {
        if u < p.0 {
            return p.1 as u32;
        }
        u -= p.0;
    }
    probs[kept - 1].1 as u32
}

/// The error of a step whose logits hold a NaN or an infinity, choosing the token at `pos`.
fn non_finite_logits(pos: usize) -> String {
    format!(
        "the logits for the token at position {pos} are not finite (NaN or infinity): the weights or the config \
         (rope_theta, rms_norm_eps) are broken"
    )
}

/// A submitted greedy step: it chooses the token at `pos` from the previous step's last
/// hidden row, runs it through the decoder into `x1` (and the cache) and copies the id back.
struct Step {
    pos: usize,
    x1: GpuBuffer,
    id: ReadBack,
    submitted: wgpu::SubmissionIndex,
}

pub struct Session<'m> {
    pub ctx: &'m GpuContext,
    pub model: &'m Llama,
    pub cache: KvCache,
    /// Every token id the session has seen or produced, on the GPU, by position.
    ids: GpuBuffer,
    /// Hidden states of the last prefill/decode step (its last row gives the next logits).
    last: Option<(GpuBuffer, usize)>,
    /// The greedy step after the last chosen token, submitted ahead while that token's step
    /// ran; used by the next `next_token` unless the context changed since (then its
    /// writes past `cache.len` are simply overwritten, in queue order).
    ahead: Option<Step>,
    rng: SplitMix64,
    sampling: Sampling,
}

impl<'m> Session<'m> {
    pub fn new(ctx: &'m GpuContext, model: &'m Llama, context: usize, sampling: Sampling) -> Result<Self> {
        let Sampling { temperature, top_p, .. } = sampling;
        if !(temperature.is_finite() && temperature >= 0.0) {
            bail!("temperature {temperature}: must be a finite number >= 0 (0 is greedy)");
        }
        if !(top_p > 0.0 && top_p <= 1.0) {
            bail!("top-p {top_p}: must be a number in (0, 1]");
        }
        Ok(Self {
            ctx,
            model,
            cache: model.new_cache(ctx, context)?,
            ids: ctx.zeros(context + 1)?,
            last: None,
            ahead: None,
            rng: SplitMix64::new(sampling.seed),
            sampling,
        })
    }

    pub fn len(&self) -> usize {
        self.cache.len
    }

    pub fn is_empty(&self) -> bool {
        self.cache.len == 0
    }

    /// Forgets everything after position `len` (e.g. to rerun a turn from scratch).
    pub fn rewind(&mut self, len: usize) {
        self.cache.truncate(len);
        self.last = None;
        self.ahead = None;
    }

    /// Appends segments to the context (one submit), ready to choose the next token.
    pub fn prefill(&mut self, segments: &[Segment]) -> Result<()> {
        let n: usize = segments.iter().map(Segment::len).sum();
        if n == 0 {
            bail!("empty prompt");
        }
        let ctx = self.ctx;
        let h = self.model.cfg.hidden_size;
        if self.cache.len + n > self.cache.context {
            bail!(
                "the prompt needs {} tokens ({} already in context + {n} new) but the context holds {}",
                self.cache.len + n,
                self.cache.len,
                self.cache.context
            );
        }
        self.ahead = None;
        let x = ctx.scratch(n * h)?;
        let mut rec = Recorder::new(ctx);
        let mut row = 0;
        for seg in segments {
            match seg {
                Segment::Tokens(t) => {
                    if t.is_empty() {
                        continue;
                    }
                    self.model.check_ids(t)?;
                    ctx.write(&self.ids, self.cache.len + row, t)?;
                    let tmp = ctx.scratch(t.len() * h)?;
                    self.model.record_embedding(&mut rec, &self.ids, self.cache.len + row, t.len(), &tmp)?;
                    rec.copy(&tmp, 0, &x, row * h, t.len() * h);
                }
                Segment::Embeddings { buf, rows } => {
                    if buf.len < rows * h {
                        bail!("embedding segment holds {} values, expected {rows} x {h}", buf.len);
                    }
                    rec.copy(buf, 0, &x, row * h, rows * h);
                }
            }
            row += seg.len();
        }
        self.model.record_layers(ctx, &mut rec, &x, n, &mut self.cache)?;
        rec.submit()?;
        self.last = Some((x, n));
        Ok(())
    }

    /// Logits [rows, vocab] for the last `rows` positions of the last step, read back.
    pub fn logits(&self, rows: usize) -> Result<Vec<f32>> {
        let (x, n) = self.last.as_ref().ok_or_else(|| anyhow::anyhow!("no prefill yet"))?;
        if rows > *n {
            bail!("asked for {rows} logits rows after a step of {n}");
        }
        let v = self.model.cfg.vocab_size;
        // In blocks that keep each logits buffer well under the binding limit.
        let block = ((64usize << 20) / (v * 4)).max(1);
        let mut out = Vec::with_capacity(rows * v);
        let mut first = n - rows;
        while first < *n {
            let r = block.min(n - first);
            let logits = self.ctx.scratch(r * v)?;
            let mut rec = Recorder::new(self.ctx);
            self.model.record_logits(self.ctx, &mut rec, x, first, r, &logits)?;
            rec.submit()?;
            out.extend(self.ctx.read::<f32>(&logits, 0, r * v)?);
            first += r;
        }
        Ok(out)
    }

    /// Chooses the next token after the last step and appends it to the context.
    pub fn next_token(&mut self) -> Result<u32> {
        self.choose(true)
    }

    /// [`Session::next_token`]; greedy with `lookahead`, the step after it is submitted
    /// while this one runs.
    fn choose(&mut self, lookahead: bool) -> Result<u32> {
        let (x, n) = self.last.take().ok_or_else(|| anyhow::anyhow!("no prefill yet"))?;
        let pos = self.cache.len;
        if pos >= self.cache.context {
            bail!("the context of {} tokens is full", self.cache.context);
        }
        if self.sampling.temperature == 0.0 {
            // A non-finite row is flagged in the id itself; its step runs on an embedding the
            // gather leaves unwritten, and is undone below.
            let step = match self.ahead.take() {
                Some(step) if step.pos == pos => step,
                _ => self.submit_greedy(pos, &x, n - 1)?,
            };
            self.cache.len = pos + 1;
            if lookahead && pos + 1 < self.cache.context {
                let next = self.submit_greedy(pos + 1, &step.x1, 0)?;
                self.cache.truncate(pos + 1);
                self.ahead = Some(next);
            }
            let t = step.id.wait::<u32>(self.ctx, step.submitted)?[0];
            if t == NON_FINITE {
                self.ahead = None;
                self.cache.truncate(pos);
                bail!(non_finite_logits(pos));
            }
            self.last = Some((step.x1, 1));
            return Ok(t);
        }
        let v = self.model.cfg.vocab_size;
        let logits = self.ctx.scratch(v)?;
        let mut rec = Recorder::new(self.ctx);
        self.model.record_logits(self.ctx, &mut rec, &x, n - 1, 1, &logits)?;
        rec.submit()?;
        let row = self.ctx.read::<f32>(&logits, 0, v)?;
        if row.iter().any(|l| !l.is_finite()) {
            bail!(non_finite_logits(pos));
        }
        let t = sample(&row, self.sampling.temperature, self.sampling.top_p, &mut self.rng);
        self.ctx.write(&self.ids, pos, &[t])?;
        let x1 = self.ctx.scratch(self.model.cfg.hidden_size)?;
        let mut rec = Recorder::new(self.ctx);
        self.record_feed(&mut rec, pos, &x1)?;
        rec.submit()?;
        self.last = Some((x1, 1));
        Ok(t)
    }

    /// Submits the greedy step for position `pos` (the cache holding `pos` positions): the
    /// logits of row `row` of `x`, their argmax into `ids[pos]`, that token through the
    /// decoder, and the copy of the id back, in one submit.
    fn submit_greedy(&mut self, pos: usize, x: &GpuBuffer, row: usize) -> Result<Step> {
        let logits = self.ctx.scratch(self.model.cfg.vocab_size)?;
        let x1 = self.ctx.scratch(self.model.cfg.hidden_size)?;
        let mut rec = Recorder::new(self.ctx);
        self.model.record_logits(self.ctx, &mut rec, x, row, 1, &logits)?;
        argmax(&mut rec, &logits, 0, self.model.cfg.vocab_size, &self.ids, pos)?;
        self.record_feed(&mut rec, pos, &x1)?;
        let id = rec.read_back(&self.ids, pos, 1)?;
        let submitted = rec.submit()?;
        Ok(Step { pos, x1, id, submitted })
    }

    /// Records the token whose id sits at `ids[pos]`: its embedding, gathered from the id on
    /// the GPU, goes through the decoder into `x1` and the cache.
    fn record_feed(&mut self, rec: &mut Recorder, pos: usize, x1: &GpuBuffer) -> Result<()> {
        self.model.record_embedding(rec, &self.ids, pos, 1, x1)?;
        self.model.record_layers(self.ctx, rec, x1, 1, &mut self.cache)
    }

    /// Generates up to `max_new` tokens, stopping after a token in `stop_ids` (which is
    /// included) or when `stop` returns true for the ids so far. Calls `on_token` per token.
    pub fn generate(
        &mut self,
        max_new: usize,
        stop_ids: &[u32],
        stop: &dyn Fn(&[u32]) -> bool,
        on_token: &mut dyn FnMut(u32),
    ) -> Result<Vec<u32>> {
        let mut out = Vec::new();
        while out.len() < max_new {
            if self.cache.len >= self.cache.context {
                bail!("the context of {} tokens filled up after {} generated tokens", self.cache.context, out.len());
            }
            // No step ahead after the last token allowed.
            let t = self.choose(out.len() + 1 < max_new)?;
            out.push(t);
            on_token(t);
            if stop_ids.contains(&t) || stop(&out) {
                break;
            }
        }
        Ok(out)
    }
}
