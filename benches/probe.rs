//! GPU-side measurements used by the decode benchmark: copy bandwidth and decode timings.

use std::time::Instant;

use ragdrive::gpu::{GpuContext, Recorder, WeightFormat};
use ragdrive::kernels::attention::{attention, Attention, Strided};
use ragdrive::kernels::matmul::linear;
use ragdrive::kernels::{Matrix, Rows};
use ragdrive::models::llama::{Llama, Sampling, Segment, Session};

/// GB/s of a large buffer-to-buffer copy (read + write bytes).
pub fn gpu_copy_gbs(ctx: &GpuContext) -> f64 {
    let n = 32 << 20;
    let a = ctx.zeros(n).unwrap();
    let b = ctx.zeros(n).unwrap();
    let once = || {
        let mut rec = Recorder::new(ctx);
        rec.copy(&a, 0, &b, 0, n);
        rec.submit().unwrap();
        ctx.wait().unwrap();
    };
    once();
    let start = Instant::now();
    for _ in 0..5 {
        once();
    }
    2.0 * 4.0 * n as f64 * 5.0 / start.elapsed().as_secs_f64() / 1e9
}

/// Greedy decode speed after a short prompt.
pub fn decode_tokens_per_s(ctx: &GpuContext, model: &Llama, tokens: usize) -> f64 {
    let mut s = Session::new(ctx, model, 128, Sampling::default()).unwrap();
    s.prefill(&[Segment::Tokens(&[1, 5, 7, 9])]).unwrap();
    s.next_token().unwrap();
    let start = Instant::now();
    for _ in 0..tokens {
        s.next_token().unwrap();
    }
    tokens as f64 / start.elapsed().as_secs_f64()
}

fn random_matrix(ctx: &GpuContext, rows: usize, cols: usize) -> Matrix {
    let data: Vec<f32> = (0..rows * cols).map(|i| ((i * 2654435761usize) % 1000) as f32 * 1e-5 - 5e-3).collect();
    Matrix::upload(ctx, &data, rows, cols, WeightFormat::F16).unwrap()
}

/// Seconds for the matmuls and attention of one 7B decoder layer at one token (f16
/// weights, attention over 512 cached positions), in one submit.
pub fn seven_b_layer_decode_seconds(ctx: &GpuContext) -> f64 {
    let (h, i) = (4096, 11008);
    let sq = [random_matrix(ctx, h, h), random_matrix(ctx, h, h), random_matrix(ctx, h, h), random_matrix(ctx, h, h)];
    let mlp = [random_matrix(ctx, i, h), random_matrix(ctx, i, h)];
    let down = random_matrix(ctx, h, i);
    let x = ctx.zeros(i).unwrap();
    let y = ctx.zeros(i).unwrap();
    let cache = ctx.zeros(512 * h).unwrap();
    let run = || {
        let mut rec = Recorder::new(ctx);
        for w in &sq {
            linear(&mut rec, Rows::dense(&x, 1, h), w, None, Rows::dense(&y, 1, h)).unwrap();
        }
        let kv = Strided { buf: &cache, offset: 0, seq_stride: h, batch_stride: 0 };
        let q = Strided { buf: &x, offset: 0, seq_stride: h, batch_stride: 0 };
        let o = Strided { buf: &y, offset: 0, seq_stride: h, batch_stride: 0 };
        attention(
            &mut rec,
            &Attention {
                q,
                k: kv,
                v: kv,
                out: o,
                n_q: 1,
                n_kv: 512,
                heads: 32,
                kv_heads: 32,
                head_dim: 128,
                batches: 1,
                causal: Some(511),
                scale: 0.088,
            },
        )
        .unwrap();
        for w in &mlp {
            linear(&mut rec, Rows::dense(&x, 1, h), w, None, Rows::dense(&y, 1, i)).unwrap();
        }
        linear(&mut rec, Rows::dense(&x, 1, i), &down, None, Rows::dense(&y, 1, h)).unwrap();
        rec.submit().unwrap();
        ctx.wait().unwrap();
    };
    run();
    let start = Instant::now();
    for _ in 0..3 {
        run();
    }
    start.elapsed().as_secs_f64() / 3.0
}

/// Seconds for the 32000 x 4096 f16 LM head at one token.
pub fn seven_b_head_decode_seconds(ctx: &GpuContext) -> f64 {
    let head = random_matrix(ctx, 32000, 4096);
    let x = ctx.zeros(4096).unwrap();
    let y = ctx.zeros(32000).unwrap();
    let run = || {
        let mut rec = Recorder::new(ctx);
        linear(&mut rec, Rows::dense(&x, 1, 4096), &head, None, Rows::dense(&y, 1, 32000)).unwrap();
        rec.submit().unwrap();
        ctx.wait().unwrap();
    };
    run();
    let start = Instant::now();
    for _ in 0..3 {
        run();
    }
    start.elapsed().as_secs_f64() / 3.0
}
