//! Scaled dot-product attention over strided Q/K/V layouts (see shaders/attention.wgsl).
//!
//! Two kernels over the same layouts: the per-query kernel (`attention.wgsl`, one workgroup
//! per query, head and batch, best for decode) and the query-tiled kernel
//! (`attention_tiled.wgsl`, one workgroup per 64 queries sharing staged K/V blocks, for
//! prefill, CLIP and temporal attention). [`attention`] chooses by shape.

use anyhow::{bail, Result};

use super::views::u32_of;
use crate::gpu::{grid, shaders, GpuBuffer, Recorder};

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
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
    _pad: u32,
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

/// Invocations (and queries per workgroup at one query each) of the query-tiled kernel
/// (TILE in attention_tiled.wgsl).
const TILE: usize = 64;

fn last_index(s: &Strided, batches: usize, seq: usize, heads: usize, head_dim: usize) -> usize {
    s.offset + (batches - 1) * s.batch_stride + (seq - 1) * s.seq_stride + heads * head_dim
}

/// Which attention kernel runs a dispatch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AttentionKernel {
    /// One 64-invocation workgroup per (query, head, batch), keys split over invocations.
    PerQuery,
    /// One 64-invocation workgroup per (128 queries, head, batch), two queries per
    /// invocation, or per (64 queries, head, batch) when n_q <= 64.
    QueryTiled,
}

/// Below this many queries per sequence the per-query kernel is used (measured on lavapipe
/// with `cargo bench --bench engine -- attention`: see benches/README.md).
pub const TILED_MIN_QUERIES: usize = 8;

impl AttentionKernel {
    /// The kernel for a shape; `RAGDRIVE_ATTENTION=per-query|tiled` overrides it (for
    /// before/after comparisons of whole runs).
    pub fn for_shape(n_q: usize) -> Self {
        static FORCED: std::sync::OnceLock<Option<AttentionKernel>> = std::sync::OnceLock::new();
        let forced = FORCED.get_or_init(|| match std::env::var("RAGDRIVE_ATTENTION").ok().as_deref() {
            Some("per-query") => Some(AttentionKernel::PerQuery),
            Some("tiled") => Some(AttentionKernel::QueryTiled),
            _ => None,
        });
        forced.unwrap_or(if n_q >= TILED_MIN_QUERIES { Self::QueryTiled } else { Self::PerQuery })
    }
}

/// Attention with the kernel chosen by shape ([`AttentionKernel::for_shape`]).
pub fn attention(rec: &mut Recorder, a: &Attention) -> Result<()> {
    attention_with(rec, a, AttentionKernel::for_shape(a.n_q))
}

/// Attention with an explicit kernel (tests and benchmarks run both).
pub fn attention_with(rec: &mut Recorder, a: &Attention, kernel: AttentionKernel) -> Result<()> {
    if a.head_dim == 0 || a.head_dim > 256 {
        bail!("attention: head_dim {} unsupported (1..=256)", a.head_dim);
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
        _pad: 0,
    };
    if a.k.seq_stride != a.v.seq_stride || a.k.batch_stride != a.v.batch_stride {
        bail!("attention: K and V must share a layout");
    }
    let buffers = [(1, a.q.buf), (2, a.k.buf), (3, a.v.buf), (4, a.out.buf)];
    match kernel {
        AttentionKernel::PerQuery => {
            let items = a.n_q * a.heads * a.batches;
            rec.dispatch(&shaders::ATTENTION, "attention", &params, &buffers, grid(u32_of(items, "items")?));
        }
        AttentionKernel::QueryTiled => {
            let source = shaders::attention_tiled(a.head_dim).expect("head_dim checked above");
            // Two queries per invocation (128-query tiles) once there are more than 64
            // queries; one per invocation otherwise, so short sequences waste fewer lanes.
            let (entry, tile) =
                if a.n_q > TILE { ("attention_tiled_2rows", 2 * TILE) } else { ("attention_tiled", TILE) };
            let items = a.n_q.div_ceil(tile) * a.heads * a.batches;
            rec.dispatch(source, entry, &params, &buffers, grid(u32_of(items, "items")?));
        }
    }
    Ok(())
}
