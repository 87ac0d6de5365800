use ragdrive::gpu::policy::BROADCAST_MIN_SUBGROUP;
use ragdrive::gpu::policy::X_UNIFORM_BYTES;
use ragdrive::gpu::shaders::{F16_NATIVE_VARIANT, MATMUL_WEIGHT_VARIANTS, WEIGHT_VARIANTS};
use ragdrive::gpu::{
    F16Loads, KernelFamily, KernelPolicy, MatvecInput, MatvecReduction, Recorder, WeightFormat, WeightStorage,
};
use ragdrive::kernels::matmul::{linear_with, uniform_x};
use ragdrive::kernels::{Matrix, Rows};

use crate::common::*;

/// One matmul on the GPU: x [m, k] read at `x_offset`, w [n, k] in `format` uploaded into
/// `storage` in chunks of at most `chunk_bytes`, y written into rows `y_stride` apart starting at
/// `y_offset` of a buffer that holds `y0` (kept around the view; added to with `accumulate`).
struct Case<'a> {
    policy: KernelPolicy,
    format: WeightFormat,
    storage: WeightStorage,
    x: &'a [f32],
    w: &'a [f32],
    bias: Option<&'a [f32]>,
    shape: (usize, usize, usize),
    chunk_bytes: u64,
    x_offset: usize,
    y0: &'a [f32],
    y_offset: usize,
    y_stride: usize,
    accumulate: bool,
}

impl Case<'_> {
    fn run(&self) -> Vec<f32> {
        let ctx = ctx();
        let (m, n, k) = self.shape;
        let wm = Matrix::upload_split(ctx, self.w, n, k, self.format, self.storage, self.chunk_bytes).unwrap();
        let mut x = vec![0.5f32; self.x_offset];
        x.extend_from_slice(self.x);
        // Long enough for a uniform binding of a row (the pooled buffers decode uses are).
        x.resize(x.len().max(X_UNIFORM_BYTES as usize / 4), 0.5);
        let xb = ctx.upload(&x).unwrap();
        let bb = self.bias.map(|b| ctx.upload(b).unwrap());
        let y = ctx.upload(self.y0).unwrap();
        let xv = Rows { buf: &xb, offset: self.x_offset, rows: m, stride: k };
        let yv = Rows { buf: &y, offset: self.y_offset, rows: m, stride: self.y_stride };
        // A row that fits a uniform binding reads it where the policy says so (and never
        // falls back to storage unnoticed here).
        let uniform = self.policy.matvec_input == MatvecInput::Uniform && m == 1 && k <= 16000;
        assert_eq!(uniform_x(ctx, &self.policy, xv, k).is_some(), uniform, "uniform x for {m}x{n}x{k}");
        let mut rec = Recorder::new(ctx);
        linear_with(&mut rec, &self.policy, xv, &wm, bb.as_ref(), yv, self.accumulate).unwrap();
        rec.submit().unwrap();
        ctx.read(&y, 0, self.y0.len()).unwrap()
    }

    /// The CPU reference of the whole y buffer after the run.
    fn want(&self) -> Vec<f32> {
        let (m, n, k) = self.shape;
        let yv = linear(self.x, &stored(self.format, self.w, n, k), self.bias, m, n, k);
        let mut want = self.y0.to_vec();
        for i in 0..m {
            for j in 0..n {
                let at = self.y_offset + i * self.y_stride + j;
                want[at] = if self.accumulate { want[at] + yv[i * n + j] } else { yv[i * n + j] };
            }
        }
        want
    }

    fn check(&self, what: &str) {
        assert_close(
            &format!("{what} {:?} in {:?} {:?}", self.format, self.storage, self.policy),
            &self.run(),
            &self.want(),
            1e-5,
        );
    }
}

/// A dense case: y [m, n] from zeros, one chunk, no offsets, weights read by `loader` under
/// `policy`.
fn dense<'a>(
    policy: KernelPolicy,
    loader: Loader,
    x: &'a [f32],
    w: &'a [f32],
    bias: Option<&'a [f32]>,
    shape: (usize, usize, usize),
    y0: &'a [f32],
) -> Case<'a> {
    Case {
        policy: KernelPolicy { f16_loads: loader.f16_loads, ..policy },
        format: loader.format,
        storage: loader.storage,
        x,
        w,
        bias,
        shape,
        chunk_bytes: u64::MAX,
        x_offset: 0,
        y0,
        y_offset: 0,
        y_stride: shape.1,
        accumulate: false,
    }
}

/// The matrix-vector reductions this adapter runs: the subgroup one where it offers
/// subgroups (lavapipe does), and the tree everywhere.
fn reductions() -> Vec<MatvecReduction> {
    let mut r = vec![MatvecReduction::Tree];
    if ctx().adapter.subgroup {
        r.push(MatvecReduction::Subgroup);
    }
    r
}

/// The kernel families this adapter runs: register-blocked and tiled everywhere, and the
/// broadcast one where subgroups have enough lanes (lavapipe's have 8).
fn families() -> Vec<KernelFamily> {
    let mut f = vec![KernelFamily::RegisterBlocked, KernelFamily::Tiled];
    let adapter = &ctx().adapter;
    if adapter.subgroup && adapter.subgroup_min_size >= BROADCAST_MIN_SUBGROUP {
        f.push(KernelFamily::Broadcast);
    }
    f
}

/// The policies that differ for a matmul of `m` rows: one-row products (the matrix-vector
/// kernels) depend only on the reduction and the input, longer ones only on the family.
fn policies_for(m: usize) -> Vec<KernelPolicy> {
    let base = ctx().policy;
    if m == 1 {
        reductions()
            .into_iter()
            .flat_map(|matvec| {
                ctx().matvec_inputs().into_iter().map(move |matvec_input| KernelPolicy { matvec, matvec_input, ..base })
            })
            .collect()
    } else {
        families().into_iter().map(|family| KernelPolicy { family, ..base }).collect()
    }
}

/// One way the kernels read weights: a format in a storage, f16 loaded as the policy says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Loader {
    format: WeightFormat,
    storage: WeightStorage,
    f16_loads: F16Loads,
}

impl Loader {
    /// The loader variant the kernels run for it.
    fn variant(&self) -> &'static str {
        KernelPolicy { f16_loads: self.f16_loads, ..ctx().policy }.weight_variant(self.format, self.storage)
    }
}

/// The weight loaders this adapter runs: every format in buffers and, where the adapter's
/// textures are wide enough, in textures (f16 through `unpack2x16float`), and f16 read as
/// f16 from buffers where the device has SHADER_F16 (lavapipe offers both).
fn loaders() -> Vec<Loader> {
    let mut l: Vec<Loader> = ctx()
        .weight_storages()
        .iter()
        .flat_map(|&storage| {
            WeightFormat::ALL.iter().map(move |&format| Loader { format, storage, f16_loads: F16Loads::Unpack })
        })
        .collect();
    if ctx().adapter.shader_f16 {
        l.push(Loader { format: WeightFormat::F16, storage: WeightStorage::Buffer, f16_loads: F16Loads::Native });
    }
    l
}

/// CI runs on lavapipe, whose subgroups have 8 lanes, which offers SHADER_F16 and whose
/// textures are 16384 texels a side: the broadcast family, the native f16 loader and
/// texture weights must be among the tested ones there rather than skipped.
#[test]
fn lavapipe_tests_the_broadcast_family_native_f16_and_textures() {
    if ctx().adapter.name.contains("llvmpipe") {
        assert!(families().contains(&KernelFamily::Broadcast), "adapter {:?}", ctx().adapter);
        let variants: Vec<&str> = loaders().iter().map(Loader::variant).collect();
        assert!(variants.contains(&F16_NATIVE_VARIANT), "{variants:?}");
        assert!(variants.contains(&"q4_0_texture"), "{variants:?}");
        assert!(ctx().matvec_inputs().contains(&MatvecInput::Uniform), "{:?}", ctx().limits);
    }
    // Under a uniform input, decode's activations (pooled buffers) bind as uniforms.
    if ctx().policy.matvec_input == MatvecInput::Uniform {
        let h = ctx().scratch(4096).unwrap();
        assert!(uniform_x(ctx(), &ctx().policy, Rows::dense(&h, 1, 4096), 4096).is_some());
    }
}

/// The loaders the tests run are exactly the variants the kernels are compiled in, on an
/// adapter with SHADER_F16 and wide textures (elsewhere a subset of them).
#[test]
fn every_weight_variant_is_a_tested_loader() {
    let mut run: Vec<&str> = loaders().iter().map(Loader::variant).collect();
    run.sort_unstable();
    let compiled: Vec<&str> = MATMUL_WEIGHT_VARIANTS.iter().map(|v| v.name).collect();
    if ctx().adapter.shader_f16 && ctx().max_texture_words() > 0 {
        let mut compiled = compiled.clone();
        compiled.sort_unstable();
        assert_eq!(run, compiled);
    }
    assert!(run.iter().all(|v| compiled.contains(v)), "{run:?} against {compiled:?}");
    // The other weight readers (embedding, top-k) compile every loader but the native one.
    let others: Vec<&str> = WEIGHT_VARIANTS.iter().map(|v| v.name).collect();
    assert_eq!(others, compiled.iter().copied().filter(|&v| v != F16_NATIVE_VARIANT).collect::<Vec<_>>());
}

/// Sizes 1, primes, non-multiples of every tile (4, 16, 32, 64) and of the 32-value blocks
/// of q8_0 / q4_0 (K = 32, 33, 65, 4096 beside the odd ones), with and without bias, every
/// weight format against its stored values, kernel family and matrix-vector reduction, both
/// the M = 1 and general paths.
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
        // Past one broadcast workgroup (16 rows x 512 columns) in both directions, K off its
        // 8-value steps.
        (17, 1030, 21),
        (35, 515, 8),
    ];
    let mut rng = Rng::new(1);
    for &(m, n, k) in &shapes {
        let x = rng.vec(m * k, 1.0);
        let w = rng.vec(n * k, 1.0);
        let b = rng.vec(n, 1.0);
        let y0 = vec![0.0; m * n];
        for loader in loaders() {
            for bias in [None, Some(b.as_slice())] {
                for policy in policies_for(m) {
                    let case = dense(policy, loader, &x, &w, bias, (m, n, k), &y0);
                    case.check(&format!("matmul {m}x{n}x{k} bias={}", bias.is_some()));
                }
            }
        }
    }
}

/// The matrix-vector kernel (M = 1) over K around its 4-value groups and 64 invocations
/// (1, 3, 4, 5, 63, 64, 65, 4096 + 4) and its switch to 32-value blocks (2047, 2048, 2079),
/// and N around its rows per workgroup (1, 7, 64, 65,
/// 11008), with and without bias, writing or adding to y, every reduction and format.
#[test]
fn matvec_awkward_shapes_every_reduction_and_format() {
    let mut rng = Rng::new(5);
    let small_k = [1, 3, 4, 5, 63, 64, 65];
    let mut shapes: Vec<(usize, usize)> = [1, 7, 64, 65].iter().flat_map(|&n| small_k.map(|k| (n, k))).collect();
    shapes.extend([(1, 4100), (7, 4100), (65, 4100), (11008, 1), (11008, 5), (11008, 65)]);
    // Around the switch to 32-value blocks (K = 2048): just below, at it, and one block
    // plus 7 groups of 4 plus 3 values past it.
    shapes.extend([(9, 2047), (9, 2048), (9, 2048 + 31)]);
    for (case_no, &(n, k)) in shapes.iter().enumerate() {
        let x = rng.vec(k, 1.0);
        let w = rng.vec(n * k, 1.0);
        let b = rng.vec(n, 1.0);
        let y0 = rng.vec(n, 1.0);
        let accumulate = case_no % 2 == 1;
        for loader in loaders() {
            for bias in [None, Some(b.as_slice())] {
                for policy in policies_for(1) {
                    let case = Case { accumulate, ..dense(policy, loader, &x, &w, bias, (1, n, k), &y0) };
                    case.check(&format!("matvec 1x{n}x{k} bias={} add={accumulate}", bias.is_some()));
                }
            }
        }
    }
}

/// Weights split over several bindings, x read at an offset and y written (or added) at an
/// offset with a row stride wider than N, as a KV-cache slot is: the same as one binding.
#[test]
fn matmul_split_weights_and_offsets() {
    let (m, n, k) = (5, 203, 37);
    let mut rng = Rng::new(2);
    let x = rng.vec(m * k, 1.0);
    let w = rng.vec(n * k, 1.0);
    let b = rng.vec(n, 1.0);
    let (y_offset, y_stride) = (13, n + 9);
    let y0 = rng.vec(y_offset + m * y_stride, 1.0);
    for loader in loaders() {
        for rows_m in [1, m] {
            for policy in policies_for(rows_m) {
                for accumulate in [false, true] {
                    let case = Case {
                        x: &x[..rows_m * k],
                        // ~10 rows per chunk: 21 chunks
                        chunk_bytes: 10 * 40 * 4,
                        x_offset: 3,
                        y0: &y0,
                        y_offset,
                        y_stride,
                        accumulate,
                        ..dense(policy, loader, &x, &w, Some(&b), (rows_m, n, k), &y0)
                    };
                    case.check(&format!("split matmul m={rows_m} add={accumulate}"));
                }
            }
        }
    }
}

/// f16 weights against the unrounded f32 weights: the error is the f16 rounding of the
/// weights (relative 2^-11 per weight), stated tolerance 2e-3 x max|y|.
#[test]
fn matmul_f16_against_f32_weights() {
    let (n, k) = (64, 256);
    let mut rng = Rng::new(3);
    let w = rng.vec(n * k, 1.0);
    for m in [1, 4] {
        let x = rng.vec(m * k, 1.0);
        let want = linear(&x, &w, None, m, n, k);
        let y0 = vec![0.0; m * n];
        for policy in policies_for(m) {
            for loader in loaders().into_iter().filter(|l| l.format == WeightFormat::F16) {
                let got = dense(policy, loader, &x, &w, None, (m, n, k), &y0).run();
                assert_close(&format!("f16 vs f32 weights m={m} {loader:?} {policy:?}"), &got, &want, 2e-3);
            }
        }
    }
}

/// The real 7B shapes (release mode): q/k/v/o 4096x4096, MLP 11008x4096 and 4096x11008,
/// the 32000x4096 f16 LM head, which exceeds lavapipe's 128 MiB binding and is split, and
/// q4_0 / q8_0 at those shapes, under the context's own policy.
#[test]
fn matmul_7b_shapes() {
    let mut rng = Rng::new(4);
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
        let y0 = vec![0.0; m * n];
        let policy = ctx().policy;
        let loader = Loader { format, storage: policy.weight_storage, f16_loads: policy.f16_loads };
        dense(policy, loader, &x, &w, None, (m, n, k), &y0).check(&format!("7B matmul {m}x{n}x{k}"));
    }
}

/// One case of the bit-for-bit tests: x, w uniform in ±0.05 and a zero y0 for (m, n, k).
struct BitCase {
    shape: (usize, usize, usize),
    x: Vec<f32>,
    w: Vec<f32>,
    y0: Vec<f32>,
}

/// The cases the bit-for-bit tests compare two ways of reading at: a 7B decode shape, a block
/// of prefill rows and an odd K.
fn bit_for_bit_cases(seed: u64) -> Vec<BitCase> {
    let mut rng = Rng::new(seed);
    [(1, 4096, 4096), (19, 300, 4096), (3, 77, 301)]
        .into_iter()
        .map(|(m, n, k)| {
            let x = rng.vec(m * k, 1.0);
            let w = rng.vec(n * k, 0.05);
            BitCase { shape: (m, n, k), x, w, y0: vec![0.0; m * n] }
        })
        .collect()
}

/// Whether two results hold the same bits.
fn same_bits(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// The two f16 loaders read the same words and convert them exactly, so every family and
/// reduction gives the same bits through either: at a 7B decode shape, a block of prefill
/// rows and an odd K (where a row's stride in words is odd). Weights uniform in ±0.05 make
/// about 0.1% of them f16 subnormals, so a device that flushes those in one path only
/// (WGSL allows it; lavapipe does not) fails here rather than differing silently.
#[test]
fn native_f16_loads_match_unpacked_bit_for_bit() {
    if !ctx().adapter.shader_f16 {
        return;
    }
    for BitCase { shape: (m, n, k), x, w, y0 } in bit_for_bit_cases(6) {
        for policy in policies_for(m) {
            let run = |f16_loads| {
                let loader = Loader { format: WeightFormat::F16, storage: WeightStorage::Buffer, f16_loads };
                dense(policy, loader, &x, &w, None, (m, n, k), &y0).run()
            };
            let (native, unpack) = (run(F16Loads::Native), run(F16Loads::Unpack));
            assert!(same_bits(&native, &unpack), "{m}x{n}x{k} {policy:?}: native and unpacked f16 loads differ");
        }
    }
}

/// A texture holds the same words as a buffer, rows padded to 4 words, so every format,
/// family and reduction gives the same bits from either: at a 7B decode shape, a block of
/// prefill rows, and an odd K whose rows are padded in the texture (and split over chunks).
#[test]
fn texture_weights_match_buffers_bit_for_bit() {
    if ctx().max_texture_words() == 0 {
        return;
    }
    for BitCase { shape: (m, n, k), x, w, y0 } in bit_for_bit_cases(7) {
        for &format in WeightFormat::ALL {
            for policy in policies_for(m) {
                let run = |storage| {
                    let loader = Loader { format, storage, f16_loads: F16Loads::Unpack };
                    // 4 (q4_0) to 32 (f32) chunks.
                    let chunk_bytes = (n * k / 8) as u64;
                    Case { chunk_bytes, ..dense(policy, loader, &x, &w, None, (m, n, k), &y0) }.run()
                };
                let (texture, buffer) = (run(WeightStorage::Texture), run(WeightStorage::Buffer));
                assert!(
                    same_bits(&texture, &buffer),
                    "{m}x{n}x{k} {format:?} {policy:?}: texture and buffer weights differ"
                );
            }
        }
    }
}

/// Under a uniform input, a row whose 64 KiB binding would run past its buffer (a small
/// buffer here, not pooled) is read from storage instead, with the same result; so is a
/// row longer than the binding holds.
#[test]
fn matvec_uniform_input_falls_back_to_storage() {
    if !ctx().matvec_inputs().contains(&MatvecInput::Uniform) {
        return;
    }
    let ctx = ctx();
    let mut rng = Rng::new(8);
    for (n, k, x_offset) in [(33, 4100, 5), (9, 20000, 0)] {
        let x = rng.vec(x_offset + k, 1.0);
        let w = rng.vec(n * k, 1.0);
        let xb = ctx.upload(&x).unwrap();
        let xv = Rows { buf: &xb, offset: x_offset, rows: 1, stride: k };
        let wm = Matrix::upload(ctx, &w, n, k, WeightFormat::F16).unwrap();
        let y = ctx.zeros(n).unwrap();
        for matvec in reductions() {
            let policy = KernelPolicy { matvec, matvec_input: MatvecInput::Uniform, ..ctx.policy };
            assert!(uniform_x(ctx, &policy, xv, k).is_none(), "1x{n}x{k} would bind as a uniform");
            let mut rec = Recorder::new(ctx);
            linear_with(&mut rec, &policy, xv, &wm, None, Rows::dense(&y, 1, n), false).unwrap();
            rec.submit().unwrap();
            let want = linear(&x[x_offset..], &stored(WeightFormat::F16, &w, n, k), None, 1, n, k);
            assert_close(&format!("fallback 1x{n}x{k} {matvec:?}"), &ctx.read(&y, 0, n).unwrap(), &want, 1e-5);
        }
    }
}

/// A uniform input reads the same values in the same order as storage, so the results are
/// the same bits: rows at an offset whose binding starts below them (the alignment's slack),
/// a row of the binding's full 16384 values from an aligned offset, and rows near the end
/// of their buffer, whose binding starts earlier still.
#[test]
fn matvec_uniform_input_at_offsets_matches_storage_bit_for_bit() {
    if !ctx().matvec_inputs().contains(&MatvecInput::Uniform) {
        return;
    }
    let ctx = ctx();
    let align = (ctx.limits.min_uniform_buffer_offset_alignment as usize / 4).max(1);
    let mut rng = Rng::new(9);
    // (n, k, x_offset, values after the row)
    for (n, k, x_offset, after) in [(37, 4100, 1000, 20000), (5, 16384, 3 * align, 0), (65, 300, 40000, align)] {
        let x = rng.vec(x_offset + k + after, 1.0);
        let w = rng.vec(n * k, 1.0);
        let xb = ctx.upload(&x).unwrap();
        let xv = Rows { buf: &xb, offset: x_offset, rows: 1, stride: k };
        let wm = Matrix::upload(ctx, &w, n, k, WeightFormat::Q8_0).unwrap();
        let y = ctx.zeros(n).unwrap();
        for matvec in reductions() {
            let run = |matvec_input| {
                let policy = KernelPolicy { matvec, matvec_input, ..ctx.policy };
                let uniform = uniform_x(ctx, &policy, xv, k);
                assert_eq!(uniform.is_some(), matvec_input == MatvecInput::Uniform, "1x{n}x{k} at {x_offset}");
                let mut rec = Recorder::new(ctx);
                linear_with(&mut rec, &policy, xv, &wm, None, Rows::dense(&y, 1, n), false).unwrap();
                rec.submit().unwrap();
                ctx.read(&y, 0, n).unwrap()
            };
            let (uniform, storage): (Vec<f32>, Vec<f32>) = (run(MatvecInput::Uniform), run(MatvecInput::Storage));
            assert!(
                same_bits(&uniform, &storage),
                "1x{n}x{k} at {x_offset} {matvec:?}: uniform and storage inputs differ"
            );
            let want = linear(&x[x_offset..x_offset + k], &stored(WeightFormat::Q8_0, &w, n, k), None, 1, n, k);
            assert_close(&format!("uniform 1x{n}x{k} at {x_offset}"), &uniform, &want, 1e-5);
        }
    }
}
