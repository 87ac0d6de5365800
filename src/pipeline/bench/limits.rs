//! The adapter's measured limits, in the same run as the model figures: buffer-copy
//! bandwidth (`copy_buffer_to_buffer`) and the FMA peak (`kernels::fma_peak`).

use std::time::Instant;

use anyhow::Result;
use serde::Serialize;

use crate::gpu::{GpuContext, Recorder};
use crate::kernels::fma_peak::{fma_peak, FmaPeak};

/// What the adapter reached.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Limits {
    /// Bytes read + written per second by a large buffer-to-buffer copy, in GB/s.
    pub copy_gb_per_s: f64,
    /// f32 GFLOPS of independent multiply-add chains (a multiply-add counts two).
    pub fma_gflops: f64,
}

/// The best of `reps` timed runs after a warm-up: a peak, not a typical value.
fn best_seconds(reps: usize, mut run: impl FnMut() -> Result<()>) -> Result<f64> {
    run()?;
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        let start = Instant::now();
        run()?;
        best = best.min(start.elapsed().as_secs_f64());
    }
    Ok(best)
}

/// Copy bandwidth over two buffers of up to 256 MiB (the binding limit permitting).
fn copy_gb_per_s(ctx: &GpuContext, reps: usize) -> Result<f64> {
    let n = ((256u64 << 20).min(ctx.max_binding_bytes()) / 4) as usize;
    let (a, b) = (ctx.zeros(n)?, ctx.zeros(n)?);
    let s = best_seconds(reps, || {
        let mut rec = Recorder::new(ctx);
        rec.copy(&a, 0, &b, 0, n);
        rec.submit()?;
        ctx.wait()
    })?;
    Ok(2.0 * 4.0 * n as f64 / s / 1e9)
}

/// FMA peak over 2^18 invocations (1024 workgroups), with iterations doubled until one run
/// takes at least 50 ms.
fn fma_gflops(ctx: &GpuContext, reps: usize) -> Result<f64> {
    let invocations = 1 << 18;
    let out = ctx.scratch(invocations)?;
    let mut run = FmaPeak { invocations, iterations: 16, mul: 0.999, add: 0.001 };
    loop {
        let once = || {
            let mut rec = Recorder::new(ctx);
            fma_peak(&mut rec, &run, &out)?;
            rec.submit()?;
            ctx.wait()
        };
        let s = best_seconds(reps, once)?;
        if s >= 0.05 || run.iterations >= 1 << 20 {
            return Ok(run.flops() / s / 1e9);
        }
        run.iterations *= 2;
    }
}

pub fn measure(ctx: &GpuContext, reps: usize) -> Result<Limits> {
    Ok(Limits { copy_gb_per_s: copy_gb_per_s(ctx, reps)?, fma_gflops: fma_gflops(ctx, reps)? })
}
