use ragdrive::gpu::Recorder;
use ragdrive::kernels::attention::{attention, attention_with, Attention, AttentionKernel, Strided};

const KERNELS: [AttentionKernel; 2] = [AttentionKernel::PerQuery, AttentionKernel::QueryTiled];

use crate::common::*;

struct Case {
    n_q: usize,
    n_kv: usize,
    heads: usize,
    kv_heads: usize,
    head_dim: usize,
    batches: usize,
    causal: Option<usize>,
}

/// Reference over a dense [batch, seq, heads, head_dim] layout, in f64.
fn reference(c: &Case, q: &[f32], k: &[f32], v: &[f32]) -> Vec<f32> {
    let d = c.head_dim;
    let scale = 1.0 / (d as f64).sqrt();
    let mut out = vec![0.0f32; c.batches * c.n_q * c.heads * d];
    for b in 0..c.batches {
        for t in 0..c.n_q {
            for h in 0..c.heads {
                let kvh = h / (c.heads / c.kv_heads);
                let qi = ((b * c.n_q + t) * c.heads + h) * d;
                let n_keys = c.causal.map_or(c.n_kv, |p| (p + t + 1).min(c.n_kv));
                let scores: Vec<f64> = (0..n_keys)
                    .map(|j| {
                        let ki = ((b * c.n_kv + j) * c.kv_heads + kvh) * d;
                        (0..d).map(|x| q[qi + x] as f64 * k[ki + x] as f64).sum::<f64>() * scale
                    })
                    .collect();
                let m = scores.iter().cloned().fold(f64::MIN, f64::max);
                let e: Vec<f64> = scores.iter().map(|s| (s - m).exp()).collect();
                let sum: f64 = e.iter().sum();
                for x in 0..d {
                    let mut acc = 0.0;
                    for (j, p) in e.iter().enumerate() {
                        acc += p * v[((b * c.n_kv + j) * c.kv_heads + kvh) * d + x] as f64;
                    }
                    out[qi + x] = (acc / sum) as f32;
                }
            }
        }
    }
    out
}

fn run_dense(c: &Case, seed: u64) {
    let ctx = ctx();
    let mut rng = Rng::new(seed);
    let d = c.head_dim;
    let q = rng.vec(c.batches * c.n_q * c.heads * d, 2.0);
    let k = rng.vec(c.batches * c.n_kv * c.kv_heads * d, 2.0);
    let v = rng.vec(c.batches * c.n_kv * c.kv_heads * d, 1.0);
    let (qb, kb, vb) = (ctx.upload(&q).unwrap(), ctx.upload(&k).unwrap(), ctx.upload(&v).unwrap());
    let ob = ctx.scratch(q.len()).unwrap();
    let qs = c.heads * d;
    let ks = c.kv_heads * d;
    let a = Attention {
        q: Strided { buf: &qb, offset: 0, seq_stride: qs, batch_stride: c.n_q * qs },
        k: Strided { buf: &kb, offset: 0, seq_stride: ks, batch_stride: c.n_kv * ks },
        v: Strided { buf: &vb, offset: 0, seq_stride: ks, batch_stride: c.n_kv * ks },
        out: Strided { buf: &ob, offset: 0, seq_stride: qs, batch_stride: c.n_q * qs },
        n_q: c.n_q,
        n_kv: c.n_kv,
        heads: c.heads,
        kv_heads: c.kv_heads,
        head_dim: d,
        batches: c.batches,
        causal: c.causal,
        scale: 1.0 / (d as f32).sqrt(),
    };
    let want = reference(c, &q, &k, &v);
    for kernel in KERNELS {
        ctx.write(&ob, 0, &vec![f32::NAN; q.len()]).unwrap(); // every output must be written
        let mut rec = Recorder::new(ctx);
        attention_with(&mut rec, &a, kernel).unwrap();
        rec.submit().unwrap();
        let got = ctx.read(&ob, 0, q.len()).unwrap();
        assert_close(
            &format!(
                "{kernel:?} attention q{} kv{} h{}/{} d{} b{} causal {:?}",
                c.n_q, c.n_kv, c.heads, c.kv_heads, d, c.batches, c.causal
            ),
            &got,
            &want,
            1e-5,
        );
    }
    // The shape-chosen kernel writes the same values.
    ctx.write(&ob, 0, &vec![f32::NAN; q.len()]).unwrap();
    let mut rec = Recorder::new(ctx);
    attention(&mut rec, &a).unwrap();
    rec.submit().unwrap();
    assert_close("attention (chosen kernel)", &ctx.read(&ob, 0, q.len()).unwrap(), &want, 1e-5);
}

#[test]
fn causal_prefill_gqa_and_odd_sizes() {
    for (i, (n, heads, kv_heads, d)) in
        [(1, 1, 1, 1), (7, 6, 2, 10), (33, 4, 4, 16), (300, 8, 2, 64), (513, 2, 1, 128)].into_iter().enumerate()
    {
        run_dense(&Case { n_q: n, n_kv: n, heads, kv_heads, head_dim: d, batches: 1, causal: Some(0) }, 100 + i as u64);
    }
}

#[test]
fn decode_against_kv_cache() {
    // One new token at position p attends to p + 1 cached keys; also a multi-token chunk
    // appended after a prefix (the second and third RA-ICL turns).
    for (i, (n_q, n_kv, heads, kv_heads, d)) in
        [(1, 1, 4, 2, 8), (1, 257, 32, 32, 128), (1, 1000, 8, 2, 64), (5, 300, 6, 3, 10)].into_iter().enumerate()
    {
        run_dense(
            &Case { n_q, n_kv, heads, kv_heads, head_dim: d, batches: 1, causal: Some(n_kv - n_q) },
            200 + i as u64,
        );
    }
}

#[test]
fn query_tiles_edges_primes_and_head_dims() {
    // n_q around and between multiples of the 64- and 128-query tiles (one query per
    // invocation up to 64, two above), primes, every head-dim bucket (16, 32, 64, 128, 256)
    // including padded sizes (10, 24, 80, 200), GQA and batches.
    let cases = [
        (2, 2, 2, 1, 16, 1, Some(0)),
        (13, 13, 3, 3, 16, 2, Some(0)),
        (63, 63, 4, 2, 16, 1, Some(0)),
        (64, 64, 4, 4, 32, 1, Some(0)),
        (65, 65, 2, 2, 24, 1, Some(0)),
        (131, 131, 4, 1, 80, 1, Some(0)),
        (67, 67, 2, 2, 64, 3, None),
        (129, 37, 2, 2, 10, 1, None),
        (70, 70, 2, 1, 128, 1, Some(0)),
        (33, 33, 2, 2, 256, 2, Some(0)),
        (17, 40, 2, 2, 200, 1, None),
        (200, 200, 4, 2, 16, 1, Some(0)),
        (300, 300, 2, 2, 32, 2, None),
        (127, 127, 2, 1, 32, 1, Some(0)),
        (100, 100, 2, 2, 256, 1, Some(0)),
        (70, 90, 2, 1, 200, 2, None),
    ];
    for (i, (n_q, n_kv, heads, kv_heads, d, batches, causal)) in cases.into_iter().enumerate() {
        run_dense(&Case { n_q, n_kv, heads, kv_heads, head_dim: d, batches, causal }, 500 + i as u64);
    }
}

#[test]
fn causal_chunks_after_a_prefix() {
    // Multi-token chunks appended after cached positions (pos0 > 0): tiles start mid-block,
    // and the tile's key range ends before n_kv for all but the last tile.
    let cases = [
        (2, 3, 4, 4, 16),
        (3, 200, 4, 2, 16),
        (97, 400, 4, 4, 16),
        (130, 131, 8, 2, 64),
        (66, 1000, 2, 2, 128),
        (41, 300, 2, 1, 256),
    ];
    for (i, (n_q, n_kv, heads, kv_heads, d)) in cases.into_iter().enumerate() {
        run_dense(
            &Case { n_q, n_kv, heads, kv_heads, head_dim: d, batches: 1, causal: Some(n_kv - n_q) },
            600 + i as u64,
        );
    }
    // pos0 > 0 with keys past the last query's position (n_kv > pos0 + n_q).
    run_dense(&Case { n_q: 70, n_kv: 200, heads: 2, kv_heads: 2, head_dim: 16, batches: 2, causal: Some(50) }, 610);
}

#[test]
fn non_causal_batched() {
    // CLIP self-attention: 8 frames x 257 tokens x 16 heads of 64 (ViT-L/14 shapes), and tiny.
    run_dense(&Case { n_q: 5, n_kv: 5, heads: 4, kv_heads: 4, head_dim: 8, batches: 8, causal: None }, 300);
    run_dense(&Case { n_q: 257, n_kv: 257, heads: 16, kv_heads: 16, head_dim: 64, batches: 2, causal: None }, 301);
}

/// LanguageBind temporal attention: hidden [frames, tokens, D]; attention over frames for
/// each token position, i.e. batch = token (stride D), sequence = frame (stride tokens * D).
#[test]
fn temporal_layout_matches_transposed_dense() {
    // 8 frames (LanguageBind), and more frames than one query tile with a padded head dim.
    for (i, (frames, tokens, heads, d)) in [(8, 5, 4, 8), (8, 9, 2, 64), (70, 3, 2, 20)].into_iter().enumerate() {
        temporal_case(frames, tokens, heads, d, 400 + i as u64);
    }
}

fn temporal_case(frames: usize, tokens: usize, heads: usize, d: usize, seed: u64) {
    let ctx = ctx();
    let width = heads * d;
    let mut rng = Rng::new(seed);
    let q = rng.vec(frames * tokens * width, 1.0);
    let k = rng.vec(frames * tokens * width, 1.0);
    let v = rng.vec(frames * tokens * width, 1.0);
    let (qb, kb, vb) = (ctx.upload(&q).unwrap(), ctx.upload(&k).unwrap(), ctx.upload(&v).unwrap());
    let ob = ctx.scratch(q.len()).unwrap();
    let s = |buf| Strided { buf, offset: 0, seq_stride: tokens * width, batch_stride: width };
    let a = Attention {
        q: s(&qb),
        k: s(&kb),
        v: s(&vb),
        out: s(&ob),
        n_q: frames,
        n_kv: frames,
        heads,
        kv_heads: heads,
        head_dim: d,
        batches: tokens,
        causal: None,
        scale: 1.0 / (d as f32).sqrt(),
    };
    // transpose to [tokens, frames, width], run the dense reference, transpose back
    let tr = |x: &[f32]| -> Vec<f32> {
        let mut o = vec![0.0; x.len()];
        for f in 0..frames {
            for t in 0..tokens {
                o[(t * frames + f) * width..(t * frames + f + 1) * width]
                    .copy_from_slice(&x[(f * tokens + t) * width..(f * tokens + t + 1) * width]);
            }
        }
        o
    };
    let c = Case { n_q: frames, n_kv: frames, heads, kv_heads: heads, head_dim: d, batches: tokens, causal: None };
    let dense = reference(&c, &tr(&q), &tr(&k), &tr(&v));
    let mut want = vec![0.0; q.len()];
    for t in 0..tokens {
        for f in 0..frames {
            want[(f * tokens + t) * width..(f * tokens + t + 1) * width]
                .copy_from_slice(&dense[(t * frames + f) * width..(t * frames + f + 1) * width]);
        }
    }
    for kernel in KERNELS {
        ctx.write(&ob, 0, &vec![f32::NAN; q.len()]).unwrap(); // every output must be written
        let mut rec = Recorder::new(ctx);
        attention_with(&mut rec, &a, kernel).unwrap();
        rec.submit().unwrap();
        let got = ctx.read(&ob, 0, q.len()).unwrap();
        assert_close(&format!("{kernel:?} temporal attention f{frames} t{tokens} h{heads} d{d}"), &got, &want, 1e-5);
    }
}

#[test]
fn bad_shapes_are_errors() {
    let ctx = ctx();
    let b = ctx.zeros(64).unwrap();
    let s = Strided { buf: &b, offset: 0, seq_stride: 8, batch_stride: 64 };
    let mut a = Attention {
        q: s,
        k: s,
        v: s,
        out: s,
        n_q: 2,
        n_kv: 1,
        heads: 2,
        kv_heads: 2,
        head_dim: 4,
        batches: 1,
        causal: Some(0),
        scale: 1.0,
    };
    let mut rec = Recorder::new(ctx);
    assert!(attention(&mut rec, &a).is_err(), "more queries than keys under a causal mask");
    a.n_kv = 2;
    a.kv_heads = 3;
    assert!(attention(&mut rec, &a).is_err(), "heads not a multiple of kv heads");
    a.kv_heads = 2;
    a.n_q = 9;
    a.n_kv = 9;
    assert!(attention(&mut rec, &a).is_err(), "view past the buffer");
}
