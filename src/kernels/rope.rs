//! Rotary position embedding (HF rotate-half convention) with a host-computed cos/sin table,
//! fused with the KV-cache write of the stacked q / k / v projection.

use anyhow::{bail, Result};

use super::views::{u32_of, Rows};
use crate::gpu::kernel::{kernel_params, Binding, Entry, Kernel, KernelParams, Variant};
use crate::gpu::shaders::wgsl;
use crate::gpu::{GpuBuffer, GpuContext, Recorder};

kernel_params! {
    struct Params {
        rows: u32,
        heads: u32,
        kv_heads: u32,
        head_dim: u32,
        stride: u32,
        x_offset: u32,
        pos0: u32,
        _pad0: u32,
    }
}

/// One invocation per rotated (or copied) pair, 64 per workgroup.
pub const ROPE: Kernel = Kernel {
    name: "rope",
    sources: &[wgsl!("rope.wgsl")],
    params: Params::LAYOUT,
    bindings: &[
        Binding::read("cos_table", 1),
        Binding::read("sin_table", 2),
        Binding::read_write("qkv", 3),
        Binding::read_write("k_cache", 4),
        Binding::read_write("v_cache", 5),
    ],
    entries: &[Entry::linear(
        "rope_qkv",
        [64, 1, 1],
        [64, 1],
        &["cos_table", "sin_table", "qkv", "k_cache", "v_cache"],
    )],
    variants: Variant::ONLY,
};

/// cos/sin of position * inv_freq for positions 0..max_positions, [max_positions, head_dim/2].
pub struct RopeTable {
    pub head_dim: usize,
    pub max_positions: usize,
    cos: GpuBuffer,
    sin: GpuBuffer,
}

/// The table values exactly as HF LlamaRotaryEmbedding computes them: inv_freq =
/// 1 / theta^(2i/d) in f32, angle = f32(position) * inv_freq in f32, then cos/sin.
pub fn rope_angles(head_dim: usize, theta: f64, max_positions: usize) -> (Vec<f32>, Vec<f32>) {
    let half = head_dim / 2;
    let inv_freq: Vec<f32> = (0..half)
        .map(|i| {
            let exponent = (2 * i) as f32 / head_dim as f32;
            1.0 / (theta as f32).powf(exponent)
        })
        .collect();
    let mut cos = Vec::with_capacity(max_positions * half);
    let mut sin = Vec::with_capacity(max_positions * half);
    for pos in 0..max_positions {
        for f in &inv_freq {
            let angle = pos as f32 * f;
            cos.push((angle as f64).cos() as f32);
            sin.push((angle as f64).sin() as f32);
        }
    }
    (cos, sin)
}

impl RopeTable {
    pub fn new(ctx: &GpuContext, head_dim: usize, theta: f64, max_positions: usize) -> Result<Self> {
        if !head_dim.is_multiple_of(2) || head_dim == 0 {
            bail!("RoPE needs an even head_dim, got {head_dim}");
        }
        let (cos, sin) = rope_angles(head_dim, theta, max_positions);
        Ok(Self { head_dim, max_positions, cos: ctx.upload(&cos)?, sin: ctx.upload(&sin)? })
    }
}

/// The heads of a row of a stacked q / k / v projection: `heads` query heads, then
/// `kv_heads` key heads and as many value heads.
#[derive(Clone, Copy, Debug)]
pub struct QkvLayout {
    pub heads: usize,
    pub kv_heads: usize,
}

/// For rows of a stacked projection `qkv` (row t at position pos0 + t): rotates the queries
/// in place, and writes the rotated keys and the values into rows pos0.. of the caches
/// (rows of `kv_heads * head_dim` values).
pub fn rope_qkv(
    rec: &mut Recorder,
    table: &RopeTable,
    qkv: Rows,
    layout: QkvLayout,
    k_cache: &GpuBuffer,
    v_cache: &GpuBuffer,
    pos0: usize,
) -> Result<()> {
    let QkvLayout { heads, kv_heads } = layout;
    let head_dim = table.head_dim;
    qkv.check((heads + 2 * kv_heads) * head_dim, "rope")?;
    let end = pos0 + qkv.rows;
    if end > table.max_positions {
        bail!("rope: positions up to {end} exceed the table of {}", table.max_positions);
    }
    for (cache, what) in [(k_cache, "key"), (v_cache, "value")] {
        if end * kv_heads * head_dim > cache.len {
            bail!("rope: {what} cache of {} values cannot hold positions up to {end}", cache.len);
        }
    }
    let params = Params {
        rows: u32_of(qkv.rows, "rows")?,
        heads: u32_of(heads, "heads")?,
        kv_heads: u32_of(kv_heads, "kv_heads")?,
        head_dim: u32_of(head_dim, "head_dim")?,
        stride: u32_of(qkv.stride, "stride")?,
        x_offset: u32_of(qkv.offset, "offset")?,
        pos0: u32_of(pos0, "pos0")?,
        ..Default::default()
    };
    let pairs = qkv.rows * (heads + 2 * kv_heads) * head_dim / 2;
    let bindings = [
        ("cos_table", &table.cos),
        ("sin_table", &table.sin),
        ("qkv", qkv.buf),
        ("k_cache", k_cache),
        ("v_cache", v_cache),
    ];
    rec.dispatch(&ROPE, "rope_qkv", &params, &bindings, pairs)
}
