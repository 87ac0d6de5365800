//! Row-wise L2 normalisation (the retriever's output, PyTorch `F.normalize`) and its
//! gradient, on dense `[rows, width]` buffers.

use anyhow::{bail, Result};

use super::views::u32_of;
use crate::gpu::kernel::{kernel_params, Binding, Entry, Kernel, KernelParams, Variant};
use crate::gpu::shaders::wgsl;
use crate::gpu::{GpuBuffer, Recorder};

/// `F.normalize`'s default eps: rows are divided by `max(||x||, eps)`.
pub const NORMALIZE_EPS: f32 = 1e-12;

kernel_params! {
    struct Params {
        rows: u32,
        width: u32,
        eps: f32,
        _pad0: u32,
    }
}

/// One workgroup of 64 invocations per row.
pub const L2NORM: Kernel = Kernel {
    name: "l2norm",
    sources: &[wgsl!("reduce.wgsl"), wgsl!("l2norm.wgsl")],
    params: Params::LAYOUT,
    bindings: &[Binding::read("x", 1), Binding::read("dy", 2), Binding::read_write("out", 3)],
    entries: &[
        Entry::linear("l2_normalize", [64, 1, 1], [1, 1], &["x", "out"]),
        Entry::linear("l2_normalize_backward", [64, 1, 1], [1, 1], &["x", "dy", "out"]),
    ],
    variants: Variant::ONLY,
};

fn check(what: &str, rows: usize, width: usize, buffers: &[(&str, &GpuBuffer)]) -> Result<Params> {
    if rows == 0 || width == 0 {
        bail!("{what}: empty block {rows} x {width}");
    }
    for (name, buf) in buffers {
        if buf.len < rows * width {
            bail!("{what}: {name} holds {} values, {rows} x {width} needed", buf.len);
        }
    }
    Ok(Params { rows: u32_of(rows, "rows")?, width: u32_of(width, "width")?, eps: NORMALIZE_EPS, ..Default::default() })
}

/// out [rows, width] = x / max(||x||_2, 1e-12) per row.
pub fn l2_normalize(rec: &mut Recorder, x: &GpuBuffer, rows: usize, width: usize, out: &GpuBuffer) -> Result<()> {
    let params = check("l2_normalize", rows, width, &[("input", x), ("output", out)])?;
    rec.dispatch(&L2NORM, "l2_normalize", &params, &[("x", x), ("out", out)], rows)
}

/// dx [rows, width]: the gradient through [`l2_normalize`] of `x`, given the gradient `dy`
/// of its output.
pub fn l2_normalize_backward(
    rec: &mut Recorder,
    x: &GpuBuffer,
    dy: &GpuBuffer,
    rows: usize,
    width: usize,
    dx: &GpuBuffer,
) -> Result<()> {
    let params =
        check("l2_normalize_backward", rows, width, &[("input", x), ("output gradient", dy), ("input gradient", dx)])?;
    rec.dispatch(&L2NORM, "l2_normalize_backward", &params, &[("x", x), ("dy", dy), ("out", dx)], rows)
}
