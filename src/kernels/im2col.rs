//! Patch extraction for the CLIP patch embedding (Conv2d with stride = kernel, no bias):
//! im2col followed by a matmul with the conv weight viewed as [D, C * P * P].

use anyhow::{bail, Result};

use super::views::u32_of;
use crate::gpu::kernel::{kernel_params, Binding, Entry, Kernel, KernelParams, Variant};
use crate::gpu::shaders::wgsl;
use crate::gpu::{GpuBuffer, Recorder};

kernel_params! {
    struct Params {
        frames: u32,
        channels: u32,
        height: u32,
        width: u32,
        patch_size: u32,
        grid_h: u32,
        grid_w: u32,
        _pad0: u32,
    }
}

/// One invocation per patch value, 64 per workgroup.
pub const IM2COL: Kernel = Kernel {
    name: "im2col",
    sources: &[wgsl!("im2col.wgsl")],
    params: Params::LAYOUT,
    bindings: &[Binding::read("pixels", 1), Binding::read_write("patches", 2)],
    entries: &[Entry::linear("im2col", [64, 1, 1], [64, 1], &["pixels", "patches"])],
    variants: Variant::ONLY,
};

/// Shape of a patch extraction.
#[derive(Clone, Copy, Debug)]
pub struct PatchGeometry {
    pub frames: usize,
    pub channels: usize,
    pub height: usize,
    pub width: usize,
    pub patch: usize,
}

impl PatchGeometry {
    pub fn grid(&self) -> (usize, usize) {
        (self.height / self.patch, self.width / self.patch)
    }

    pub fn patches_per_frame(&self) -> usize {
        let (h, w) = self.grid();
        h * w
    }

    pub fn row_len(&self) -> usize {
        self.channels * self.patch * self.patch
    }
}

/// pixels [frames, C, H, W] -> patches [frames * gh * gw, C * P * P].
pub fn im2col(rec: &mut Recorder, g: PatchGeometry, pixels: &GpuBuffer, patches: &GpuBuffer) -> Result<()> {
    if g.patch == 0 || !g.height.is_multiple_of(g.patch) || !g.width.is_multiple_of(g.patch) {
        bail!("image {}x{} is not a whole number of {}-pixel patches", g.height, g.width, g.patch);
    }
    if pixels.len < g.frames * g.channels * g.height * g.width {
        bail!("im2col: pixel buffer too small");
    }
    let n = g.frames * g.patches_per_frame() * g.row_len();
    if patches.len < n {
        bail!("im2col: patch buffer too small");
    }
    let (gh, gw) = g.grid();
    let params = Params {
        frames: u32_of(g.frames, "frames")?,
        channels: u32_of(g.channels, "channels")?,
        height: u32_of(g.height, "height")?,
        width: u32_of(g.width, "width")?,
        patch_size: u32_of(g.patch, "patch")?,
        grid_h: u32_of(gh, "grid")?,
        grid_w: u32_of(gw, "grid")?,
        ..Default::default()
    };
    rec.dispatch(&IM2COL, "im2col", &params, &[("pixels", pixels), ("patches", patches)], n)
}
