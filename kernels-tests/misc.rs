//! RoPE, patch embedding (im2col + matmul = Conv2d), greedy argmax, the FMA peak and the
//! weight-read peak kernels.

use ragdrive::gpu::{Recorder, WeightFormat, WeightStorage};
use ragdrive::kernels::argmax::{argmax, NON_FINITE};
use ragdrive::kernels::fma_peak::{self, fma_peak, FmaPeak};
use ragdrive::kernels::im2col::{im2col, PatchGeometry};
use ragdrive::kernels::matmul::linear;
use ragdrive::kernels::read_peak::{invocations, read_peak};
use ragdrive::kernels::rope::{rope_angles, rope_qkv, QkvLayout, RopeTable};
use ragdrive::kernels::{Matrix, Rows};

use crate::common::*;

/// Queries rotated in place, keys rotated into the key cache and values copied into the
/// value cache at rows pos0.., against the rotate-half formula on the CPU: one head to 32,
/// grouped-query layouts, padded rows with an offset, positions deep in the table.
#[test]
fn rope_qkv_matches_rotate_half_reference() {
    let ctx = ctx();
    let mut rng = Rng::new(30);
    for (rows, heads, kv_heads, head_dim, pos0, theta) in [
        (1, 1, 1, 2, 0, 10000.0),
        (7, 3, 3, 10, 5, 10000.0),
        (5, 4, 2, 16, 100, 500000.0),
        (3, 32, 8, 128, 4000, 10000.0),
        (2, 6, 1, 8, 0, 10000.0),
    ] {
        let (qw, kvw) = (heads * head_dim, kv_heads * head_dim);
        let stride = qw + 2 * kvw + 6; // padded rows
        let x = rng.vec(rows * stride + 2, 1.0);
        let table = RopeTable::new(ctx, head_dim, theta, 4096).unwrap();
        let buf = ctx.upload(&x).unwrap();
        let cache_len = (pos0 + rows + 1) * kvw;
        let kc = ctx.upload(&vec![9.0f32; cache_len]).unwrap();
        let vc = ctx.upload(&vec![9.0f32; cache_len]).unwrap();
        let mut rec = Recorder::new(ctx);
        let qkv = Rows { buf: &buf, offset: 2, rows, stride };
        rope_qkv(&mut rec, &table, qkv, QkvLayout { heads, kv_heads }, &kc, &vc, pos0).unwrap();
        rec.submit().unwrap();
        let (cos, sin) = rope_angles(head_dim, theta, 4096);
        let half = head_dim / 2;
        let rotate = |t: usize, v: &[f32], out: &mut [f32]| {
            for i in 0..half {
                let (c, s) = (cos[(pos0 + t) * half + i], sin[(pos0 + t) * half + i]);
                out[i] = v[i] * c - v[i + half] * s;
                out[i + half] = v[i + half] * c + v[i] * s;
            }
        };
        let mut want_x = x.clone();
        let mut want_k = vec![9.0f32; cache_len];
        let mut want_v = vec![9.0f32; cache_len];
        for t in 0..rows {
            let row = 2 + t * stride;
            for h in 0..heads {
                let base = row + h * head_dim;
                rotate(t, &x[base..base + head_dim], &mut want_x[base..base + head_dim]);
            }
            for h in 0..kv_heads {
                let (src, dst) = (row + qw + h * head_dim, (pos0 + t) * kvw + h * head_dim);
                rotate(t, &x[src..src + head_dim], &mut want_k[dst..dst + head_dim]);
                want_v[dst..dst + head_dim].copy_from_slice(&x[src + kvw..src + kvw + head_dim]);
            }
        }
        let what = format!("rope {rows}x({heads}+{kv_heads})x{head_dim}@{pos0}");
        assert_close(&format!("{what} q"), &ctx.read(&buf, 0, x.len()).unwrap(), &want_x, 1e-6);
        assert_close(&format!("{what} k"), &ctx.read(&kc, 0, cache_len).unwrap(), &want_k, 1e-6);
        assert_close(&format!("{what} v"), &ctx.read(&vc, 0, cache_len).unwrap(), &want_v, 0.0);
    }
    let mut rec = Recorder::new(ctx);
    let table = RopeTable::new(ctx, 4, 10000.0, 8).unwrap();
    let buf = ctx.upload(&[0.0f32; 48]).unwrap();
    let cache = ctx.upload(&[0.0f32; 64]).unwrap();
    let layout = QkvLayout { heads: 1, kv_heads: 1 };
    let qkv = Rows::dense(&buf, 4, 12);
    assert!(
        rope_qkv(&mut rec, &table, qkv, layout, &cache, &cache, 6).is_err(),
        "positions past the table are an error"
    );
    let small = ctx.upload(&[0.0f32; 12]).unwrap();
    assert!(rope_qkv(&mut rec, &table, qkv, layout, &small, &cache, 0).is_err(), "a cache too small is an error");
}

/// The table follows HF: inv_freq = 1 / theta^(2i/d), angle = pos * inv_freq (f32).
#[test]
fn rope_table_values() {
    let (cos, sin) = rope_angles(4, 10000.0, 3);
    assert_eq!(cos[0], 1.0);
    assert!((sin[2] - 1f32.sin()).abs() < 1e-7, "position 1, i = 0 has angle 1");
    assert!((sin[5] - (2.0f32 * 0.01).sin()).abs() < 1e-7, "position 2, i = 1 has angle 2 / 100");
}

#[test]
fn patch_embedding_equals_conv2d() {
    let ctx = ctx();
    let mut rng = Rng::new(31);
    for (frames, channels, size, patch, dim) in [(1, 3, 14, 14, 5), (8, 3, 28, 14, 32), (2, 3, 42, 7, 17)] {
        let g = PatchGeometry { frames, channels, height: size, width: size, patch };
        let pixels = rng.vec(frames * channels * size * size, 1.0);
        let weight = rng.vec(dim * channels * patch * patch, 0.1);
        let pb = ctx.upload(&pixels).unwrap();
        let rows = frames * g.patches_per_frame();
        let patches = ctx.scratch(rows * g.row_len()).unwrap();
        let out = ctx.scratch(rows * dim).unwrap();
        let wm = Matrix::upload(ctx, &weight, dim, g.row_len(), WeightFormat::F32).unwrap();
        let mut rec = Recorder::new(ctx);
        im2col(&mut rec, g, &pb, &patches).unwrap();
        linear(&mut rec, Rows::dense(&patches, rows, g.row_len()), &wm, None, Rows::dense(&out, rows, dim)).unwrap();
        rec.submit().unwrap();
        let got = ctx.read(&out, 0, rows * dim).unwrap();
        // Direct Conv2d, stride = kernel, output [frames, gh*gw, dim] (row-major patches).
        let grid = size / patch;
        let mut want = vec![0.0f32; rows * dim];
        for f in 0..frames {
            for gy in 0..grid {
                for gx in 0..grid {
                    for d in 0..dim {
                        let mut s = 0.0f64;
                        for c in 0..channels {
                            for py in 0..patch {
                                for px in 0..patch {
                                    let pix =
                                        pixels[((f * channels + c) * size + gy * patch + py) * size + gx * patch + px];
                                    let wv = weight[((d * channels + c) * patch + py) * patch + px];
                                    s += pix as f64 * wv as f64;
                                }
                            }
                        }
                        want[((f * grid + gy) * grid + gx) * dim + d] = s as f32;
                    }
                }
            }
        }
        assert_close(&format!("patch embed {frames}x{size}/{patch}"), &got, &want, 1e-5);
    }
}

#[test]
fn argmax_first_index_on_ties() {
    let ctx = ctx();
    let mut rng = Rng::new(32);
    for width in [1, 5, 256, 257, 32000] {
        let mut x = rng.vec(width + 1, 1.0);
        let top = 1 + rng.below(width);
        x[top] = 5.0;
        if top + 7 <= width {
            x[top + 7] = 5.0; // a later tie must lose
        }
        let xb = ctx.upload(&x).unwrap();
        let out = ctx.zeros(3).unwrap();
        let mut rec = Recorder::new(ctx);
        argmax(&mut rec, &xb, 1, width, &out, 2).unwrap();
        rec.submit().unwrap();
        assert_eq!(ctx.read::<u32>(&out, 2, 1).unwrap()[0] as usize, top - 1, "argmax width {width}");
    }
}

/// A NaN or an infinity anywhere in the row (also past the first 256 values, and a NaN
/// before the true maximum) gives NON_FINITE instead of an index; values outside the row
/// do not count.
#[test]
fn argmax_flags_non_finite_rows() {
    let ctx = ctx();
    let mut rng = Rng::new(33);
    let width = 1000;
    for (at, bad) in [(0, f32::NAN), (999, f32::NAN), (300, f32::INFINITY), (17, f32::NEG_INFINITY)] {
        let mut x = rng.vec(width + 2, 1.0);
        x[1 + at] = bad;
        x[1 + 500] = 5.0;
        let xb = ctx.upload(&x).unwrap();
        let out = ctx.zeros(1).unwrap();
        let mut rec = Recorder::new(ctx);
        argmax(&mut rec, &xb, 1, width, &out, 0).unwrap();
        rec.submit().unwrap();
        assert_eq!(ctx.read::<u32>(&out, 0, 1).unwrap()[0], NON_FINITE, "{bad} at {at}");
    }
    let mut x = rng.vec(width + 2, 1.0);
    (x[0], x[width + 1], x[1 + 42]) = (f32::NAN, f32::INFINITY, 5.0);
    let xb = ctx.upload(&x).unwrap();
    let out = ctx.zeros(1).unwrap();
    let mut rec = Recorder::new(ctx);
    argmax(&mut rec, &xb, 1, width, &out, 0).unwrap();
    rec.submit().unwrap();
    assert_eq!(ctx.read::<u32>(&out, 0, 1).unwrap()[0], 42, "non-finite values outside the row");
}

/// The peak kernel computes its chains (a = a * mul + add, 8 vec4 chains per invocation)
/// as an f64 CPU loop does, over counts that leave partial workgroups and wrap the start
/// pattern.
#[test]
fn fma_peak_matches_cpu_chains() {
    let ctx = ctx();
    for (invocations, iterations, mul, add) in [(1, 1, 0.5, 0.25), (255, 7, 0.999, 0.001), (2053, 100, -0.9, 0.3)] {
        let run = FmaPeak { invocations, iterations, mul, add };
        let out = ctx.scratch(invocations).unwrap();
        let mut rec = Recorder::new(ctx);
        fma_peak(&mut rec, &run, &out).unwrap();
        rec.submit().unwrap();
        let got = ctx.read::<f32>(&out, 0, invocations).unwrap();
        let want: Vec<f32> = (0..invocations)
            .map(|i| {
                let mut sum = 0.0f64;
                for chain in 0..fma_peak::CHAINS {
                    for lane in 0..fma_peak::LANES {
                        let mut a = FmaPeak::start(i, chain, lane) as f64;
                        for _ in 0..iterations {
                            a = a * mul as f64 + add as f64;
                        }
                        sum += a;
                    }
                }
                sum as f32
            })
            .collect();
        assert_close(&format!("fma_peak {invocations} x {iterations}"), &got, &want, 1e-5);
        assert_eq!(run.flops(), 2.0 * (invocations * iterations * 32) as f64);
    }
    let mut rec = Recorder::new(ctx);
    let small = ctx.scratch(4).unwrap();
    let run = FmaPeak { invocations: 5, iterations: 1, mul: 1.0, add: 0.0 };
    assert!(fma_peak(&mut rec, &run, &small).is_err(), "an output shorter than the invocations is an error");
    let none = FmaPeak { invocations: 0, iterations: 1, mul: 1.0, add: 0.0 };
    assert!(fma_peak(&mut rec, &none, &small).is_err(), "no work is an error");
}

/// The weight-read peak's sums from a buffer and from a texture against the same wrapping
/// sums on the CPU: partial workgroups, every remainder (0 to 3 texels) after the kernel's
/// passes of four, invocations with no full pass, and many texels per invocation.
#[test]
fn read_peak_sums_every_texel_once_in_both_storages() {
    let ctx = ctx();
    let mut rng = Rng::new(31);
    // (rows, cols, texels per invocation); columns a multiple of 4, so texture rows hold the
    // words unpadded, as buffers do.
    for (rows, cols, per) in [(1, 4, 1), (1, 64, 4), (1, 84, 7), (2, 40, 3), (3, 20, 2), (5, 36, 6), (37, 4096, 1000)] {
        let data = rng.vec(rows * cols, 1000.0);
        let bits: Vec<u32> = data.iter().map(|v| v.to_bits()).collect();
        let texels = rows * cols / 4;
        let n = invocations(texels, per);
        let want: Vec<u32> = (0..n)
            .map(|i| (i..texels).step_by(n).flat_map(|t| &bits[4 * t..4 * t + 4]).fold(0u32, |a, &w| a.wrapping_add(w)))
            .collect();
        for storage in ctx.weight_storages() {
            let max = ctx.max_binding_bytes();
            let m = Matrix::upload_split(ctx, &data, rows, cols, WeightFormat::F32, storage, max).unwrap();
            assert_eq!(m.chunks.len(), 1);
            let out = ctx.zeros(n).unwrap();
            let mut rec = Recorder::new(ctx);
            read_peak(&mut rec, &m, 0, per, &out).unwrap();
            rec.submit().unwrap();
            let got = ctx.read::<u32>(&out, 0, n).unwrap();
            assert_eq!(got, want, "{rows} x {cols}, {per} texels an invocation, from a {storage:?}");
        }
    }
    let mut rec = Recorder::new(ctx);
    let odd = Matrix::upload_split(ctx, &[1.0; 6], 1, 6, WeightFormat::F32, WeightStorage::Buffer, 1 << 20).unwrap();
    let short = ctx.zeros(1).unwrap();
    assert!(read_peak(&mut rec, &odd, 0, 1, &short).is_err(), "rows that are not whole texels are an error");
    let m = Matrix::upload(ctx, &[1.0; 16], 1, 16, WeightFormat::F32).unwrap();
    assert!(read_peak(&mut rec, &m, 0, 1, &short).is_err(), "an output shorter than the invocations");
    assert!(read_peak(&mut rec, &m, 1, 1, &ctx.zeros(4).unwrap()).is_err(), "a chunk the matrix lacks");
}
