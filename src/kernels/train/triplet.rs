//! Triplet margin loss with p = 2 (PyTorch `nn.TripletMarginLoss`), forward and gradient
//! in one kernel.

use anyhow::{bail, Result};

use crate::gpu::kernel::{kernel_params, Binding, Entry, Kernel, KernelParams, Variant};
use crate::gpu::shaders::wgsl;
use crate::gpu::{GpuBuffer, Recorder};
use crate::kernels::views::u32_of;

/// `torch.pairwise_distance` computes `||x - y + eps||_2` with this eps.
pub const DISTANCE_EPS: f32 = 1e-6;

kernel_params! {
    struct Params {
        triplets: u32,
        width: u32,
        margin: f32,
        distance_eps: f32,
        grad_scale: f32,
        _pad0: u32,
        _pad1: u32,
        _pad2: u32,
    }
}

/// One workgroup of 64 invocations per triplet.
pub const TRIPLET: Kernel = Kernel {
    name: "triplet",
    sources: &[wgsl!("reduce.wgsl"), wgsl!("triplet.wgsl")],
    params: Params::LAYOUT,
    bindings: &[Binding::read("e", 1), Binding::read_write("loss", 2), Binding::read_write("grad", 3)],
    entries: &[Entry::linear("triplet_margin", [64, 1, 1], [1, 1], &["e", "loss", "grad"])],
    variants: Variant::ONLY,
};

/// For `embeddings` [3 * triplets, width] (anchors, then positives, then negatives):
/// `loss[i] = max(d(a_i, p_i) - d(a_i, n_i) + margin, 0)` with
/// `d(x, y) = ||x - y + 1e-6||_2`, and `grad` [3 * triplets, width] = the gradient of
/// `mean_i loss[i]` (torch's default reduction) with respect to `embeddings`. A hinge at
/// or below zero passes no gradient.
pub fn triplet_margin(
    rec: &mut Recorder,
    embeddings: &GpuBuffer,
    triplets: usize,
    width: usize,
    margin: f32,
    loss: &GpuBuffer,
    grad: &GpuBuffer,
) -> Result<()> {
    if triplets == 0 || width == 0 {
        bail!("triplet loss: empty batch {triplets} x {width}");
    }
    let values = 3 * triplets * width;
    if embeddings.len < values || grad.len < values {
        bail!(
            "triplet loss: embeddings/gradient buffers hold {} / {} values, {values} needed",
            embeddings.len,
            grad.len
        );
    }
    if loss.len < triplets {
        bail!("triplet loss: loss buffer holds {} values, {triplets} needed", loss.len);
    }
    let params = Params {
        triplets: u32_of(triplets, "triplets")?,
        width: u32_of(width, "width")?,
        margin,
        distance_eps: DISTANCE_EPS,
        grad_scale: 1.0 / triplets as f32,
        ..Default::default()
    };
    rec.dispatch(&TRIPLET, "triplet_margin", &params, &[("e", embeddings), ("loss", loss), ("grad", grad)], triplets)
}
