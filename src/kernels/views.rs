//! Views into GPU buffers used by the kernel wrappers, with their bounds checks.

use anyhow::{bail, Result};

use crate::gpu::GpuBuffer;

/// `rows` rows of `width` values starting at element `offset`, `stride` elements apart.
#[derive(Clone, Copy)]
pub struct Rows<'b> {
    pub buf: &'b GpuBuffer,
    pub offset: usize,
    pub rows: usize,
    pub stride: usize,
}

impl<'b> Rows<'b> {
    /// Dense rows starting at the beginning of `buf`.
    pub fn dense(buf: &'b GpuBuffer, rows: usize, width: usize) -> Self {
        Self { buf, offset: 0, rows, stride: width }
    }

    /// Checks that `width` values of every row lie inside the buffer and fit u32 indexing.
    pub fn check(&self, width: usize, what: &str) -> Result<()> {
        if self.rows == 0 {
            bail!("{what}: zero rows");
        }
        if width > self.stride {
            bail!("{what}: row width {width} exceeds stride {}", self.stride);
        }
        let end = self.offset + (self.rows - 1) * self.stride + width;
        if end > self.buf.len {
            bail!("{what}: view ends at element {end}, past a buffer of {}", self.buf.len);
        }
        if end > u32::MAX as usize {
            bail!("{what}: more than 2^32 elements");
        }
        Ok(())
    }
}

pub fn u32_of(v: usize, what: &str) -> Result<u32> {
    u32::try_from(v).map_err(|_| anyhow::anyhow!("{what} = {v} does not fit in 32 bits"))
}
