//! `Y = X W^T + b` (PyTorch Linear): tiled / register-blocked matmul and a matrix-vector path
//! for one-row decode, run once per row-chunk of W.

use anyhow::{bail, Result};

use super::matrix::Matrix;
use super::views::{u32_of, Rows};
use crate::gpu::{grid, shaders, GpuBuffer, KernelFamily, Recorder};

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    m: u32,
    n: u32,
    k: u32,
    has_bias: u32,
    x_stride: u32,
    w_stride: u32,
    y_stride: u32,
    y_offset: u32,
    bias_offset: u32,
    x_offset: u32,
    _pad: [u32; 2],
}

/// The kernel variant used for a matmul: the family and whether it is the M = 1 path.
pub fn entry_point(family: KernelFamily, m: usize) -> &'static str {
    match (family, m == 1) {
        (KernelFamily::RegisterBlocked, false) => "mm_register",
        (KernelFamily::Tiled, false) => "mm_tiled",
        (KernelFamily::RegisterBlocked, true) => "mv_register",
        (KernelFamily::Tiled, true) => "mv_tiled",
    }
}

/// Records `y = x w^T (+ bias)` for x [M, K] and w [N, K]; y gets N columns of each row.
pub fn linear(rec: &mut Recorder, x: Rows, w: &Matrix, bias: Option<&GpuBuffer>, y: Rows) -> Result<()> {
    linear_with(rec, rec.ctx().family, x, w, bias, y)
}

/// [`linear`] with an explicit kernel family (tests cover every variant).
pub fn linear_with(
    rec: &mut Recorder,
    family: KernelFamily,
    x: Rows,
    w: &Matrix,
    bias: Option<&GpuBuffer>,
    y: Rows,
) -> Result<()> {
    x.check(w.cols, "matmul input")?;
    y.check(w.rows, "matmul output")?;
    if x.rows != y.rows {
        bail!("matmul: {} input rows but {} output rows", x.rows, y.rows);
    }
    if let Some(b) = bias {
        if b.len < w.rows {
            bail!("matmul: bias has {} values, weight has {} rows", b.len, w.rows);
        }
    }
    let dummy = rec.ctx().dummy();
    let entry = entry_point(family, x.rows);
    for chunk in &w.chunks {
        let n = chunk.rows;
        let params = Params {
            m: u32_of(x.rows, "rows")?,
            n: u32_of(n, "cols")?,
            k: u32_of(w.cols, "K")?,
            has_bias: bias.is_some() as u32,
            x_stride: u32_of(x.stride, "x stride")?,
            w_stride: u32_of(w.stride, "w stride")?,
            y_stride: u32_of(y.stride, "y stride")?,
            y_offset: u32_of(y.offset + chunk.row0, "y offset")?,
            bias_offset: u32_of(chunk.row0, "bias offset")?,
            x_offset: u32_of(x.offset, "x offset")?,
            _pad: [0; 2],
        };
        let workgroups = match entry {
            "mm_register" => [n.div_ceil(32) as u32, x.rows.div_ceil(32) as u32, 1],
            "mm_tiled" => [n.div_ceil(64) as u32, x.rows.div_ceil(64) as u32, 1],
            "mv_register" => grid(n.div_ceil(64) as u32),
            _ => grid(n.div_ceil(4) as u32),
        };
        if workgroups[0] > 65535 || workgroups[1] > 65535 {
            bail!("matmul of {} x {n} is too large for one dispatch", x.rows);
        }
        rec.dispatch(
            shaders::matmul(w.format),
            entry,
            &params,
            &[(1, &chunk.buf), (2, x.buf), (3, bias.unwrap_or(dummy)), (4, y.buf)],
            workgroups,
        );
    }
    Ok(())
}
