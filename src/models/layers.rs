//! Building blocks with weights: `Linear` (PyTorch `nn.Linear`) and `LayerNorm` (PyTorch
//! `nn.LayerNorm`), loaded by name through [`crate::models::var_builder::VarBuilder`].

use anyhow::Result;

use crate::gpu::{GpuBuffer, Recorder};
use crate::kernels::{matmul, norm, Matrix, Rows};

/// `y = x W^T + b` with `W` [out_width, in_width].
pub struct Linear {
    pub weight: Matrix,
    pub bias: Option<GpuBuffer>,
}

impl Linear {
    pub fn in_width(&self) -> usize {
        self.weight.cols
    }

    pub fn out_width(&self) -> usize {
        self.weight.rows
    }

    /// Records `y = x W^T + b` for every row of `x`.
    pub fn record(&self, rec: &mut Recorder, x: Rows, y: Rows) -> Result<()> {
        matmul::linear(rec, x, &self.weight, self.bias.as_ref(), y)
    }
}

/// `LayerNorm(width, eps)` with its affine `weight` and `bias` `[width]`.
pub struct LayerNorm {
    pub weight: GpuBuffer,
    pub bias: GpuBuffer,
    pub width: usize,
    pub eps: f32,
}

impl LayerNorm {
    /// Records `out [x.rows, width] = LayerNorm(x)` (dense output rows).
    pub fn record(&self, rec: &mut Recorder, x: Rows, out: &GpuBuffer) -> Result<()> {
        norm::layer_norm(rec, x, self.width, &self.weight, &self.bias, self.eps, out)
    }
}
