//! Embedding gather from a (possibly row-split) f32 or f16 table.

use anyhow::{bail, Result};

use super::matrix::Matrix;
use super::views::u32_of;
use crate::gpu::{grid, shaders, GpuBuffer, Recorder};

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    tokens: u32,
    width: u32,
    w_stride: u32,
    row0: u32,
    rows: u32,
    ids_offset: u32,
    _pad: [u32; 2],
}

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
            _pad: [0; 2],
        };
        let n = tokens * table.cols;
        rec.dispatch(
            shaders::embedding(table.format),
            "embedding",
            &params,
            &[(1, &chunk.buf), (2, ids), (3, out)],
            grid(n.div_ceil(64) as u32),
        );
    }
    Ok(())
}
