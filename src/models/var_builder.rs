//! Tensors of a checkpoint by scoped name, in the spirit of candle's `VarBuilder`: a model
//! loads `vb.pp("self_attn").linear("q_proj", out, in, true)` instead of formatting
//! `"{prefix}.self_attn.q_proj.weight"` at each call. Every read checks the stored shape
//! against the expected one, so a missing or mis-shaped tensor is an error naming it.

use std::fmt::Display;

use std::collections::BTreeMap;

use anyhow::{bail, Context, Result};

use crate::gpu::{GpuBuffer, GpuContext, WeightFormat};
use crate::kernels::Matrix;
use crate::models::layers::{LayerNorm, Linear};
use crate::models::vision::LoraMerge;
use crate::progress::{Progress, Silent};
use crate::weights::random::RandomWeights;
use crate::weights::WeightStore;

/// Where the tensors come from: a checkpoint, or random values of a model's shapes.
#[derive(Clone, Copy)]
enum Source<'a> {
    Store(&'a WeightStore),
    Random(&'a RandomWeights),
}

impl Source<'_> {
    fn contains(&self, name: &str) -> bool {
        match self {
            Source::Store(s) => s.contains(name),
            Source::Random(r) => r.contains(name),
        }
    }

    fn names(&self) -> Box<dyn Iterator<Item = &str> + '_> {
        match self {
            Source::Store(s) => Box::new(s.names()),
            Source::Random(r) => Box::new(r.names()),
        }
    }
}

/// A view of a [`WeightStore`] (or of [`RandomWeights`]) under a name prefix, uploading to
/// one GPU context. Weight matrices are stored in `format`; vectors (norms, biases,
/// embeddings) stay f32.
#[derive(Clone)]
pub struct VarBuilder<'a> {
    ctx: &'a GpuContext,
    source: Source<'a>,
    format: WeightFormat,
    progress: &'a dyn Progress,
    /// Names below this builder are `{prefix}.{name}` (or `name` at the root).
    prefix: String,
    /// LoRA adapters merged into the tensors they adapt as they are read.
    lora: Option<&'a LoraMerge>,
}

impl<'a> VarBuilder<'a> {
    /// The root of `store` (no prefix).
    pub fn new(ctx: &'a GpuContext, store: &'a WeightStore, format: WeightFormat) -> Self {
        Self { ctx, source: Source::Store(store), format, progress: &Silent, prefix: String::new(), lora: None }
    }

    /// The root of a random model (no prefix): the same loaders run on generated values.
    pub fn random(ctx: &'a GpuContext, weights: &'a RandomWeights, format: WeightFormat) -> Self {
        Self { ctx, source: Source::Random(weights), format, progress: &Silent, prefix: String::new(), lora: None }
    }

    /// The same builder, advancing `progress` by one step per tensor read (named in the
    /// report); the caller starts and finishes the job.
    pub fn with_progress(self, progress: &'a dyn Progress) -> Self {
        Self { progress, ..self }
    }

    /// The same builder, reading the tensors `lora` adapts with their adapters merged in.
    pub fn with_lora(self, lora: Option<&'a LoraMerge>) -> Self {
        Self { lora, ..self }
    }

    /// The scope `name` below this one (`name` may itself hold dots).
    pub fn pp(&self, name: impl Display) -> Self {
        Self { prefix: self.name(name), ..self.clone() }
    }

    pub fn ctx(&self) -> &'a GpuContext {
        self.ctx
    }

    /// The full name of `name` in this scope.
    pub fn name(&self, name: impl Display) -> String {
        if self.prefix.is_empty() {
            name.to_string()
        } else {
            format!("{}.{name}", self.prefix)
        }
    }

    pub fn contains(&self, name: impl Display) -> bool {
        let full = self.name(name);
        self.source.contains(&full) || self.lora.is_some_and(|l| l.contains(&full))
    }

    /// Fails when the checkpoint holds numbered scopes `{scope}.{i}.*` with `i >= count`
    /// (layers a model of `count` layers would leave unread), listing them; `field` is the
    /// config field that says `count`.
    pub fn check_no_layers_beyond(&self, scope: &str, count: usize, field: &str) -> Result<()> {
        let prefix = format!("{}.", self.name(scope));
        // index -> tensors under it
        let mut extra = BTreeMap::<usize, usize>::new();
        for name in self.source.names() {
            let index = name.strip_prefix(&prefix).and_then(|rest| rest.split('.').next()?.parse::<usize>().ok());
            if let Some(i) = index.filter(|&i| i >= count) {
                *extra.entry(i).or_default() += 1;
            }
        }
        if extra.is_empty() {
            return Ok(());
        }
        const SHOWN: usize = 4;
        let mut listed: Vec<String> =
            extra.iter().take(SHOWN).map(|(i, n)| format!("`{prefix}{i}.*` ({n} tensors)")).collect();
        if extra.len() > SHOWN {
            listed.push(format!("... {} more", extra.len() - SHOWN));
        }
        bail!(
            "the checkpoint has {} beyond {field} = {count}, which would go unused: the config does not describe these weights",
            listed.join(", ")
        )
    }

    /// Reads `name` as f32 values on the host, checking its shape.
    pub fn host(&self, name: impl Display, shape: &[usize]) -> Result<Vec<f32>> {
        self.read(&self.name(name), shape)
    }

    fn read(&self, full_name: &str, shape: &[usize]) -> Result<Vec<f32>> {
        self.progress.advance(1, full_name);
        match self.source {
            Source::Store(store) => {
                if let Some(merged) = self.lora.map(|l| l.read(store, full_name, shape)).transpose()?.flatten() {
                    return Ok(merged);
                }
                let values = store.f32(full_name, shape);
                store.release(full_name, 0..shape.first().copied().unwrap_or(1));
                values
            }
            Source::Random(random) => random.f32(full_name, shape),
        }
    }

    /// Uploads `name` (f32), checking its shape.
    pub fn tensor(&self, name: impl Display, shape: &[usize]) -> Result<GpuBuffer> {
        self.ctx.upload(&self.host(name, shape)?)
    }

    /// Uploads the weight matrix `name` of shape `shape` in this builder's format, as
    /// `shape[0]` rows of the remaining dimensions flattened (a conv weight [D, C, P, P]
    /// becomes [D, C*P*P]), streamed from the source in pieces of rows ([`Matrix::stream`]).
    pub fn matrix(&self, name: impl Display, shape: &[usize]) -> Result<Matrix> {
        let full = self.name(name);
        let rows = shape[0];
        let cols = shape[1..].iter().product();
        // A LoRA-adapted matrix is merged (W + scale B A) on the host as a whole and uploaded
        // from that copy: only the video tower takes adapters, and its matrices are small.
        if matches!(self.source, Source::Store(_)) && self.lora.is_some_and(|l| l.contains(&full)) {
            let data = self.read(&full, shape)?;
            return Matrix::upload(self.ctx, &data, rows, cols, self.format)
                .with_context(|| format!("uploading `{full}`"));
        }
        self.progress.advance(1, &full);
        self.stream(rows, cols, |row0, out| self.source_rows(&full, shape, row0, out))
            .with_context(|| format!("uploading `{full}`"))
    }

    /// [`Matrix::stream`] in this builder's format, the policy's storage and chunks of the
    /// adapter's binding limit.
    fn stream(&self, rows: usize, cols: usize, read: impl FnMut(usize, &mut [f32]) -> Result<()>) -> Result<Matrix> {
        let ctx = self.ctx;
        Matrix::stream(ctx, rows, cols, self.format, ctx.policy.weight_storage, ctx.max_binding_bytes(), read)
    }

    /// Uploads the matrices `names` (each `[rows, cols]`, the rows given per name, the same
    /// `cols` for all) as one matrix, their rows stacked in order: one matmul then computes
    /// all their outputs side by side (the decoder's q/k/v and gate/up projections). None
    /// may take a LoRA adapter.
    pub fn matrix_stacked(&self, names: &[(&str, usize)], cols: usize) -> Result<Matrix> {
        let parts: Vec<(String, [usize; 2])> = names.iter().map(|&(n, rows)| (self.name(n), [rows, cols])).collect();
        if let Some((full, _)) = parts.iter().find(|(full, _)| self.lora.is_some_and(|l| l.contains(full))) {
            bail!("`{full}` takes a LoRA adapter, which a stacked matrix cannot merge");
        }
        for (full, _) in &parts {
            self.progress.advance(1, full);
        }
        let rows = parts.iter().map(|(_, shape)| shape[0]).sum();
        let listed = || parts.iter().map(|(full, _)| format!("`{full}`")).collect::<Vec<_>>().join(", ");
        self.stream(rows, cols, |row0, out| {
            // `out` holds whole rows from `row0` of the stack; fill them part by part.
            let (mut first, mut done) = (0, 0);
            for (full, shape) in &parts {
                let (start, end) = (first, first + shape[0]);
                first = end;
                let at = row0 + done / cols;
                if at >= end || done == out.len() {
                    continue;
                }
                let n = (end - at).min((out.len() - done) / cols);
                self.source_rows(full, shape, at - start, &mut out[done..done + n * cols])?;
                done += n * cols;
            }
            Ok(())
        })
        .with_context(|| format!("uploading {} stacked", listed()))
    }

    /// Rows `row0..` of the tensor `full` into `out` (whole rows), from the checkpoint (then
    /// released from memory) or the random source.
    fn source_rows(&self, full: &str, shape: &[usize], row0: usize, out: &mut [f32]) -> Result<()> {
        match self.source {
            Source::Store(store) => {
                store.rows(full, shape, row0, out)?;
                let cols: usize = shape[1..].iter().product();
                store.release(full, row0..row0 + out.len() / cols);
                Ok(())
            }
            Source::Random(random) => random.rows(full, shape, row0, out),
        }
    }

    /// PyTorch `nn.Linear(in_width, out_width, bias)` under `name`: `name.weight`
    /// [out_width, in_width] and, with `bias`, `name.bias` `[out_width]`.
    pub fn linear(&self, name: impl Display, out_width: usize, in_width: usize, bias: bool) -> Result<Linear> {
        let vb = self.pp(name);
        let weight = vb.matrix("weight", &[out_width, in_width])?;
        let bias = if bias { Some(vb.tensor("bias", &[out_width])?) } else { None };
        Ok(Linear { weight, bias })
    }

    /// PyTorch `nn.LayerNorm(width, eps)` in this scope: `weight` and `bias` `[width]`.
    pub fn layer_norm(&self, width: usize, eps: f32) -> Result<LayerNorm> {
        Ok(LayerNorm { weight: self.tensor("weight", &[width])?, bias: self.tensor("bias", &[width])?, width, eps })
    }
}
