//! Element-wise kernels: activations, SwiGLU, residual adds, scaling, broadcast adds.

use anyhow::{bail, Result};

use super::views::u32_of;
use crate::gpu::{grid, shaders, GpuBuffer, Recorder};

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

/// A run of values starting at element `offset` of a buffer.
#[derive(Clone, Copy)]
pub struct Span<'b> {
    pub buf: &'b GpuBuffer,
    pub offset: usize,
}

impl<'b> Span<'b> {
    pub fn of(buf: &'b GpuBuffer) -> Self {
        Self { buf, offset: 0 }
    }

    pub fn at(buf: &'b GpuBuffer, offset: usize) -> Self {
        Self { buf, offset }
    }

    fn check(&self, n: usize, what: &str) -> Result<()> {
        if self.offset + n > self.buf.len {
            bail!("{what}: {n} values at {} overflow a buffer of {}", self.offset, self.buf.len);
        }
        Ok(())
    }
}

/// Activation functions applied by [`unary`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Activation {
    /// erf form, PyTorch `nn.GELU()` / HF `gelu`.
    Gelu,
    /// HF CLIP `quick_gelu`: x * sigmoid(1.702 x).
    QuickGelu,
}

impl Activation {
    /// Parses an HF `hidden_act` value.
    pub fn from_config(name: &str) -> Result<Self> {
        match name {
            "gelu" => Ok(Self::Gelu),
            "quick_gelu" => Ok(Self::QuickGelu),
            other => bail!("unsupported activation `{other}` (supported: gelu, quick_gelu)"),
        }
    }

    fn entry(self) -> &'static str {
        match self {
            Self::Gelu => "gelu",
            Self::QuickGelu => "quick_gelu",
        }
    }
}

fn run(
    rec: &mut Recorder,
    entry: &'static str,
    n: usize,
    a: Span,
    b: Option<Span>,
    out: Span,
    scalar: f32,
    width: usize,
) -> Result<()> {
    if n == 0 {
        return Ok(());
    }
    // Broadcast kernels read one block of `width` values from `a`, the others n values.
    a.check(if width > 0 { width } else { n }, entry)?;
    if let Some(b) = b {
        b.check(n, entry)?;
    }
    out.check(n, entry)?;
    let params = Params {
        n: u32_of(n, "n")?,
        a_offset: u32_of(a.offset, "offset")?,
        b_offset: u32_of(b.map_or(0, |b| b.offset), "offset")?,
        out_offset: u32_of(out.offset, "offset")?,
        scalar,
        width: u32_of(width, "width")?,
        _pad: [0; 2],
    };
    let mut bindings = vec![(1, a.buf)];
    if let Some(b) = b {
        bindings.push((2, b.buf));
    }
    bindings.push((3, out.buf));
    rec.dispatch(&shaders::ELEMENTWISE, entry, &params, &bindings, grid(n.div_ceil(256) as u32));
    Ok(())
}

/// out = act(a)
pub fn unary(rec: &mut Recorder, act: Activation, n: usize, a: Span, out: Span) -> Result<()> {
    run(rec, act.entry(), n, a, None, out, 0.0, 0)
}

/// out = silu(gate) * up
pub fn silu_mul(rec: &mut Recorder, n: usize, gate: Span, up: Span, out: Span) -> Result<()> {
    run(rec, "silu_mul", n, gate, Some(up), out, 0.0, 0)
}

/// out = a + b
pub fn add(rec: &mut Recorder, n: usize, a: Span, b: Span, out: Span) -> Result<()> {
    run(rec, "add", n, a, Some(b), out, 0.0, 0)
}

/// out = a * s
pub fn scale(rec: &mut Recorder, n: usize, a: Span, s: f32, out: Span) -> Result<()> {
    run(rec, "scale", n, a, None, out, s, 0)
}

/// out += a (residual connection)
pub fn add_inplace(rec: &mut Recorder, n: usize, a: Span, out: Span) -> Result<()> {
    run(rec, "add_inplace", n, a, None, out, 0.0, 0)
}

/// out[i] += a[i % width] for n values: broadcasts a block of `width` values over repeats.
pub fn add_broadcast_inplace(rec: &mut Recorder, n: usize, width: usize, a: Span, out: Span) -> Result<()> {
    if width == 0 || !n.is_multiple_of(width) {
        bail!("broadcast add: {n} values are not whole rows of {width}");
    }
    run(rec, "add_rows_inplace", n, a, None, out, 0.0, width)
}
