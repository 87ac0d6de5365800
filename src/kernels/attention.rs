//! Scaled dot-product attention over strided Q/K/V layouts (see shaders/attention.wgsl).
//!
//! Two kernels over the same layouts: the per-query kernel (`attention.wgsl`, one workgroup
//! per query, head and batch, best for decode) and the query-tiled kernel
//! (`attention_tiled.wgsl`, one workgroup per 64 queries sharing staged K/V blocks, for
//! prefill, CLIP and temporal attention). [`attention`] chooses by shape, through the
//! context's kernel policy.

use anyhow::{bail, Result};

use super::views::u32_of;
use crate::gpu::kernel::{kernel_params, Binding, Entry, Kernel, KernelModule, KernelParams, Variant};
use crate::gpu::shaders::{wgsl, Define};
use crate::gpu::{GpuBuffer, Recorder};

pub use crate::gpu::policy::{AttentionKernel, TILED_MIN_QUERIES};

kernel_params! {
    /// The parameter block of both kernels (shaders/attention_params.wgsl).
    struct Params {
        n_q: u32,
        n_kv: u32,
        heads: u32,
        kv_heads: u32,
        head_dim: u32,
        batches: u32,
        causal: u32,
        pos0: u32,
        q_offset: u32,
        k_offset: u32,
        v_offset: u32,
        o_offset: u32,
        q_seq_stride: u32,
        q_batch_stride: u32,
        kv_seq_stride: u32,
        kv_batch_stride: u32,
        o_seq_stride: u32,
        o_batch_stride: u32,
        scale: f32,
        _pad0: u32,
    }
}

/// The bindings of both kernels (shaders/attention_params.wgsl); every entry uses all four.
const BINDINGS: &[Binding] =
    &[Binding::read("q", 1), Binding::read("k", 2), Binding::read("v", 3), Binding::read_write("o", 4)];
const OPERANDS: &[&str] = &["q", "k", "v", "o"];

/// Largest head dimension of either kernel.
const MAX_HEAD_DIM: usize = 256;

/// Invocations (and queries per workgroup at one query each) of the query-tiled kernel
/// (TILE in attention_tiled.wgsl).
const TILE: usize = 64;

/// The per-query kernel: one workgroup per (query, head, batch), over the extent
/// [n_q, heads * batches].
pub const ATTENTION: Kernel = Kernel {
    name: "attention",
    sources: &[wgsl!("reduce.wgsl"), wgsl!("attention_params.wgsl"), wgsl!("attention.wgsl")],
    params: Params::LAYOUT,
    bindings: BINDINGS,
    entries: &[Entry::linear("attention", [64, 1, 1], [1, 1], OPERANDS)],
    variants: Variant::ONLY,
};

/// A head-dim bucket of the query-tiled kernel: head_dim is padded with zeros up to MAX_D.
macro_rules! head_dim_bucket {
    ($max_d:literal) => {
        Variant::defines(concat!("d", $max_d), &[Define::u32("MAX_D", $max_d)])
    };
}

/// The query-tiled kernel, one variant per head-dim bucket in ascending order (the first
/// that holds head_dim runs), over the extent [n_q, heads * batches]: 64 queries per
/// workgroup, or 128 with two queries per invocation. Adding a bucket is one line.
pub const ATTENTION_TILED: Kernel = Kernel {
    name: "attention_tiled",
    sources: &[wgsl!("attention_params.wgsl"), wgsl!("attention_tiled.wgsl")],
    params: Params::LAYOUT,
    bindings: BINDINGS,
    entries: &[
        Entry::linear("attention_tiled", [64, 1, 1], [TILE as u32, 1], OPERANDS),
        Entry::linear("attention_tiled_2rows", [64, 1, 1], [2 * TILE as u32, 1], OPERANDS),
    ],
    variants: &[
        head_dim_bucket!(16),
        head_dim_bucket!(32),
        head_dim_bucket!(64),
        head_dim_bucket!(128),
        head_dim_bucket!(256),
    ],
};

/// The query-tiled module for a head dimension: the first (smallest) bucket that holds it.
fn tiled_module(head_dim: usize) -> Option<KernelModule> {
    ATTENTION_TILED.modules().find(|m| m.variant.define("MAX_D").is_some_and(|max_d| head_dim <= max_d as usize))
}

/// A strided operand: element (b, t, h, j) at offset + b * batch_stride + t * seq_stride + h * head_dim + j.
#[derive(Clone, Copy)]
pub struct Strided<'b> {
    pub buf: &'b GpuBuffer,
    pub offset: usize,
    pub seq_stride: usize,
    pub batch_stride: usize,
}

pub struct Attention<'b> {
    pub q: Strided<'b>,
    pub k: Strided<'b>,
    pub v: Strided<'b>,
    pub out: Strided<'b>,
    /// Query positions per batch.
    pub n_q: usize,
    /// Key/value positions available per batch.
    pub n_kv: usize,
    pub heads: usize,
    pub kv_heads: usize,
    pub head_dim: usize,
    pub batches: usize,
    /// Causal mask with the first query at absolute position `pos0`.
    pub causal: Option<usize>,
    pub scale: f32,
}

fn last_index(s: &Strided, batches: usize, seq: usize, heads: usize, head_dim: usize) -> usize {
    s.offset + (batches - 1) * s.batch_stride + (seq - 1) * s.seq_stride + heads * head_dim
}

/// Attention with the kernel the context's policy chooses for the shape
/// ([`crate::gpu::KernelPolicy::attention_kernel`]).
pub fn attention(rec: &mut Recorder, a: &Attention) -> Result<()> {
    attention_with(rec, a, rec.ctx().policy.attention_kernel(a.n_q))
}

/// Attention with an explicit kernel (tests and benchmarks run both).
pub fn attention_with(rec: &mut Recorder, a: &Attention, kernel: AttentionKernel) -> Result<()> {
    if a.head_dim == 0 || a.head_dim > MAX_HEAD_DIM {
        bail!("attention: head_dim {} unsupported (1..={MAX_HEAD_DIM})", a.head_dim);
    }
    if a.kv_heads == 0 || !a.heads.is_multiple_of(a.kv_heads) {
        bail!("attention: {} heads are not a multiple of {} kv heads", a.heads, a.kv_heads);
    }
    if a.n_q == 0 || a.n_kv == 0 || a.batches == 0 {
        bail!("attention: empty input");
    }
    if let Some(pos0) = a.causal {
        if pos0 + a.n_q > a.n_kv {
            bail!("attention: queries up to position {} but only {} keys", pos0 + a.n_q, a.n_kv);
        }
    }
    for (name, s, seq, heads) in [
        ("q", &a.q, a.n_q, a.heads),
        ("k", &a.k, a.n_kv, a.kv_heads),
        ("v", &a.v, a.n_kv, a.kv_heads),
        ("out", &a.out, a.n_q, a.heads),
    ] {
        if last_index(s, a.batches, seq, heads, a.head_dim) > s.buf.len {
            bail!("attention: {name} view exceeds its buffer of {} values", s.buf.len);
        }
    }
    let params = Params {
        n_q: u32_of(a.n_q, "n_q")?,
        n_kv: u32_of(a.n_kv, "n_kv")?,
        heads: u32_of(a.heads, "heads")?,
        kv_heads: u32_of(a.kv_heads, "kv_heads")?,
        head_dim: u32_of(a.head_dim, "head_dim")?,
        batches: u32_of(a.batches, "batches")?,
        causal: a.causal.is_some() as u32,
        pos0: u32_of(a.causal.unwrap_or(0), "pos0")?,
        q_offset: u32_of(a.q.offset, "offset")?,
        k_offset: u32_of(a.k.offset, "offset")?,
        v_offset: u32_of(a.v.offset, "offset")?,
        o_offset: u32_of(a.out.offset, "offset")?,
        q_seq_stride: u32_of(a.q.seq_stride, "stride")?,
        q_batch_stride: u32_of(a.q.batch_stride, "stride")?,
        kv_seq_stride: u32_of(a.k.seq_stride, "stride")?,
        kv_batch_stride: u32_of(a.k.batch_stride, "stride")?,
        o_seq_stride: u32_of(a.out.seq_stride, "stride")?,
        o_batch_stride: u32_of(a.out.batch_stride, "stride")?,
        scale: a.scale,
        ..Default::default()
    };
    if a.k.seq_stride != a.v.seq_stride || a.k.batch_stride != a.v.batch_stride {
        bail!("attention: K and V must share a layout");
    }
    let buffers = [("q", a.q.buf), ("k", a.k.buf), ("v", a.v.buf), ("o", a.out.buf)];
    let extent = [a.n_q, a.heads * a.batches];
    match kernel {
        AttentionKernel::PerQuery => rec.dispatch(&ATTENTION, "attention", &params, &buffers, extent),
        AttentionKernel::QueryTiled => {
            let module = tiled_module(a.head_dim).expect("every head_dim up to MAX_HEAD_DIM has a bucket");
            // Two queries per invocation (128-query tiles) once there are more than 64
            // queries; one per invocation otherwise, so short sequences waste fewer lanes.
            let entry = if a.n_q > TILE { "attention_tiled_2rows" } else { "attention_tiled" };
            rec.dispatch(module, entry, &params, &buffers, extent)
        }
    }
}
