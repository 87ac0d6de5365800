//! `Y = X W^T + b` (PyTorch Linear): tiled / register-blocked matmul and a matrix-vector path
//! for one-row decode, run once per row-chunk of W.

use anyhow::{bail, Result};

use super::matrix::Matrix;
use super::views::{u32_of, Rows};
use crate::gpu::kernel::{kernel_params, Binding, Entry, Kernel, KernelParams};
use crate::gpu::shaders::{wgsl, WEIGHT_VARIANTS};
use crate::gpu::{GpuBuffer, KernelFamily, Recorder};

kernel_params! {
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
        _pad0: u32,
        _pad1: u32,
    }
}

/// Every entry point reads the weight `w`, the input `x` and the bias (a one-word dummy
/// without one) and writes `y`.
const OPERANDS: &[&str] = &["w", "x", "bias", "y"];

/// The matmul over the extent [N, M] (output columns along x, rows along y), one variant
/// per weight format.
pub const MATMUL: Kernel = Kernel {
    name: "matmul",
    sources: &[wgsl!("matmul.wgsl")],
    params: Params::LAYOUT,
    bindings: &[Binding::read("w", 1), Binding::read("x", 2), Binding::read("bias", 3), Binding::read_write("y", 4)],
    entries: &[
        // 8x8 invocations, 4x4 outputs each.
        Entry::planar("mm_register", [8, 8, 1], [32, 32], OPERANDS),
        // 16x16 invocations, 4x4 outputs each, K staged through workgroup memory.
        Entry::planar("mm_tiled", [16, 16, 1], [64, 64], OPERANDS),
        // M = 1: one output value per invocation.
        Entry::linear("mv_register", [64, 1, 1], [64, 1], OPERANDS),
        // M = 1: four output values per workgroup, reduced over K.
        Entry::linear("mv_tiled", [64, 1, 1], [4, 1], OPERANDS),
    ],
    variants: WEIGHT_VARIANTS,
};

/// The entry point of a matmul: the family and whether it is the M = 1 path.
fn entry_point(family: KernelFamily, m: usize) -> &'static str {
    match (family, m == 1) {
        (KernelFamily::RegisterBlocked, false) => "mm_register",
        (KernelFamily::Tiled, false) => "mm_tiled",
        (KernelFamily::RegisterBlocked, true) => "mv_register",
        (KernelFamily::Tiled, true) => "mv_tiled",
    }
}

/// Records `y = x w^T (+ bias)` for x [M, K] and w [N, K]; y gets N columns of each row.
pub fn linear(rec: &mut Recorder, x: Rows, w: &Matrix, bias: Option<&GpuBuffer>, y: Rows) -> Result<()> {
    linear_with(rec, rec.ctx().policy.family, x, w, bias, y)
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
    let module = MATMUL.variant(w.format.variant_name());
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
            ..Default::default()
        };
        rec.dispatch(
            module,
            entry,
            &params,
            &[("w", &chunk.buf), ("x", x.buf), ("bias", bias.unwrap_or(dummy)), ("y", y.buf)],
            [n, x.rows],
        )?;
    }
    Ok(())
}
