//! Greedy token choice on the GPU: only the chosen id comes back to the host, and it also
//! says whether the row held a NaN or an infinity ([`NON_FINITE`]).

use anyhow::{bail, Result};

use super::views::u32_of;
use crate::gpu::kernel::{kernel_params, Binding, Entry, Kernel, KernelParams, Variant};
use crate::gpu::shaders::wgsl;
use crate::gpu::{GpuBuffer, Recorder};

kernel_params! {
    struct Params {
        width: u32,
        x_offset: u32,
        slot: u32,
        _pad0: u32,
    }
}

/// What [`argmax`] writes for a row holding any NaN or infinity (`NON_FINITE` in
/// argmax.wgsl): larger than any vocabulary index.
pub const NON_FINITE: u32 = u32::MAX;

/// One workgroup of 256 invocations reduces the whole row.
pub const ARGMAX: Kernel = Kernel {
    name: "argmax",
    sources: &[wgsl!("argmax.wgsl")],
    params: Params::LAYOUT,
    bindings: &[Binding::read("x", 1), Binding::read_write("out", 2)],
    entries: &[Entry::planar("argmax", [256, 1, 1], [1, 1], &["x", "out"])],
    variants: Variant::ONLY,
};

/// out[slot] = argmax(x[offset .. offset + width]) (first index on ties, as torch.argmax),
/// or [`NON_FINITE`] when a value of the row is NaN or infinite.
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
        ..Default::default()
    };
    rec.dispatch(&ARGMAX, "argmax", &params, &[("x", x), ("out", out)], 1)
}
