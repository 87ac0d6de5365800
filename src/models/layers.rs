//! Building blocks with weights, loaded by tensor name: `Linear` (PyTorch `nn.Linear`) and
//! `LayerNorm` (PyTorch `nn.LayerNorm`). Shapes are checked against the expected ones when
//! loading, so a mis-shaped checkpoint fails with the tensor's name.

use anyhow::Result;

use crate::gpu::{GpuBuffer, GpuContext, Recorder, WeightFormat};
use crate::kernels::{matmul, norm, Matrix, Rows};
use crate::weights::WeightStore;

/// `y = x W^T + b` with `W` [out_width, in_width] stored as `{prefix}.weight` and `b` as
/// `{prefix}.bias`.
pub struct Linear {
    pub weight: Matrix,
    pub bias: Option<GpuBuffer>,
}

impl Linear {
    /// Loads `{prefix}.weight` [out_width, in_width] and, when `with_bias`, `{prefix}.bias`.
    pub fn load(
        ctx: &GpuContext,
        store: &WeightStore,
        prefix: &str,
        out_width: usize,
        in_width: usize,
        with_bias: bool,
        format: WeightFormat,
    ) -> Result<Self> {
        let w = store.f32(&format!("{prefix}.weight"), &[out_width, in_width])?;
        let bias =
            if with_bias { Some(ctx.upload(&store.f32(&format!("{prefix}.bias"), &[out_width])?)?) } else { None };
        Ok(Self { weight: Matrix::upload(ctx, &w, out_width, in_width, format)?, bias })
    }

    pub fn in_width(&self) -> usize {
        self.weight.cols
    }

    pub fn out_width(&self) -> usize {
        self.weight.rows
    }

    /// Records `y = x W^T + b` for every row of `x`.
    pub fn forward(&self, rec: &mut Recorder, x: Rows, y: Rows) -> Result<()> {
        matmul::linear(rec, x, &self.weight, self.bias.as_ref(), y)
    }
}

/// PyTorch `nn.LayerNorm(width, eps)` with `{prefix}.weight` and `{prefix}.bias`.
pub struct LayerNorm {
    pub weight: GpuBuffer,
    pub bias: GpuBuffer,
    pub width: usize,
    pub eps: f32,
}

impl LayerNorm {
    pub fn load(ctx: &GpuContext, store: &WeightStore, prefix: &str, width: usize, eps: f32) -> Result<Self> {
        Ok(Self {
            weight: ctx.upload(&store.f32(&format!("{prefix}.weight"), &[width])?)?,
            bias: ctx.upload(&store.f32(&format!("{prefix}.bias"), &[width])?)?,
            width,
            eps,
        })
    }

    /// Records `out [x.rows, width] = LayerNorm(x)` (dense output rows).
    pub fn forward(&self, rec: &mut Recorder, x: Rows, out: &GpuBuffer) -> Result<()> {
        norm::layer_norm(rec, x, self.width, &self.weight, &self.bias, self.eps, out)
    }
}
