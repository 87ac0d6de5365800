//! Row-wise L2 normalisation (the retriever's output, PyTorch `F.normalize`) and its
//! gradient, on dense `[rows, width]` buffers.

use anyhow::{bail, Result};

use super::views::u32_of;
use crate::gpu::{grid, shaders, GpuBuffer, Recorder};

/// `F.normalize`'s default eps: rows are divided by `max(||x||, eps)`.
pub const NORMALIZE_EPS: f32 = 1e-12;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    rows: u32,
    width: u32,
    eps: f32,
    _pad: u32,
}

fn check(what: &str, rows: usize, width: usize, buffers: &[(&str, &GpuBuffer)]) -> Result<Params> {
    if rows == 0 || width == 0 {
        bail!("{what}: empty block {rows} x {width}");
    }
    for (name, buf) in buffers {
        if buf.len < rows * width {
            bail!("{what}: {name} holds {} values, {rows} x {width} needed", buf.len);
        }
    }
    Ok(Params { rows: u32_of(rows, "rows")?, width: u32_of(width, "width")?, eps: NORMALIZE_EPS, _pad: 0 })
}

/// out [rows, width] = x / max(||x||_2, 1e-12) per row.
pub fn l2_normalize(rec: &mut Recorder, x: &GpuBuffer, rows: usize, width: usize, out: &GpuBuffer) -> Result<()> {
    let params = check("l2_normalize", rows, width, &[("input", x), ("output", out)])?;
    rec.dispatch(&shaders::L2NORM, "l2_normalize", &params, &[(1, x), (3, out)], grid(params.rows));
    Ok(())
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
    rec.dispatch(&shaders::L2NORM, "l2_normalize_backward", &params, &[(1, x), (2, dy), (3, dx)], grid(params.rows));
    Ok(())
}
