//! Gradient of the erf GELU (`shaders/elementwise_grad.wgsl`, an entry point of the
//! element-wise kernel).

use anyhow::{bail, Result};

use crate::gpu::Recorder;
use crate::kernels::elementwise::{Params, ELEMENTWISE};
use crate::kernels::views::u32_of;
use crate::kernels::Span;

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
        ..Default::default()
    };
    rec.dispatch(&ELEMENTWISE, "gelu_backward", &params, &[("a", x.buf), ("b", dy.buf), ("out", dx.buf)], n)
}
