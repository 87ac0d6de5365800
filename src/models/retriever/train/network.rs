//! The retriever as a trainable network on the GPU: a forward pass that keeps its
//! activations, the triplet loss, backpropagation and the Adam update, all recorded into
//! one submission per step.
//!
//! Layout per step: the batch's 3B rows (B anchors, B positives, B negatives) go through
//! the same weights at once, so the gradients of the three add up in the weight-gradient
//! products (as PyTorch accumulates them). Every parameter must fit one storage binding.

use anyhow::{bail, Context, Result};

use super::super::config::RetrieverConfig;
use super::super::embed::check_rows;
use super::super::params::{param_specs, RetrieverParams};
use crate::gpu::{GpuBuffer, GpuContext, Recorder, WeightFormat, WeightStorage};
use crate::kernels::elementwise::unary;
use crate::kernels::l2norm::{l2_normalize, l2_normalize_backward};
use crate::kernels::matmul::linear;
use crate::kernels::matrix::ChunkWords;
use crate::kernels::norm::layer_norm;
use crate::kernels::train::adam::{adam_step, Adam, AdamBuffers};
use crate::kernels::train::column_sums::column_sums;
use crate::kernels::train::gelu_grad::gelu_backward;
use crate::kernels::train::gemm::{gemm, MatView};
use crate::kernels::train::triplet::triplet_margin;
use crate::kernels::{Activation, Matrix, Rows, Span};

/// Which output the triplet loss sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LossOn {
    /// The L2-normalised embedding (the retriever's output, compared by cosine at
    /// retrieval time): the default.
    #[default]
    Normalised,
    /// The last Linear layer's output before normalisation, as RAG-Driver's
    /// `retrieval/train.py` does (its `MLP.forward` feeds the raw output to the loss).
    Raw,
}

/// The training objective: `nn.TripletMarginLoss(margin, p=2)`, mean over the batch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Objective {
    pub margin: f32,
    pub loss_on: LossOn,
}

impl Default for Objective {
    fn default() -> Self {
        Self { margin: 1.0, loss_on: LossOn::Normalised }
    }
}

/// A batch of triplets: `rows` holds [3 * triplets, input_dim] values, the anchors, then
/// the positives, then the negatives.
pub struct TripletBatch {
    pub rows: Vec<f32>,
    pub triplets: usize,
}

impl TripletBatch {
    /// Concatenates anchor, positive and negative rows ([triplets, width] each).
    pub fn from_parts(anchor: &[f32], positive: &[f32], negative: &[f32], width: usize) -> Result<Self> {
        if width == 0 || !anchor.len().is_multiple_of(width) || anchor.is_empty() {
            bail!("triplet batch: {} anchor values are not whole rows of {width}", anchor.len());
        }
        if positive.len() != anchor.len() || negative.len() != anchor.len() {
            bail!(
                "triplet batch: anchor, positive and negative hold {}, {} and {} values",
                anchor.len(),
                positive.len(),
                negative.len()
            );
        }
        Ok(Self { rows: [anchor, positive, negative].concat(), triplets: anchor.len() / width })
    }
}

/// One parameter tensor on the GPU with its gradient and Adam moments. The value is a
/// one-chunk [`Matrix`] so that the forward pass uses the engine's matmul directly.
struct GpuParam {
    value: Matrix,
    grad: GpuBuffer,
    m: GpuBuffer,
    v: GpuBuffer,
    len: usize,
}

impl GpuParam {
    fn new(ctx: &GpuContext, name: &str, data: &[f32], rows: usize, cols: usize) -> Result<Self> {
        // In a buffer whatever the policy: the optimiser updates the values in place.
        let value = Matrix::upload_split(
            ctx,
            data,
            rows,
            cols,
            WeightFormat::F32,
            WeightStorage::Buffer,
            ctx.max_binding_bytes(),
        )
        .with_context(|| format!("uploading `{name}`"))?;
        if value.chunks.len() != 1 {
            bail!("parameter `{name}` ({} bytes) does not fit one storage binding of this adapter; training needs each tensor in one", value.bytes());
        }
        let len = rows * cols;
        Ok(Self { value, grad: ctx.zeros(len)?, m: ctx.zeros(len)?, v: ctx.zeros(len)?, len })
    }

    fn buf(&self) -> &GpuBuffer {
        match &self.value.chunks[0].words {
            ChunkWords::Buffer(buf) => buf,
            ChunkWords::Texture(_) => unreachable!("parameters are uploaded as buffers"),
        }
    }
}

/// What the forward pass keeps for the backward pass.
struct Forward {
    input: GpuBuffer,
    /// LayerNorm of the input without its affine part (x_hat), for the weight gradient.
    x_hat: Option<GpuBuffer>,
    /// LayerNorm output (the first Linear's input).
    normed: Option<GpuBuffer>,
    /// Output of each Linear layer (before the GELU).
    pre: Vec<GpuBuffer>,
    /// GELU of each Linear output but the last.
    post: Vec<GpuBuffer>,
    /// The L2-normalised output (with [`LossOn::Normalised`]).
    normalised: Option<GpuBuffer>,
}

impl Forward {
    fn layer_input(&self, i: usize) -> &GpuBuffer {
        if i == 0 {
            self.normed.as_ref().unwrap_or(&self.input)
        } else {
            &self.post[i - 1]
        }
    }

    fn loss_input(&self) -> &GpuBuffer {
        self.normalised.as_ref().unwrap_or_else(|| self.pre.last().expect("at least one layer"))
    }
}

/// The retriever's parameters on the GPU with the optimiser's state.
pub struct TrainableRetriever<'c> {
    ctx: &'c GpuContext,
    config: RetrieverConfig,
    objective: Objective,
    adam: Adam,
    params: Vec<GpuParam>,
    /// Ones and zeros of the input width: LayerNorm with them gives x_hat.
    ones: GpuBuffer,
    zeros: GpuBuffer,
    steps: u64,
}

impl<'c> TrainableRetriever<'c> {
    pub fn new(ctx: &'c GpuContext, params: &RetrieverParams, objective: Objective, adam: Adam) -> Result<Self> {
        let config = params.config.clone();
        config.validate()?;
        let gpu_params = param_specs(&config)
            .iter()
            .zip(&params.values)
            .map(|(spec, data)| {
                let (rows, cols) = match spec.shape[..] {
                    [rows, cols] => (rows, cols),
                    _ => (1, spec.len()),
                };
                GpuParam::new(ctx, &spec.name, data, rows, cols)
            })
            .collect::<Result<_>>()?;
        let in_dim = config.input_dim();
        Ok(Self {
            ctx,
            objective,
            adam,
            params: gpu_params,
            ones: ctx.upload(&vec![1.0f32; in_dim])?,
            zeros: ctx.zeros(in_dim)?,
            config,
            steps: 0,
        })
    }

    pub fn config(&self) -> &RetrieverConfig {
        &self.config
    }

    /// Adam steps taken so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    fn norm(&self) -> Option<(&GpuParam, &GpuParam)> {
        self.config.layer_norm.then(|| (&self.params[0], &self.params[1]))
    }

    fn linear(&self, i: usize) -> (&GpuParam, &GpuParam) {
        let base = if self.config.layer_norm { 2 } else { 0 } + 2 * i;
        (&self.params[base], &self.params[base + 1])
    }

    fn check_batch(&self, batch: &TripletBatch) -> Result<()> {
        if batch.triplets == 0 {
            bail!("empty triplet batch");
        }
        check_rows(&batch.rows, 3 * batch.triplets, self.config.input_dim(), "triplet batch")
    }

    fn record_forward(&self, rec: &mut Recorder, batch: &TripletBatch) -> Result<Forward> {
        let ctx = self.ctx;
        let rows = 3 * batch.triplets;
        let in_dim = self.config.input_dim();
        let input = ctx.scratch(rows * in_dim)?;
        ctx.write(&input, 0, &batch.rows)?;
        let eps = self.config.layer_norm_eps as f32;
        let (x_hat, normed) = match self.norm() {
            Some((gamma, beta)) => {
                let x_hat = ctx.scratch(rows * in_dim)?;
                layer_norm(rec, Rows::dense(&input, rows, in_dim), in_dim, &self.ones, &self.zeros, eps, &x_hat)?;
                let normed = ctx.scratch(rows * in_dim)?;
                layer_norm(rec, Rows::dense(&input, rows, in_dim), in_dim, gamma.buf(), beta.buf(), eps, &normed)?;
                (Some(x_hat), Some(normed))
            }
            None => (None, None),
        };
        let mut fwd = Forward { input, x_hat, normed, pre: Vec::new(), post: Vec::new(), normalised: None };
        let layers = self.config.dims.len();
        for i in 0..layers {
            let (w, b) = self.linear(i);
            let out_dim = w.value.rows;
            let z = ctx.scratch(rows * out_dim)?;
            linear(
                rec,
                Rows::dense(fwd.layer_input(i), rows, w.value.cols),
                &w.value,
                Some(b.buf()),
                Rows::dense(&z, rows, out_dim),
            )?;
            if i + 1 < layers {
                let a = ctx.scratch(rows * out_dim)?;
                unary(rec, Activation::Gelu, rows * out_dim, Span::of(&z), Span::of(&a))?;
                fwd.post.push(a);
            }
            fwd.pre.push(z);
        }
        if self.objective.loss_on == LossOn::Normalised {
            let d = self.config.output_dim();
            let e = ctx.scratch(rows * d)?;
            l2_normalize(rec, fwd.pre.last().expect("at least one layer"), rows, d, &e)?;
            fwd.normalised = Some(e);
        }
        Ok(fwd)
    }

    /// Records the loss; returns the per-triplet losses and the gradient of their mean
    /// with respect to the loss input.
    fn record_loss(&self, rec: &mut Recorder, fwd: &Forward, triplets: usize) -> Result<(GpuBuffer, GpuBuffer)> {
        let d = self.config.output_dim();
        let losses = self.ctx.scratch(triplets)?;
        let grad = self.ctx.scratch(3 * triplets * d)?;
        triplet_margin(rec, fwd.loss_input(), triplets, d, self.objective.margin, &losses, &grad)?;
        Ok((losses, grad))
    }

    fn record_backward(&self, rec: &mut Recorder, fwd: &Forward, d_loss_input: GpuBuffer, rows: usize) -> Result<()> {
        let ctx = self.ctx;
        let d = self.config.output_dim();
        let mut dz = match fwd.normalised {
            Some(_) => {
                let dy = ctx.scratch(rows * d)?;
                l2_normalize_backward(rec, fwd.pre.last().expect("at least one layer"), &d_loss_input, rows, d, &dy)?;
                dy
            }
            None => d_loss_input,
        };
        for i in (0..self.config.dims.len()).rev() {
            let (w, b) = self.linear(i);
            let (out_dim, in_dim) = (w.value.rows, w.value.cols);
            // dW = dZ^T H, db = column sums of dZ.
            gemm(
                rec,
                out_dim,
                in_dim,
                rows,
                MatView::transposed(&dz, 0, out_dim),
                MatView::row_major(fwd.layer_input(i), 0, in_dim),
                Rows::dense(&w.grad, out_dim, in_dim),
            )?;
            column_sums(rec, &dz, None, rows, out_dim, &b.grad)?;
            let norm = self.norm();
            if i == 0 && norm.is_none() {
                break;
            }
            // dH = dZ W.
            let dh = ctx.scratch(rows * in_dim)?;
            gemm(
                rec,
                rows,
                in_dim,
                out_dim,
                MatView::row_major(&dz, 0, out_dim),
                MatView::row_major(w.buf(), 0, in_dim),
                Rows::dense(&dh, rows, in_dim),
            )?;
            if i > 0 {
                let next = ctx.scratch(rows * in_dim)?;
                gelu_backward(rec, rows * in_dim, Span::of(&fwd.pre[i - 1]), Span::of(&dh), Span::of(&next))?;
                dz = next;
            } else if let (Some((gamma, beta)), Some(x_hat)) = (norm, &fwd.x_hat) {
                column_sums(rec, &dh, Some(x_hat), rows, in_dim, &gamma.grad)?;
                column_sums(rec, &dh, None, rows, in_dim, &beta.grad)?;
            }
        }
        Ok(())
    }

    fn mean_loss(&self, losses: &GpuBuffer, triplets: usize) -> Result<f64> {
        let values: Vec<f32> = self.ctx.read(losses, 0, triplets)?;
        Ok(values.iter().map(|&v| v as f64).sum::<f64>() / triplets as f64)
    }

    /// One optimisation step on `batch`: forward, loss, backward, Adam. Returns the mean
    /// loss before the update.
    pub fn step(&mut self, batch: &TripletBatch) -> Result<f64> {
        self.check_batch(batch)?;
        self.steps += 1;
        let mut rec = Recorder::new(self.ctx);
        let fwd = self.record_forward(&mut rec, batch)?;
        let (losses, grad) = self.record_loss(&mut rec, &fwd, batch.triplets)?;
        self.record_backward(&mut rec, &fwd, grad, 3 * batch.triplets)?;
        for p in &self.params {
            adam_step(
                &mut rec,
                &self.adam,
                self.steps,
                p.len,
                AdamBuffers { param: p.buf(), grad: &p.grad, m: &p.m, v: &p.v },
            )?;
        }
        rec.submit()?;
        self.mean_loss(&losses, batch.triplets)
    }

    /// The mean loss on `batch` without changing anything (held-out evaluation).
    pub fn loss(&self, batch: &TripletBatch) -> Result<f64> {
        self.check_batch(batch)?;
        let mut rec = Recorder::new(self.ctx);
        let fwd = self.record_forward(&mut rec, batch)?;
        let (losses, _grad) = self.record_loss(&mut rec, &fwd, batch.triplets)?;
        rec.submit()?;
        self.mean_loss(&losses, batch.triplets)
    }

    fn read_all(&self, which: impl Fn(&GpuParam) -> &GpuBuffer) -> Result<RetrieverParams> {
        let values = self.params.iter().map(|p| self.ctx.read(which(p), 0, p.len)).collect::<Result<_>>()?;
        Ok(RetrieverParams { config: self.config.clone(), values })
    }

    /// The current parameters.
    pub fn params(&self) -> Result<RetrieverParams> {
        self.read_all(GpuParam::buf)
    }

    /// The gradients of the last [`step`](Self::step) (zeros before the first).
    pub fn gradients(&self) -> Result<RetrieverParams> {
        self.read_all(|p| &p.grad)
    }
}
