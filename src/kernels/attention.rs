//! Scaled dot-product attention over strided Q/K/V layouts (see shaders/attention.wgsl).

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

fn last_index(s: &Strided, batches: usize, seq: usize, heads: usize, head_dim: usize) -> usize {
    s.offset + (batches - 1) * s.batch_stride + (seq - 1) * s.seq_stride + heads * head_dim
}

pub fn attention(rec: &mut Recorder, a: &Attention) -> Result<()> {
    if a.head_dim == 0 || a.head_dim > 256 {
        bail!("attention: head_dim {} unsupported (1..=256)", a.head_dim);
    }
    if a.kv_heads == 0 || a.heads % a.kv_heads != 0 {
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
    for (name, s, seq, heads) in [("q", &a.q, a.n_q, a.heads), ("k", &a.k, a.n_kv, a.kv_heads), ("v", &a.v, a.n_kv, a.kv_heads), ("out", &a.out, a.n_q, a.heads)] {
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
    let items = a.n_q * a.heads * a.batches;
    rec.dispatch(&shaders::ATTENTION, "attention", &params, &[(1, a.q.buf), (2, a.k.buf), (3, a.v.buf), (4, a.out.buf)], grid(u32_of(items, "items")?));
    Ok(())
}
