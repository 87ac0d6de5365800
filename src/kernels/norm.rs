//! Row-wise RMSNorm, LayerNorm and softmax.

use anyhow::{bail, Result};

use super::views::{u32_of, Rows};
use crate::gpu::kernel::{kernel_params, Binding, Entry, Kernel, KernelParams, Variant};
use crate::gpu::shaders::wgsl;
use crate::gpu::{GpuBuffer, Recorder};

kernel_params! {
    struct Params {
        rows: u32,
        width: u32,
        stride: u32,
        x_offset: u32,
        eps: f32,
        /// softmax: inputs are multiplied by this before exponentiating.
        scale: f32,
        _pad0: u32,
        _pad1: u32,
    }
}

const fn row(name: &'static str, bindings: &'static [&'static str]) -> Entry {
    Entry::linear(name, [64, 1, 1], [1, 1], bindings)
}

/// One workgroup of 64 invocations per row.
pub const NORM: Kernel = Kernel {
    name: "norm",
    sources: &[wgsl!("reduce.wgsl"), wgsl!("norm.wgsl")],
    params: Params::LAYOUT,
    bindings: &[
        Binding::read("x", 1),
        Binding::read("gamma", 2),
        Binding::read("beta", 3),
        Binding::read_write("out", 4),
    ],
    entries: &[
        row("rms_norm", &["x", "gamma", "out"]),
        row("layer_norm", &["x", "gamma", "beta", "out"]),
        row("softmax", &["x", "out"]),
    ],
    variants: Variant::ONLY,
};

/// One row-wise dispatch: `entry` over the rows of `x`, `width` values each.
struct RowOp<'b> {
    entry: &'static str,
    x: Rows<'b>,
    width: usize,
    gamma: Option<&'b GpuBuffer>,
    beta: Option<&'b GpuBuffer>,
    out: &'b GpuBuffer,
    eps: f32,
    scale: f32,
}

fn run(rec: &mut Recorder, op: RowOp) -> Result<()> {
    let RowOp { entry, x, width, gamma, beta, out, eps, scale } = op;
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
        ..Default::default()
    };
    let mut bindings = vec![("x", x.buf)];
    if let Some(g) = gamma {
        bindings.push(("gamma", g));
    }
    if let Some(b) = beta {
        bindings.push(("beta", b));
    }
    bindings.push(("out", out));
    rec.dispatch(&NORM, entry, &params, &bindings, x.rows)
}

/// out [rows, width] = RMSNorm(x) * gamma (HF LlamaRMSNorm).
pub fn rms_norm(rec: &mut Recorder, x: Rows, width: usize, gamma: &GpuBuffer, eps: f32, out: &GpuBuffer) -> Result<()> {
    run(rec, RowOp { entry: "rms_norm", x, width, gamma: Some(gamma), beta: None, out, eps, scale: 1.0 })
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
    run(rec, RowOp { entry: "layer_norm", x, width, gamma: Some(gamma), beta: Some(beta), out, eps, scale: 1.0 })
}

/// out [rows, width] = softmax(scale * x) along rows.
pub fn softmax(rec: &mut Recorder, x: Rows, width: usize, scale: f32, out: &GpuBuffer) -> Result<()> {
    run(rec, RowOp { entry: "softmax", x, width, gamma: None, beta: None, out, eps: 0.0, scale })
}
