//! The adapter's arithmetic peak: independent chains of f32 multiply-adds (8 vec4 chains per
//! invocation, `shaders/fma_peak.wgsl`), the ceiling `ragdrive bench` compares matmul
//! throughput with.

use anyhow::{bail, Result};

use super::views::u32_of;
use crate::gpu::kernel::{kernel_params, Binding, Entry, Kernel, KernelParams, Variant};
use crate::gpu::shaders::wgsl;
use crate::gpu::{GpuBuffer, Recorder};

kernel_params! {
    struct Params {
        invocations: u32,
        iterations: u32,
        mul: f32,
        add: f32,
    }
}

/// Invocations of 256 per workgroup, one result each.
pub const FMA_PEAK: Kernel = Kernel {
    name: "fma_peak",
    sources: &[wgsl!("fma_peak.wgsl")],
    params: Params::LAYOUT,
    bindings: &[Binding::read_write("out", 1)],
    entries: &[Entry::linear("fma_peak", [256, 1, 1], [256, 1], &["out"])],
    variants: Variant::ONLY,
};

/// Independent chains per invocation, and lanes per chain.
pub const CHAINS: usize = 8;
pub const LANES: usize = 4;

/// One run of the peak kernel.
#[derive(Clone, Copy, Debug)]
pub struct FmaPeak {
    pub invocations: usize,
    pub iterations: usize,
    /// Every chain does `a = a * mul + add`.
    pub mul: f32,
    pub add: f32,
}

impl FmaPeak {
    /// Floating-point operations of one run (a multiply-add counts two).
    pub fn flops(&self) -> f64 {
        2.0 * (self.invocations * self.iterations * CHAINS * LANES) as f64
    }

    /// The starting value of lane `lane` of chain `chain` of invocation `i`.
    pub fn start(i: usize, chain: usize, lane: usize) -> f32 {
        (i % 1024) as f32 / 1024.0 + lane as f32 / 32.0 + chain as f32 / 8.0
    }
}

/// Records one run: out[i] = the sum over invocation i's 32 lanes after `iterations` steps.
pub fn fma_peak(rec: &mut Recorder, run: &FmaPeak, out: &GpuBuffer) -> Result<()> {
    if run.invocations == 0 || run.iterations == 0 {
        bail!("fma_peak: {} invocations x {} iterations is no work", run.invocations, run.iterations);
    }
    if out.len < run.invocations {
        bail!("fma_peak: out holds {} values, {} needed", out.len, run.invocations);
    }
    let params = Params {
        invocations: u32_of(run.invocations, "invocations")?,
        iterations: u32_of(run.iterations, "iterations")?,
        mul: run.mul,
        add: run.add,
    };
    rec.dispatch(&FMA_PEAK, "fma_peak", &params, &[("out", out)], run.invocations)
}
