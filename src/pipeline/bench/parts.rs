//! The other stages of a query: the video tower over one clip, and exact top-k retrieval
//! over a memory of random unit-norm embeddings.

use anyhow::{bail, Result};
use ragdrive_core::rng::SplitMix64;
use serde::Serialize;

use super::stats::{time_runs, Rate};
use crate::gpu::{GpuContext, Recorder, WeightFormat};
use crate::kernels::topk::{topk, MAX_K};
use crate::kernels::Matrix;
use crate::models::vision::VisionTower;

/// Video tower throughput on one clip.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct TowerFigures {
    pub frames: usize,
    pub image_size: usize,
    pub layers: usize,
    pub width: usize,
    pub clips_per_s: Rate,
}

/// Clips per second through `tower` (one clip of its frames per forward, random pixels).
pub fn tower(ctx: &GpuContext, tower: &VisionTower, reps: usize) -> Result<TowerFigures> {
    let cfg = &tower.cfg;
    let frames = cfg.frames_per_video();
    let mut rng = SplitMix64::new(4);
    let n = frames * cfg.num_channels * cfg.image_size * cfg.image_size;
    let pixels: Vec<f32> = (0..n).map(|_| (rng.uniform() * 2.0 - 1.0) as f32).collect();
    let pixels = tower.upload_pixels(ctx, &pixels, 1, frames)?;
    let seconds = time_runs(reps, || {
        let mut rec = Recorder::new(ctx);
        tower.record(ctx, &mut rec, &pixels, 1, frames)?;
        rec.submit()?;
        ctx.wait()
    })?;
    Ok(TowerFigures {
        frames,
        image_size: cfg.image_size,
        layers: cfg.num_layers,
        width: cfg.hidden_size,
        clips_per_s: Rate::of(1.0, &seconds),
    })
}

/// Top-k throughput over a random memory.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct TopkFigures {
    pub rows: usize,
    pub dim: usize,
    pub k: usize,
    /// `f16` or `f32`: the format of the memory's embeddings.
    pub format: &'static str,
    pub queries_per_s: Rate,
    /// Bytes of embeddings scanned per second at the median, in GB/s.
    pub gb_per_s: f64,
}

/// Embedding width of the memory (the retriever's output).
pub const TOPK_DIM: usize = 1024;
/// Neighbours per query (RAG-Driver retrieves two examples).
pub const TOPK_K: usize = 2;

/// Queries per second of top-2 over `rows` random unit rows of 1024 values (f16 format
/// where the adapter can unpack it), one query per call, as a query runs.
pub fn topk_memory(ctx: &GpuContext, rows: usize, reps: usize) -> Result<TopkFigures> {
    if rows < TOPK_K {
        bail!("--topk {rows}: the memory needs at least {TOPK_K} rows");
    }
    const { assert!(TOPK_K <= MAX_K) };
    let mut rng = SplitMix64::new(5);
    let mut unit_rows = |n: usize| -> Vec<f32> {
        let mut v: Vec<f32> = (0..n * TOPK_DIM).map(|_| (rng.uniform() * 2.0 - 1.0) as f32).collect();
        for row in v.chunks_exact_mut(TOPK_DIM) {
            let norm = row.iter().map(|x| x * x).sum::<f32>().sqrt();
            row.iter_mut().for_each(|x| *x /= norm);
        }
        v
    };
    let format = if ctx.adapter.f16_weights { WeightFormat::F16 } else { WeightFormat::F32 };
    let db = Matrix::upload(ctx, &unit_rows(rows), rows, TOPK_DIM, format)?;
    let queries: Vec<Vec<f32>> = (0..reps + 1).map(|_| unit_rows(1)).collect();
    let mut next = queries.iter().cycle();
    let seconds = time_runs(reps, || {
        let query = next.next().expect("cycle of a non-empty list");
        topk(ctx, &db, query, TOPK_K, &[]).map(drop)
    })?;
    let queries_per_s = Rate::of(1.0, &seconds);
    Ok(TopkFigures {
        rows,
        dim: TOPK_DIM,
        k: TOPK_K,
        format: format.variant_name(),
        gb_per_s: db.bytes() as f64 * queries_per_s.median / 1e9,
        queries_per_s,
    })
}
