//! Rotary position embedding (HF rotate-half convention) with a host-computed cos/sin table.

use anyhow::{bail, Result};

use super::views::{u32_of, Rows};
use crate::gpu::kernel::{kernel_params, Binding, Entry, Kernel, KernelParams, Variant};
use crate::gpu::shaders::wgsl;
use crate::gpu::{GpuBuffer, GpuContext, Recorder};

kernel_params! {
    struct Params {
        rows: u32,
        heads: u32,
        head_dim: u32,
        stride: u32,
        x_offset: u32,
        pos0: u32,
        _pad0: u32,
        _pad1: u32,
    }
}

/// One invocation per rotated pair, 64 per workgroup.
pub const ROPE: Kernel = Kernel {
    name: "rope",
    sources: &[wgsl!("rope.wgsl")],
    params: Params::LAYOUT,
    bindings: &[Binding::read("cos_table", 1), Binding::read("sin_table", 2), Binding::read_write("x", 3)],
    entries: &[Entry::linear("rope", [64, 1, 1], [64, 1], &["cos_table", "sin_table", "x"])],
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

/// Rotates `x` in place: rows of `heads * head_dim` values, row t at position pos0 + t.
pub fn rope(rec: &mut Recorder, table: &RopeTable, x: Rows, heads: usize, pos0: usize) -> Result<()> {
    x.check(heads * table.head_dim, "rope")?;
    if pos0 + x.rows > table.max_positions {
        bail!("rope: positions up to {} exceed the table of {}", pos0 + x.rows, table.max_positions);
    }
    let params = Params {
        rows: u32_of(x.rows, "rows")?,
        heads: u32_of(heads, "heads")?,
        head_dim: u32_of(table.head_dim, "head_dim")?,
        stride: u32_of(x.stride, "stride")?,
        x_offset: u32_of(x.offset, "offset")?,
        pos0: u32_of(pos0, "pos0")?,
        ..Default::default()
    };
    let pairs = x.rows * heads * table.head_dim / 2;
    rec.dispatch(&ROPE, "rope", &params, &[("cos_table", &table.cos), ("sin_table", &table.sin), ("x", x.buf)], pairs)
}
