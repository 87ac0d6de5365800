//! The Adam update (`torch.optim.Adam` without weight decay or amsgrad), in place.

use anyhow::{bail, Result};

use crate::gpu::kernel::{kernel_params, Binding, Entry, Kernel, KernelParams, Variant};
use crate::gpu::shaders::wgsl;
use crate::gpu::{GpuBuffer, Recorder};
use crate::kernels::views::u32_of;

/// Adam hyper-parameters; the default is PyTorch's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Adam {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
}

impl Default for Adam {
    fn default() -> Self {
        Self { lr: 1e-3, beta1: 0.9, beta2: 0.999, eps: 1e-8 }
    }
}

kernel_params! {
    struct Params {
        n: u32,
        step_size: f32,
        bias2_sqrt: f32,
        one_minus_beta1: f32,
        beta2: f32,
        one_minus_beta2: f32,
        eps: f32,
        _pad0: u32,
    }
}

/// One invocation per parameter, 256 per workgroup; `g` is the gradient, `m` and `v` the
/// moments.
pub const ADAM: Kernel = Kernel {
    name: "adam",
    sources: &[wgsl!("adam.wgsl")],
    params: Params::LAYOUT,
    bindings: &[
        Binding::read("g", 1),
        Binding::read_write("param", 2),
        Binding::read_write("m", 3),
        Binding::read_write("v", 4),
    ],
    entries: &[Entry::linear("adam_step", [256, 1, 1], [256, 1], &["g", "param", "m", "v"])],
    variants: Variant::ONLY,
};

/// The buffers of one parameter tensor that an Adam step reads and updates.
#[derive(Clone, Copy)]
pub struct AdamBuffers<'b> {
    pub param: &'b GpuBuffer,
    pub grad: &'b GpuBuffer,
    /// First moment (exp_avg), zero before step 1.
    pub m: &'b GpuBuffer,
    /// Second moment (exp_avg_sq), zero before step 1.
    pub v: &'b GpuBuffer,
}

/// Step `t` (from 1) of Adam on `n` parameters: updates `param`, `m` and `v` in place
/// from `grad`. The bias corrections `lr / (1 - beta1^t)` and `sqrt(1 - beta2^t)` are
/// computed here in f64, as PyTorch computes them on the host.
pub fn adam_step(rec: &mut Recorder, adam: &Adam, t: u64, n: usize, bufs: AdamBuffers) -> Result<()> {
    if t == 0 {
        bail!("adam: steps count from 1");
    }
    let AdamBuffers { param, grad, m, v } = bufs;
    for (name, buf) in [("gradient", grad), ("parameter", param), ("first moment", m), ("second moment", v)] {
        if buf.len < n {
            bail!("adam: {name} holds {} values, {n} needed", buf.len);
        }
    }
    let exponent = i32::try_from(t).unwrap_or(i32::MAX);
    let params = Params {
        n: u32_of(n, "n")?,
        step_size: (adam.lr / (1.0 - adam.beta1.powi(exponent))) as f32,
        bias2_sqrt: (1.0 - adam.beta2.powi(exponent)).sqrt() as f32,
        one_minus_beta1: (1.0 - adam.beta1) as f32,
        beta2: adam.beta2 as f32,
        one_minus_beta2: (1.0 - adam.beta2) as f32,
        eps: adam.eps as f32,
        ..Default::default()
    };
    rec.dispatch(&ADAM, "adam_step", &params, &[("g", grad), ("param", param), ("m", m), ("v", v)], n)
}
