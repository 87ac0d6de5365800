use ragdrive::gpu::{KernelFamily, Recorder, WeightFormat};
use ragdrive::kernels::matmul::linear_with;
use ragdrive::kernels::{Matrix, Rows};

use crate::common::*;

/// Runs one matmul of shape (m, n, k) on the GPU and returns Y.
fn gpu_linear(
    family: KernelFamily,
    format: WeightFormat,
    x: &[f32],
    w: &[f32],
    b: Option<&[f32]>,
    (m, n, k): (usize, usize, usize),
    chunk_bytes: u64,
) -> Vec<f32> {
    let ctx = ctx();
    let wm = Matrix::upload_split(ctx, w, n, k, format, chunk_bytes).unwrap();
    let xb = ctx.upload(x).unwrap();
    let bb = b.map(|b| ctx.upload(b).unwrap());
    let y = ctx.scratch(m * n).unwrap();
    let mut rec = Recorder::new(ctx);
    linear_with(&mut rec, family, Rows::dense(&xb, m, k), &wm, bb.as_ref(), Rows::dense(&y, m, n)).unwrap();
    rec.submit().unwrap();
    ctx.read(&y, 0, m * n).unwrap()
}

const FAMILIES: [KernelFamily; 2] = [KernelFamily::RegisterBlocked, KernelFamily::Tiled];

/// Sizes 1, primes, non-multiples of every tile (4, 16, 32, 64) and of the 32-value blocks
/// of q8_0 / q4_0 (K = 32, 33, 65, 4096 beside the odd ones), with and without bias, every
/// weight format against its stored values, both kernel families, and both the M = 1 and
/// general paths.
#[test]
fn matmul_awkward_shapes_all_variants() {
    let shapes = [
        (1, 1, 1),
        (1, 7, 13),
        (2, 3, 5),
        (3, 5, 2),
        (1, 97, 131),
        (37, 41, 53),
        (64, 64, 64),
        (65, 97, 31),
        (33, 130, 67),
        (129, 5, 257),
        (1, 9, 32),
        (3, 5, 33),
        (1, 33, 65),
        (6, 17, 65),
        (1, 13, 4096),
        (5, 7, 4096),
    ];
    let mut rng = Rng::new(1);
    for &(m, n, k) in &shapes {
        let x = rng.vec(m * k, 1.0);
        let w = rng.vec(n * k, 1.0);
        let b = rng.vec(n, 1.0);
        for format in FORMATS {
            let w_stored = stored(format, &w, n, k);
            for bias in [None, Some(b.as_slice())] {
                let want = linear(&x, &w_stored, bias, m, n, k);
                for family in FAMILIES {
                    let got = gpu_linear(family, format, &x, &w, bias, (m, n, k), u64::MAX);
                    assert_close(
                        &format!("matmul {m}x{n}x{k} {format:?} {family:?} bias={}", bias.is_some()),
                        &got,
                        &want,
                        1e-5,
                    );
                }
            }
        }
    }
}

/// Weights split over several bindings give the same result as one binding.
#[test]
fn matmul_split_weights() {
    let (m, n, k) = (5, 203, 37);
    let mut rng = Rng::new(2);
    let x = rng.vec(m * k, 1.0);
    let w = rng.vec(n * k, 1.0);
    let b = rng.vec(n, 1.0);
    for format in FORMATS {
        let w_stored = stored(format, &w, n, k);
        let want = linear(&x, &w_stored, Some(&b), m, n, k);
        for family in FAMILIES {
            for rows_m in [1, m] {
                // ~10 rows per chunk: 21 chunks
                let got = gpu_linear(family, format, &x[..rows_m * k], &w, Some(&b), (rows_m, n, k), 10 * 40 * 4);
                assert_close(
                    &format!("split matmul {format:?} {family:?} m={rows_m}"),
                    &got,
                    &want[..rows_m * n],
                    1e-5,
                );
            }
        }
    }
}

/// f16 weights against the unrounded f32 weights: the error is the f16 rounding of the
/// weights (relative 2^-11 per weight), stated tolerance 2e-3 x max|y|.
#[test]
fn matmul_f16_against_f32_weights() {
    let (m, n, k) = (4, 64, 256);
    let mut rng = Rng::new(3);
    let x = rng.vec(m * k, 1.0);
    let w = rng.vec(n * k, 1.0);
    let want = linear(&x, &w, None, m, n, k);
    let got = gpu_linear(KernelFamily::RegisterBlocked, WeightFormat::F16, &x, &w, None, (m, n, k), u64::MAX);
    assert_close("f16 vs f32 weights", &got, &want, 2e-3);
}

/// The real 7B shapes (release mode): q/k/v/o 4096x4096, MLP 11008x4096 and 4096x11008,
/// and the 32000x4096 f16 LM head, which exceeds lavapipe's 128 MiB binding and is split.
#[test]
fn matmul_7b_shapes() {
    let mut rng = Rng::new(4);
    let ctx = ctx();
    let cases = [
        (1, 4096, 4096, WeightFormat::F16),
        (4, 11008, 4096, WeightFormat::F16),
        (1, 4096, 11008, WeightFormat::F32),
        (1, 32000, 4096, WeightFormat::F16),
        (1, 4096, 11008, WeightFormat::Q4_0),
        (2, 11008, 4096, WeightFormat::Q4_0),
        // 139 MB of q8_0 blocks: split like the f16 head.
        (1, 32000, 4096, WeightFormat::Q8_0),
    ];
    for (m, n, k, format) in cases {
        let x = rng.vec(m * k, 1.0);
        let w = rng.vec(n * k, 0.05);
        let w_stored = stored(format, &w, n, k);
        let want = linear(&x, &w_stored, None, m, n, k);
        let got = gpu_linear(ctx.policy.family, format, &x, &w, None, (m, n, k), u64::MAX);
        assert_close(&format!("7B matmul {m}x{n}x{k} {format:?}"), &got, &want, 1e-5);
    }
}
