//! Gradient of the erf GELU (`shaders/elementwise_grad.wgsl`, an extension of the
//! element-wise module).

use anyhow::{bail, Result};

use crate::gpu::{grid, shaders, Recorder};
use crate::kernels::views::u32_of;
use crate::kernels::Span;

/// The parameter block of `shaders/elementwise.wgsl`, which the gradient module shares.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    n: u32,
    a_offset: u32,
    b_offset: u32,
    out_offset: u32,
    scalar: f32,
    width: u32,
    _pad: [u32; 2],
}

/// dx[i] = dy[i] * GELU'(x[i]) for n values, with x the GELU's input.
pub fn gelu_backward(rec: &mut Recorder, n: usize, x: Span, dy: Span, dx: Span) -> Result<()> {
    if n == 0 {
        return Ok(());
    }
    for (name, s) in [("input", x), ("output gradient", dy), ("input gradient", dx)] {
        if s.offset + n > s.buf.len {
            bail!("gelu_backward: {name}: {n} values at {} overflow a buffer of {}", s.offset, s.buf.len);
        }
    }
    let params = Params {
        n: u32_of(n, "n")?,
        a_offset: u32_of(x.offset, "offset")?,
        b_offset: u32_of(dy.offset, "offset")?,
        out_offset: u32_of(dx.offset, "offset")?,
        scalar: 0.0,
        width: 0,
        _pad: [0; 2],
    };
    rec.dispatch(
        &shaders::ELEMENTWISE_GRAD,
        "gelu_backward",
        &params,
        &[(1, x.buf), (2, dy.buf), (3, dx.buf)],
        grid(n.div_ceil(256) as u32),
    );
    Ok(())
}
