//! The adapter's weight-read ceiling: a kernel that only reads a weight matrix's words
//! through its storage's word source and sums them (`shaders/read_peak.wgsl`), the ceiling
//! `ragdrive bench` puts decode's weight bandwidth beside, next to the buffer-copy
//! bandwidth (on lavapipe a copy is a memcpy, which no shader's reads come near).

use anyhow::{bail, Result};

use super::matrix::Matrix;
use super::views::u32_of;
use crate::gpu::kernel::{kernel_params, Binding, Entry, Kernel, KernelParams};
use crate::gpu::shaders::{wgsl, word_source_name, WORD_SOURCE_VARIANTS};
use crate::gpu::{GpuBuffer, Recorder};

kernel_params! {
    struct Params {
        texels: u32,
        invocations: u32,
        _pad0: u32,
        _pad1: u32,
    }
}

/// One variant per word source (a buffer's words or a texture's).
pub const READ_PEAK: Kernel = Kernel {
    name: "read_peak",
    sources: &[wgsl!("read_peak.wgsl")],
    params: Params::LAYOUT,
    bindings: &[Binding::read("w", 1), Binding::read_write("out", 2)],
    entries: &[Entry::linear("read_peak", [256, 1, 1], [256, 1], &["w", "out"])],
    variants: WORD_SOURCE_VARIANTS,
};

/// Invocations that read `texels` texels (of 4 words) about `per_invocation` each.
pub fn invocations(texels: usize, per_invocation: usize) -> usize {
    texels.div_ceil(per_invocation.max(1))
}

/// Records one pass over every word of chunk `chunk` of `m` (rows a multiple of 4 words, so
/// texel t is words 4t .. 4t + 3), about `per_invocation` texels an invocation:
/// `out[i]` is the wrapping u32 sum of the words of texels i, i + n, i + 2n, ..., with n
/// the [`invocations`].
pub fn read_peak(rec: &mut Recorder, m: &Matrix, chunk: usize, per_invocation: usize, out: &GpuBuffer) -> Result<()> {
    if !m.stride.is_multiple_of(4) {
        bail!("read_peak: rows of {} words are not whole texels of 4", m.stride);
    }
    let Some(c) = m.chunks.get(chunk) else {
        bail!("read_peak: the matrix has {} chunks, not {}", m.chunks.len(), chunk + 1);
    };
    let texels = c.rows * m.stride / 4;
    let n = invocations(texels, per_invocation);
    if out.len < n {
        bail!("read_peak: out holds {} values, {n} needed", out.len);
    }
    let params =
        Params { texels: u32_of(texels, "texels")?, invocations: u32_of(n, "invocations")?, ..Default::default() };
    let module = READ_PEAK.variant(word_source_name(c.storage()));
    rec.dispatch_operands(module, "read_peak", &params, &[("w", c.operand()), ("out", out.into())], n)
}
