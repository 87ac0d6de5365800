//! `C = A B` with strided operands: a transposed operand is a view with its strides
//! swapped, so both gradients of a Linear layer run on one kernel.

use anyhow::{bail, Result};

use crate::gpu::{shaders, GpuBuffer, Recorder};
use crate::kernels::views::{u32_of, Rows};

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    m: u32,
    n: u32,
    k: u32,
    a_offset: u32,
    a_row: u32,
    a_col: u32,
    b_offset: u32,
    b_row: u32,
    b_col: u32,
    c_offset: u32,
    c_stride: u32,
    _pad: u32,
}

/// A matrix operand: element (i, j) at `offset + i * row + j * col` of `buf`.
#[derive(Clone, Copy)]
pub struct MatView<'b> {
    pub buf: &'b GpuBuffer,
    pub offset: usize,
    pub row: usize,
    pub col: usize,
}

impl<'b> MatView<'b> {
    /// A row-major matrix with rows `stride` elements apart.
    pub fn row_major(buf: &'b GpuBuffer, offset: usize, stride: usize) -> Self {
        Self { buf, offset, row: stride, col: 1 }
    }

    /// The transpose of a row-major matrix with rows `stride` elements apart.
    pub fn transposed(buf: &'b GpuBuffer, offset: usize, stride: usize) -> Self {
        Self { buf, offset, row: 1, col: stride }
    }

    fn check(&self, rows: usize, cols: usize, what: &str) -> Result<()> {
        let last = self.offset + (rows - 1) * self.row + (cols - 1) * self.col;
        if last >= self.buf.len {
            bail!("gemm {what}: a {rows} x {cols} view reaches element {last}, past a buffer of {}", self.buf.len);
        }
        u32_of(last, "gemm operand extent")?;
        Ok(())
    }
}

/// Records `c [m, n] = a [m, k] b [k, n]` (c's rows `c.stride` apart; c.rows must be m).
pub fn gemm(rec: &mut Recorder, m: usize, n: usize, k: usize, a: MatView, b: MatView, c: Rows) -> Result<()> {
    if m == 0 || n == 0 || k == 0 {
        bail!("gemm: empty product {m} x {k} times {k} x {n}");
    }
    if c.rows != m {
        bail!("gemm: output has {} rows, product has {m}", c.rows);
    }
    a.check(m, k, "left operand")?;
    b.check(k, n, "right operand")?;
    c.check(n, "gemm output")?;
    let workgroups = [n.div_ceil(32), m.div_ceil(32), 1];
    if workgroups[0] > 65535 || workgroups[1] > 65535 {
        bail!("gemm of {m} x {n} is too large for one dispatch");
    }
    let params = Params {
        m: u32_of(m, "m")?,
        n: u32_of(n, "n")?,
        k: u32_of(k, "k")?,
        a_offset: u32_of(a.offset, "offset")?,
        a_row: u32_of(a.row, "stride")?,
        a_col: u32_of(a.col, "stride")?,
        b_offset: u32_of(b.offset, "offset")?,
        b_row: u32_of(b.row, "stride")?,
        b_col: u32_of(b.col, "stride")?,
        c_offset: u32_of(c.offset, "offset")?,
        c_stride: u32_of(c.stride, "stride")?,
        _pad: 0,
    };
    rec.dispatch(
        &shaders::GEMM,
        "gemm_register",
        &params,
        &[(1, a.buf), (2, b.buf), (3, c.buf)],
        [workgroups[0] as u32, workgroups[1] as u32, 1],
    );
    Ok(())
}
