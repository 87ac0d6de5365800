//! `C = A B` with strided operands: a transposed operand is a view with its strides
//! swapped, so both gradients of a Linear layer run on one kernel.

use anyhow::{bail, Result};

use crate::gpu::kernel::{kernel_params, Binding, Entry, Kernel, KernelParams, Variant};
use crate::gpu::shaders::wgsl;
use crate::gpu::{GpuBuffer, KernelFamily, Recorder};
use crate::kernels::views::{u32_of, Rows};

kernel_params! {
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
        _pad0: u32,
    }
}

/// The strided product over the extent [N, M] (columns of C along x, rows along y).
pub const GEMM: Kernel = Kernel {
    name: "gemm",
    sources: &[wgsl!("gemm.wgsl")],
    params: Params::LAYOUT,
    bindings: &[Binding::read("a", 1), Binding::read("b", 2), Binding::read_write("c", 3)],
    entries: &[
        // 8x8 invocations, 4x4 outputs each, no workgroup memory.
        Entry::planar("gemm_register", [8, 8, 1], [32, 32], &["a", "b", "c"]),
    ],
    variants: Variant::ONLY,
};

/// The entry point for a kernel family. Every family runs the register-blocked kernel:
/// it is the only strided gemm, it needs no workgroup memory so it runs on every adapter,
/// and training is off the inference path the families were measured on. A shared-memory
/// variant is one more entry in [`GEMM`] and one arm here, as in `matmul::entry_point`.
fn entry_point(family: KernelFamily) -> &'static str {
    match family {
        KernelFamily::RegisterBlocked | KernelFamily::Broadcast | KernelFamily::Tiled => "gemm_register",
    }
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
        ..Default::default()
    };
    let entry = entry_point(rec.ctx().policy.family);
    rec.dispatch(&GEMM, entry, &params, &[("a", a.buf), ("b", b.buf), ("c", c.buf)], [n, m])
}
