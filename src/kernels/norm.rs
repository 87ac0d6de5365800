//! Row-wise RMSNorm, LayerNorm and softmax.

use anyhow::{bail, Result};

use super::views::{u32_of, Rows};
use crate::gpu::{grid, shaders, GpuBuffer, Recorder};

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    rows: u32,
    width: u32,
    stride: u32,
    x_offset: u32,
    eps: f32,
    scale: f32,
    _pad: [u32; 2],
}

fn run(
    rec: &mut Recorder,
    entry: &'static str,
    x: Rows,
    width: usize,
    gamma: Option<&GpuBuffer>,
    beta: Option<&GpuBuffer>,
    out: &GpuBuffer,
    eps: f32,
    scale: f32,
) -> Result<()> {
    x.check(width, entry)?;
    for (name, p) in [("weight", gamma), ("bias", beta)] {
        if let Some(p) = p {
            if p.len < width {
                bail!("{entry}: {name} has {} values, rows have {width}", p.len);
            }
        }
    }
    if out.len < x.rows * width {
        bail!("{entry}: output buffer too small");
    }
    let params = Params {
        rows: u32_of(x.rows, "rows")?,
        width: u32_of(width, "width")?,
        stride: u32_of(x.stride, "stride")?,
        x_offset: u32_of(x.offset, "offset")?,
        eps,
        scale,
        _pad: [0; 2],
    };
    let mut bindings = vec![(1, x.buf)];
    if let Some(g) = gamma {
        bindings.push((2, g));
    }
    if let Some(b) = beta {
        bindings.push((3, b));
    }
    bindings.push((4, out));
    rec.dispatch(&shaders::NORM, entry, &params, &bindings, grid(x.rows as u32));
    Ok(())
}

/// out [rows, width] = RMSNorm(x) * gamma (HF LlamaRMSNorm).
pub fn rms_norm(rec: &mut Recorder, x: Rows, width: usize, gamma: &GpuBuffer, eps: f32, out: &GpuBuffer) -> Result<()> {
    run(rec, "rms_norm", x, width, Some(gamma), None, out, eps, 1.0)
}

/// out [rows, width] = LayerNorm(x) * gamma + beta (PyTorch nn.LayerNorm).
pub fn layer_norm(
    rec: &mut Recorder,
    x: Rows,
    width: usize,
    gamma: &GpuBuffer,
    beta: &GpuBuffer,
    eps: f32,
    out: &GpuBuffer,
) -> Result<()> {
    run(rec, "layer_norm", x, width, Some(gamma), Some(beta), out, eps, 1.0)
}

/// out [rows, width] = softmax(scale * x) along rows.
pub fn softmax(rec: &mut Recorder, x: Rows, width: usize, scale: f32, out: &GpuBuffer) -> Result<()> {
    run(rec, "softmax", x, width, None, None, out, 0.0, scale)
}
