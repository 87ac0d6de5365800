//! Column sums of a dense `[rows, width]` block, optionally of an element-wise product:
//! bias gradients (`sum_r dy`) and LayerNorm weight gradients (`sum_r dy * x_hat`).

use anyhow::{bail, Result};

use crate::gpu::kernel::{kernel_params, Binding, Entry, Kernel, KernelParams, Variant};
use crate::gpu::shaders::wgsl;
use crate::gpu::{GpuBuffer, Recorder};
use crate::kernels::views::u32_of;

kernel_params! {
    struct Params {
        rows: u32,
        width: u32,
        has_b: u32,
        _pad0: u32,
    }
}

/// One invocation per column, 64 per workgroup.
pub const COLUMN_SUMS: Kernel = Kernel {
    name: "column_sums",
    sources: &[wgsl!("column_sums.wgsl")],
    params: Params::LAYOUT,
    bindings: &[Binding::read("a", 1), Binding::read("b", 2), Binding::read_write("out", 3)],
    entries: &[Entry::linear("column_sums", [64, 1, 1], [64, 1], &["a", "b", "out"])],
    variants: Variant::ONLY,
};

/// out[c] = sum over rows of a[r, c] (times b[r, c] when `b` is given).
pub fn column_sums(
    rec: &mut Recorder,
    a: &GpuBuffer,
    b: Option<&GpuBuffer>,
    rows: usize,
    width: usize,
    out: &GpuBuffer,
) -> Result<()> {
    if rows == 0 || width == 0 {
        bail!("column_sums: empty block {rows} x {width}");
    }
    for (name, buf) in [("input", Some(a)), ("second input", b)] {
        if let Some(buf) = buf {
            if buf.len < rows * width {
                bail!("column_sums: {name} holds {} values, {rows} x {width} needed", buf.len);
            }
        }
    }
    if out.len < width {
        bail!("column_sums: output holds {} values, {width} needed", out.len);
    }
    let params = Params {
        rows: u32_of(rows, "rows")?,
        width: u32_of(width, "width")?,
        has_b: b.is_some() as u32,
        ..Default::default()
    };
    // The kernel does not read `b` without `has_b`; a one-word buffer fills it.
    let b = b.unwrap_or(rec.ctx().dummy());
    rec.dispatch(&COLUMN_SUMS, "column_sums", &params, &[("a", a), ("b", b), ("out", out)], width)
}
