//! The retriever on the GPU: input rows -> LayerNorm -> Linear/GELU chain -> L2 norm.

use std::path::Path;

use anyhow::{bail, Result};

use super::config::RetrieverConfig;
use super::params::RetrieverParams;
use crate::gpu::{GpuBuffer, GpuContext, Recorder, WeightFormat};
use crate::kernels::elementwise::unary;
use crate::kernels::l2norm::l2_normalize;
use crate::kernels::matmul::linear;
use crate::kernels::norm::layer_norm;
use crate::kernels::{Activation, Matrix, Rows, Span};

/// Rows embedded per submission (bounded further by the binding limit for wide layers).
const ROWS_PER_PASS: usize = 1024;

/// A loaded retriever: weights resident on the GPU (f32).
pub struct Retriever {
    pub config: RetrieverConfig,
    norm: Option<(GpuBuffer, GpuBuffer)>,
    layers: Vec<(Matrix, GpuBuffer)>,
}

/// Checks that `input` holds `n` finite rows of `width` values, naming the first bad row.
pub fn check_rows(input: &[f32], n: usize, width: usize, what: &str) -> Result<()> {
    if input.len() != n * width {
        bail!("{what}: {} values are not {n} rows of {width}", input.len());
    }
    if let Some(i) = input.iter().position(|v| !v.is_finite()) {
        bail!("{what}: row {}, column {} is not finite ({})", i / width, i % width, input[i]);
    }
    Ok(())
}

impl Retriever {
    /// Loads `DIR/retriever.json` and `DIR/retriever.safetensors` onto the GPU.
    pub fn load(ctx: &GpuContext, dir: &Path) -> Result<Self> {
        Self::from_params(ctx, &RetrieverParams::load(dir)?)
    }

    pub fn from_params(ctx: &GpuContext, params: &RetrieverParams) -> Result<Self> {
        let config = params.config.clone();
        let norm = match params.norm() {
            Some((w, b)) => Some((ctx.upload(w)?, ctx.upload(b)?)),
            None => None,
        };
        let layers = (0..config.dims.len())
            .map(|i| {
                let (w, b) = params.linear(i);
                Ok((
                    Matrix::upload(ctx, w, config.dims[i], config.layer_input_dim(i), WeightFormat::F32)?,
                    ctx.upload(b)?,
                ))
            })
            .collect::<Result<_>>()?;
        Ok(Self { config, norm, layers })
    }

    /// Embeds `n` rows of `input` ([n, video_dim + signal_dim], row-major) into unit rows
    /// [n, output_dim].
    pub fn embed(&self, ctx: &GpuContext, input: &[f32], n: usize) -> Result<Vec<f32>> {
        let in_dim = self.config.input_dim();
        check_rows(input, n, in_dim, "retriever input")?;
        let widest = self.config.dims.iter().copied().chain([in_dim]).max().unwrap_or(in_dim);
        let per_pass = ROWS_PER_PASS.min((ctx.max_binding_bytes() / (4 * widest as u64)) as usize).max(1);
        let mut out = Vec::with_capacity(n * self.config.output_dim());
        for start in (0..n).step_by(per_pass) {
            let rows = per_pass.min(n - start);
            out.extend(self.embed_pass(ctx, &input[start * in_dim..(start + rows) * in_dim], rows)?);
        }
        Ok(out)
    }

    fn embed_pass(&self, ctx: &GpuContext, input: &[f32], rows: usize) -> Result<Vec<f32>> {
        let in_dim = self.config.input_dim();
        let x = ctx.scratch(input.len())?;
        ctx.write(&x, 0, input)?;
        let mut rec = Recorder::new(ctx);
        let mut h = x;
        if let Some((gamma, beta)) = &self.norm {
            let normed = ctx.scratch(rows * in_dim)?;
            layer_norm(
                &mut rec,
                Rows::dense(&h, rows, in_dim),
                in_dim,
                gamma,
                beta,
                self.config.layer_norm_eps as f32,
                &normed,
            )?;
            h = normed;
        }
        let last = self.layers.len() - 1;
        for (i, (w, b)) in self.layers.iter().enumerate() {
            let z = ctx.scratch(rows * w.rows)?;
            linear(&mut rec, Rows::dense(&h, rows, w.cols), w, Some(b), Rows::dense(&z, rows, w.rows))?;
            h = if i < last {
                let a = ctx.scratch(rows * w.rows)?;
                unary(&mut rec, Activation::Gelu, rows * w.rows, Span::of(&z), Span::of(&a))?;
                a
            } else {
                z
            };
        }
        let d = self.config.output_dim();
        let out = ctx.scratch(rows * d)?;
        l2_normalize(&mut rec, &h, rows, d, &out)?;
        rec.submit()?;
        ctx.read(&out, 0, rows * d)
    }
}
