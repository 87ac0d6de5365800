//! Embedding gather from a (possibly row-split) table in any weight format.

use anyhow::{bail, Result};

use super::matrix::Matrix;
use super::views::u32_of;
use crate::gpu::kernel::{kernel_params, Binding, Entry, Kernel, KernelParams};
use crate::gpu::shaders::{wgsl, WEIGHT_VARIANTS};
use crate::gpu::{GpuBuffer, Recorder};

kernel_params! {
    struct Params {
        tokens: u32,
        width: u32,
        w_stride: u32,
        row0: u32,
        rows: u32,
        ids_offset: u32,
        _pad0: u32,
        _pad1: u32,
    }
}

/// The gather over tokens * width output values, 64 per workgroup, one variant per weight
/// format and storage (the table is `w`).
pub const EMBEDDING: Kernel = Kernel {
    name: "embedding",
    sources: &[wgsl!("embedding.wgsl")],
    params: Params::LAYOUT,
    bindings: &[Binding::read("w", 1), Binding::read("ids", 2), Binding::read_write("out", 3)],
    entries: &[Entry::linear("embedding", [64, 1, 1], [64, 1], &["w", "ids", "out"])],
    variants: WEIGHT_VARIANTS,
};

/// out [tokens, cols] = table[ids[ids_offset..ids_offset + tokens]]. Ids must already be
/// validated against table.rows by the caller (they come from the tokenizer, a checked
/// file, or the argmax kernel); ids outside the table leave their output row untouched.
pub fn embedding(
    rec: &mut Recorder,
    ids: &GpuBuffer,
    ids_offset: usize,
    tokens: usize,
    table: &Matrix,
    out: &GpuBuffer,
) -> Result<()> {
    if ids.len < ids_offset + tokens || out.len < tokens * table.cols {
        bail!("embedding: buffers too small for {tokens} tokens");
    }
    for chunk in &table.chunks {
        let params = Params {
            tokens: u32_of(tokens, "tokens")?,
            width: u32_of(table.cols, "width")?,
            w_stride: u32_of(table.stride, "stride")?,
            row0: u32_of(chunk.row0, "row0")?,
            rows: u32_of(chunk.rows, "rows")?,
            ids_offset: u32_of(ids_offset, "ids offset")?,
            ..Default::default()
        };
        rec.dispatch_operands(
            EMBEDDING.variant(table.format.loader_name(table.storage())),
            "embedding",
            &params,
            &[("w", chunk.operand()), ("ids", ids.into()), ("out", out.into())],
            tokens * table.cols,
        )?;
    }
    Ok(())
}
