//! Element-wise kernels: activations, SwiGLU, residual adds, scaling, broadcast adds.

use anyhow::{bail, Result};

use super::views::{u32_of, Rows};
use crate::gpu::kernel::{kernel_params, Binding, Entry, Kernel, KernelParams, Variant};
use crate::gpu::shaders::wgsl;
use crate::gpu::{GpuBuffer, Recorder};

kernel_params! {
    /// out[i] = f(a[a_offset + i], b[b_offset + i]) at out[out_offset + i], for i < n.
    pub(crate) struct Params {
        pub(crate) n: u32,
        pub(crate) a_offset: u32,
        pub(crate) b_offset: u32,
        pub(crate) out_offset: u32,
        pub(crate) scalar: f32,
        /// Row width for the broadcast kernels and `silu_mul`.
        pub(crate) width: u32,
        /// Row strides of `a` / `b` and of `out` for `silu_mul`.
        pub(crate) in_stride: u32,
        pub(crate) out_stride: u32,
    }
}

const fn values(name: &'static str, bindings: &'static [&'static str]) -> Entry {
    Entry::linear(name, [256, 1, 1], [256, 1], bindings)
}

/// Element-wise kernels over n values, 256 per workgroup, and their gradients
/// (shaders/elementwise_grad.wgsl, used by training).
pub const ELEMENTWISE: Kernel = Kernel {
    name: "elementwise",
    sources: &[wgsl!("elementwise.wgsl"), wgsl!("elementwise_grad.wgsl")],
    params: Params::LAYOUT,
    bindings: &[Binding::read("a", 1), Binding::read("b", 2), Binding::read_write("out", 3)],
    entries: &[
        values("gelu", &["a", "out"]),
        values("quick_gelu", &["a", "out"]),
        values("silu_mul", &["a", "b", "out"]),
        values("add", &["a", "b", "out"]),
        values("scale", &["a", "out"]),
        values("add_inplace", &["a", "out"]),
        values("add_rows_inplace", &["a", "out"]),
        values("gelu_backward", &["a", "b", "out"]),
    ],
    variants: Variant::ONLY,
};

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

/// One element-wise dispatch: `entry` over `n` values.
struct Op<'b> {
    entry: &'static str,
    n: usize,
    a: Span<'b>,
    b: Option<Span<'b>>,
    out: Span<'b>,
    scalar: f32,
    /// Row width of the broadcast kernels (0 for the others).
    width: usize,
}

impl<'b> Op<'b> {
    fn new(entry: &'static str, n: usize, a: Span<'b>, b: Option<Span<'b>>, out: Span<'b>) -> Self {
        Self { entry, n, a, b, out, scalar: 0.0, width: 0 }
    }
}

fn run(rec: &mut Recorder, op: Op) -> Result<()> {
    let Op { entry, n, a, b, out, scalar, width } = op;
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
        ..Default::default()
    };
    let mut bindings = vec![("a", a.buf)];
    if let Some(b) = b {
        bindings.push(("b", b.buf));
    }
    bindings.push(("out", out.buf));
    rec.dispatch(&ELEMENTWISE, entry, &params, &bindings, n)
}

/// out = act(a)
pub fn unary(rec: &mut Recorder, act: Activation, n: usize, a: Span, out: Span) -> Result<()> {
    run(rec, Op::new(act.entry(), n, a, None, out))
}

/// SwiGLU over rows of a stacked gate / up projection: row r of `out` (`width` values) is
/// silu(gate) * up, where row r of `gate_up` holds the `width` gate values, then the
/// `width` up values.
pub fn silu_mul_rows(rec: &mut Recorder, gate_up: Rows, width: usize, out: Rows) -> Result<()> {
    if width == 0 {
        bail!("silu_mul: rows of zero width");
    }
    gate_up.check(2 * width, "silu_mul input")?;
    out.check(width, "silu_mul output")?;
    if gate_up.rows != out.rows {
        bail!("silu_mul: {} input rows but {} output rows", gate_up.rows, out.rows);
    }
    let n = out.rows * width;
    let params = Params {
        n: u32_of(n, "n")?,
        a_offset: u32_of(gate_up.offset, "offset")?,
        b_offset: u32_of(gate_up.offset + width, "offset")?,
        out_offset: u32_of(out.offset, "offset")?,
        width: u32_of(width, "width")?,
        in_stride: u32_of(gate_up.stride, "stride")?,
        out_stride: u32_of(out.stride, "stride")?,
        ..Default::default()
    };
    rec.dispatch(&ELEMENTWISE, "silu_mul", &params, &[("a", gate_up.buf), ("b", gate_up.buf), ("out", out.buf)], n)
}

/// out = a + b
pub fn add(rec: &mut Recorder, n: usize, a: Span, b: Span, out: Span) -> Result<()> {
    run(rec, Op::new("add", n, a, Some(b), out))
}

/// out = a * s
pub fn scale(rec: &mut Recorder, n: usize, a: Span, s: f32, out: Span) -> Result<()> {
    run(rec, Op { scalar: s, ..Op::new("scale", n, a, None, out) })
}

/// out += a (residual connection)
pub fn add_inplace(rec: &mut Recorder, n: usize, a: Span, out: Span) -> Result<()> {
    run(rec, Op::new("add_inplace", n, a, None, out))
}

/// out[i] += a[i % width] for n values: broadcasts a block of `width` values over repeats.
pub fn add_broadcast_inplace(rec: &mut Recorder, n: usize, width: usize, a: Span, out: Span) -> Result<()> {
    if width == 0 || !n.is_multiple_of(width) {
        bail!("broadcast add: {n} values are not whole rows of {width}");
    }
    run(rec, Op { width, ..Op::new("add_rows_inplace", n, a, None, out) })
}
