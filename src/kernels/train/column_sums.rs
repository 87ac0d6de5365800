//! Column sums of a dense `[rows, width]` block, optionally of an element-wise product:
//! bias gradients (`sum_r dy`) and LayerNorm weight gradients (`sum_r dy * x_hat`).

use anyhow::{bail, Result};

use crate::gpu::{grid, shaders, GpuBuffer, Recorder};
use crate::kernels::views::u32_of;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    rows: u32,
    width: u32,
    has_b: u32,
    _pad: u32,
}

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
    let params =
        Params { rows: u32_of(rows, "rows")?, width: u32_of(width, "width")?, has_b: b.is_some() as u32, _pad: 0 };
    // The kernel does not read binding 2 without `has_b`; a one-word buffer fills it.
    let b = b.unwrap_or(rec.ctx().dummy());
    rec.dispatch(
        &shaders::COLUMN_SUMS,
        "column_sums",
        &params,
        &[(1, a), (2, b), (3, out)],
        grid(width.div_ceil(64) as u32),
    );
    Ok(())
}
