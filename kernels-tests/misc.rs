//! RoPE, patch embedding (im2col + matmul = Conv2d), greedy argmax and the FMA peak kernel.

use ragdrive::gpu::{Recorder, WeightFormat};
use ragdrive::kernels::argmax::{argmax, NON_FINITE};
use ragdrive::kernels::fma_peak::{self, fma_peak, FmaPeak};
use ragdrive::kernels::im2col::{im2col, PatchGeometry};
use ragdrive::kernels::matmul::linear;
use ragdrive::kernels::rope::{rope, rope_angles, RopeTable};
use ragdrive::kernels::{Matrix, Rows};

use crate::common::*;

#[test]
fn rope_matches_rotate_half_reference() {
    let ctx = ctx();
    let mut rng = Rng::new(30);
    for (rows, heads, head_dim, pos0, theta) in
        [(1, 1, 2, 0, 10000.0), (7, 3, 10, 5, 10000.0), (5, 4, 16, 100, 500000.0), (3, 32, 128, 4000, 10000.0)]
    {
        let stride = heads * head_dim + 6; // e.g. a fused row with K after Q
        let x = rng.vec(rows * stride + 2, 1.0);
        let table = RopeTable::new(ctx, head_dim, theta, 4096).unwrap();
        let buf = ctx.upload(&x).unwrap();
        let mut rec = Recorder::new(ctx);
        rope(&mut rec, &table, Rows { buf: &buf, offset: 2, rows, stride }, heads, pos0).unwrap();
        rec.submit().unwrap();
        let got = ctx.read(&buf, 0, x.len()).unwrap();
        let (cos, sin) = rope_angles(head_dim, theta, 4096);
        let half = head_dim / 2;
        let mut want = x.clone();
        for t in 0..rows {
            for h in 0..heads {
                let base = 2 + t * stride + h * head_dim;
                for i in 0..half {
                    let (c, s) = (cos[(pos0 + t) * half + i], sin[(pos0 + t) * half + i]);
                    let (x1, x2) = (x[base + i], x[base + i + half]);
                    want[base + i] = x1 * c - x2 * s;
                    want[base + i + half] = x2 * c + x1 * s;
                }
            }
        }
        assert_close(&format!("rope {rows}x{heads}x{head_dim}@{pos0}"), &got, &want, 1e-6);
    }
    let mut rec = Recorder::new(ctx);
    let table = RopeTable::new(ctx, 4, 10000.0, 8).unwrap();
    let buf = ctx.upload(&[0.0f32; 16]).unwrap();
    assert!(rope(&mut rec, &table, Rows::dense(&buf, 4, 4), 1, 6).is_err(), "positions past the table are an error");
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
