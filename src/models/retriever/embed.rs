//! The retriever on the GPU: input rows -> LayerNorm -> Linear/GELU chain -> L2 norm.

use std::path::Path;

use anyhow::{bail, Context, Result};

use super::config::RetrieverConfig;
use super::params::{check_tensor_names, weights_path};
use crate::gpu::{GpuContext, Recorder, WeightFormat};
use crate::kernels::elementwise::unary;
use crate::kernels::l2norm::l2_normalize;
use crate::kernels::{Activation, Rows, Span};
use crate::models::layers::{LayerNorm, Linear};
use crate::models::var_builder::VarBuilder;
use crate::weights::WeightStore;

/// Rows embedded per submission (bounded further by the binding limit for wide layers).
const ROWS_PER_PASS: usize = 1024;

/// A loaded retriever: weights resident on the GPU (f32).
pub struct Retriever {
    pub config: RetrieverConfig,
    norm: Option<LayerNorm>,
    layers: Vec<Linear>,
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
    /// Loads `DIR/retriever.json` and `DIR/retriever.safetensors` or `retriever.bin` (exactly the tensors of
    /// `params::param_specs`) onto the GPU.
    pub fn load(ctx: &GpuContext, dir: &Path) -> Result<Self> {
        let config = RetrieverConfig::load(dir)?;
        let path = weights_path(dir);
        let store = WeightStore::open_files(std::slice::from_ref(&path))?;
        Self::from_store(ctx, &store, config).with_context(|| format!("loading {}", path.display()))
    }

    fn from_store(ctx: &GpuContext, store: &WeightStore, config: RetrieverConfig) -> Result<Self> {
        check_tensor_names(store, &config)?;
        let vb = VarBuilder::new(ctx, store, WeightFormat::F32);
        let norm = if config.layer_norm {
            Some(vb.pp("norm").layer_norm(config.input_dim(), config.layer_norm_eps as f32)?)
        } else {
            None
        };
        let layers = (0..config.dims.len())
            .map(|i| vb.pp("layers").linear(i, config.dims[i], config.layer_input_dim(i), true))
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
        if let Some(norm) = &self.norm {
            let normed = ctx.scratch(rows * in_dim)?;
            norm.record(&mut rec, Rows::dense(&h, rows, in_dim), &normed)?;
            h = normed;
        }
        let last = self.layers.len() - 1;
        for (i, layer) in self.layers.iter().enumerate() {
            let (in_width, out_width) = (layer.in_width(), layer.out_width());
            let z = ctx.scratch(rows * out_width)?;
            layer.record(&mut rec, Rows::dense(&h, rows, in_width), Rows::dense(&z, rows, out_width))?;
            h = if i < last {
                let a = ctx.scratch(rows * out_width)?;
                unary(&mut rec, Activation::Gelu, rows * out_width, Span::of(&z), Span::of(&a))?;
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
