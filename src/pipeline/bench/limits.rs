//! The adapter's measured limits, in the same run as the model figures: buffer-copy
//! bandwidth (`copy_buffer_to_buffer`), the weight-read peak of a kernel that only reads
//! weight words (`kernels::read_peak`, in the storage the policy keeps weights in) and the
//! FMA peak (`kernels::fma_peak`).

use std::time::Instant;

use anyhow::Result;
use serde::Serialize;

use crate::gpu::{GpuContext, Recorder, WeightFormat};
use crate::kernels::fma_peak::{fma_peak, FmaPeak};
use crate::kernels::read_peak::{invocations, read_peak};
use crate::kernels::Matrix;

/// What the adapter reached.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Limits {
    /// Bytes read + written per second by a large buffer-to-buffer copy, in GB/s.
    pub copy_gb_per_s: f64,
    /// Bytes of weights a kernel reads per second through the word source of the policy's
    /// weight storage, doing next to nothing else, in GB/s: what shaders read at best, the
    /// ceiling of decode's weight bandwidth on this adapter.
    pub weight_read_gb_per_s: f64,
    /// f32 GFLOPS of independent multiply-add chains (a multiply-add counts two).
    pub fma_gflops: f64,
}

/// The best of `reps` timed runs after a warm-up: a peak, not a typical value. Each run's
/// commands are recorded by `record` before its clock starts and submitted, and waited
/// for, inside it.
fn best_seconds<'a>(ctx: &'a GpuContext, reps: usize, mut record: impl FnMut() -> Result<Recorder<'a>>) -> Result<f64> {
    let mut run = || -> Result<f64> {
        let rec = record()?;
        let start = Instant::now();
        rec.submit()?;
        ctx.wait()?;
        Ok(start.elapsed().as_secs_f64())
    };
    run()?;
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        best = best.min(run()?);
    }
    Ok(best)
}

/// Runs `record(n)` ([`best_seconds`]) for n = `start`, doubled until one run takes at least
/// 50 ms or n reaches `max`: the last n and its best seconds.
fn doubled_until_timed<'a>(
    ctx: &'a GpuContext,
    reps: usize,
    start: usize,
    max: usize,
    mut record: impl FnMut(usize) -> Result<Recorder<'a>>,
) -> Result<(usize, f64)> {
    let mut n = start;
    loop {
        let s = best_seconds(ctx, reps, || record(n))?;
        if s >= 0.05 || n >= max {
            return Ok((n, s));
        }
        n *= 2;
    }
}

/// Copy bandwidth over two buffers of up to 256 MiB (the binding limit permitting).
fn copy_gb_per_s(ctx: &GpuContext, reps: usize) -> Result<f64> {
    let n = ((256u64 << 20).min(ctx.max_binding_bytes()) / 4) as usize;
    let (a, b) = (ctx.zeros(n)?, ctx.zeros(n)?);
    let s = best_seconds(ctx, reps, || {
        let mut rec = Recorder::new(ctx);
        rec.copy(&a, 0, &b, 0, n);
        Ok(rec)
    })?;
    Ok(2.0 * 4.0 * n as f64 / s / 1e9)
}

/// Texels (of 4 words) each invocation of the weight-read peak reads.
const TEXELS_PER_INVOCATION: usize = 16;

/// Weight-read peak over one matrix of up to 256 MiB (the binding limit permitting) in the
/// policy's weight storage, with passes over it doubled until one submission of them takes
/// at least 50 ms.
fn weight_read_gb_per_s(ctx: &GpuContext, reps: usize) -> Result<f64> {
    // Rows of 4096 words: a multiple of 4, so textures hold them unpadded.
    const COLS: usize = 4096;
    let bytes = (256u64 << 20).min(ctx.max_binding_bytes());
    let rows = (bytes / (COLS as u64 * 4)) as usize;
    // Varying words (a device might compress constant ones).
    let matrix = Matrix::stream(ctx, rows, COLS, WeightFormat::F32, ctx.policy.weight_storage, bytes, |row0, out| {
        out.iter_mut().enumerate().for_each(|(i, v)| *v = ((row0 * COLS + i) % 65521) as f32);
        Ok(())
    })?;
    let widest = matrix.chunks.iter().map(|c| c.rows * matrix.stride / 4).max().unwrap_or(0);
    let out = ctx.scratch(invocations(widest, TEXELS_PER_INVOCATION))?;
    let (passes, s) = doubled_until_timed(ctx, reps, 1, 1 << 10, |passes| {
        let mut rec = Recorder::new(ctx);
        for _ in 0..passes {
            for chunk in 0..matrix.chunks.len() {
                read_peak(&mut rec, &matrix, chunk, TEXELS_PER_INVOCATION, &out)?;
            }
        }
        Ok(rec)
    })?;
    Ok(passes as f64 * (rows * matrix.stride * 4) as f64 / s / 1e9)
}

/// FMA peak over 2^18 invocations (1024 workgroups), with iterations doubled until one run
/// takes at least 50 ms.
fn fma_gflops(ctx: &GpuContext, reps: usize) -> Result<f64> {
    let invocations = 1 << 18;
    let out = ctx.scratch(invocations)?;
    let run = |iterations| FmaPeak { invocations, iterations, mul: 0.999, add: 0.001 };
    let (iterations, s) = doubled_until_timed(ctx, reps, 16, 1 << 20, |iterations| {
        let mut rec = Recorder::new(ctx);
        fma_peak(&mut rec, &run(iterations), &out)?;
        Ok(rec)
    })?;
    Ok(run(iterations).flops() / s / 1e9)
}

pub fn measure(ctx: &GpuContext, reps: usize) -> Result<Limits> {
    Ok(Limits {
        copy_gb_per_s: copy_gb_per_s(ctx, reps)?,
        weight_read_gb_per_s: weight_read_gb_per_s(ctx, reps)?,
        fma_gflops: fma_gflops(ctx, reps)?,
    })
}
