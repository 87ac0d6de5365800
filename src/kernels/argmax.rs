//! Greedy token choice on the GPU: only the chosen id comes back to the host.

use anyhow::{bail, Result};

use super::views::u32_of;
use crate::gpu::{shaders, GpuBuffer, Recorder};

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    width: u32,
    x_offset: u32,
    slot: u32,
    _pad: u32,
}

/// out[slot] = argmax(x[offset .. offset + width]) (first index on ties, as torch.argmax).
pub fn argmax(
    rec: &mut Recorder,
    x: &GpuBuffer,
    offset: usize,
    width: usize,
    out: &GpuBuffer,
    slot: usize,
) -> Result<()> {
    if offset + width > x.len || slot >= out.len || width == 0 {
        bail!("argmax: view out of range");
    }
    let params = Params {
        width: u32_of(width, "width")?,
        x_offset: u32_of(offset, "offset")?,
        slot: u32_of(slot, "slot")?,
        _pad: 0,
    };
    rec.dispatch(&shaders::ARGMAX, "argmax", &params, &[(1, x), (2, out)], [1, 1, 1]);
    Ok(())
}
