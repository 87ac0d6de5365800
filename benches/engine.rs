//! Engine microbenchmarks (`cargo bench --bench engine [-- FILTER]`): every GPU figure is
//! printed beside the same work done by a multi-threaded CPU loop in the same run, and the
//! ratio. Sections: matmul, matvec (the one-row reductions, alternating), bandwidth, topk, decode, attention (per-query vs query-tiled
//! kernel, same run; `RAGDRIVE_BENCH_CASES=<substring>` keeps the attention cases whose name
//! contains it, `RAGDRIVE_BENCH_TILED_ONLY=1` skips the slow per-query kernel, shown as NaN).

use std::time::Instant;

use ragdrive::gpu::policy::X_UNIFORM_BYTES;
use ragdrive::gpu::{
    F16Loads, GpuContext, KernelPolicy, MatvecInput, MatvecReduction, Recorder, WeightFormat, WeightStorage,
};
use ragdrive::kernels::attention::{attention_with, Attention, AttentionKernel, Strided};
use ragdrive::kernels::elementwise::{add, silu_mul_rows};
use ragdrive::kernels::matmul::{linear, linear_with, uniform_x};
use ragdrive::kernels::norm::rms_norm;
use ragdrive::kernels::topk::topk;
use ragdrive::kernels::{Matrix, Rows, Span};

mod cpu;
mod probe;

/// Median seconds of `reps` runs of `f` after one warm-up.
fn time(reps: usize, mut f: impl FnMut()) -> f64 {
    f();
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(|a, b| a.partial_cmp(b).unwrap());
    t[t.len() / 2]
}

fn rand_vec(n: usize, seed: u64) -> Vec<f32> {
    let mut s = seed | 1;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            ((s >> 40) as f32 / (1u64 << 24) as f32) - 0.5
        })
        .collect()
}

fn bench_matmul(ctx: &GpuContext) {
    println!(
        "\n## matmul  Y = X W^T  (GFLOPS; CPU = {} threads, f32 weights; f16 loads {:?})",
        cpu::threads(),
        ctx.policy.f16_loads
    );
    let cases = [
        ("tiny prefill", 40, 60, 60),
        ("tiny decode", 1, 400, 60),
        ("7B decode q/k/v/o", 1, 4096, 4096),
        ("7B decode MLP up", 1, 11008, 4096),
        ("7B prefill q/k/v/o", 512, 4096, 4096),
    ];
    for (name, m, n, k) in cases {
        let x = rand_vec(m * k, 1);
        let w = rand_vec(n * k, 2);
        let flops = 2.0 * (m * n * k) as f64;
        let reps = if flops > 1e10 { 2 } else { 5 };
        let cpu_s = time(reps, || {
            std::hint::black_box(cpu::linear(&x, &w, m, n, k));
        });
        for format in [WeightFormat::F32, WeightFormat::F16] {
            let wm = Matrix::upload(ctx, &w, n, k, format).unwrap();
            // Pooled, as the engine's activations are (the decode rows bind it as a uniform
            // under a uniform policy).
            let xb = ctx.scratch(m * k).unwrap();
            ctx.write(&xb, 0, &x).unwrap();
            let y = ctx.scratch(m * n).unwrap();
            let gpu_s = time(reps, || {
                let mut rec = Recorder::new(ctx);
                linear(&mut rec, Rows::dense(&xb, m, k), &wm, None, Rows::dense(&y, m, n)).unwrap();
                rec.submit().unwrap();
                ctx.wait().unwrap();
            });
            let weight_gbs = wm.bytes() as f64 / gpu_s / 1e9;
            println!(
                "{name:>20} {m}x{n}x{k} {format:?}: GPU {:8.2} GFLOPS ({weight_gbs:6.2} GB/s of weights) | CPU {:8.2} GFLOPS | ratio {:5.2}",
                flops / gpu_s / 1e9,
                flops / cpu_s / 1e9,
                cpu_s / gpu_s
            );
        }
    }
}

/// What the matrix-vector benchmark alternates for `format`: each weight storage the
/// adapter takes, each input binding (storage, and uniform where the adapter allows 64 KiB
/// ones), each reduction it offers and, for f16 weights in buffers on an adapter with
/// shader-f16, both f16 loads; as (name, policy, storage).
fn matvec_choices(ctx: &GpuContext, format: WeightFormat) -> Vec<(String, KernelPolicy, WeightStorage)> {
    let storages = ctx.weight_storages();
    let mut reductions = vec![("tree", MatvecReduction::Tree)];
    if ctx.adapter.subgroup {
        reductions.insert(0, ("subgroup", MatvecReduction::Subgroup));
    }
    let inputs: Vec<(&str, MatvecInput)> = ctx
        .matvec_inputs()
        .into_iter()
        .map(|input| (if input == MatvecInput::Uniform { "x uniform" } else { "x storage" }, input))
        .collect();
    let mut choices = Vec::new();
    for &storage in &storages {
        let loads = if format == WeightFormat::F16 && ctx.adapter.shader_f16 && storage == WeightStorage::Buffer {
            vec![(" native", F16Loads::Native), (" unpack", F16Loads::Unpack)]
        } else {
            vec![("", F16Loads::Unpack)]
        };
        for (input, matvec_input) in &inputs {
            for (reduction, matvec) in &reductions {
                for (load, f16_loads) in &loads {
                    let policy = KernelPolicy {
                        matvec: *matvec,
                        matvec_input: *matvec_input,
                        f16_loads: *f16_loads,
                        ..ctx.policy
                    };
                    choices.push((format!("{} {input} {reduction}{load}", storage.name()), policy, storage));
                }
            }
        }
    }
    choices
}

/// The one-row (decode) matmul from each weight storage, under each matrix-vector
/// reduction the adapter offers (and both f16 loads where it has shader-f16), the choices
/// alternating over rounds in one run: medians of GB/s of weights read, beside the GPU copy
/// bandwidth.
fn bench_matvec(ctx: &GpuContext) {
    let copy_gbs = probe::gpu_copy_gbs(ctx);
    println!("\n## matvec 1xNxK (GB/s of weights; medians of 5 alternating rounds; copy bandwidth {copy_gbs:.2} GB/s)");
    for (n, k) in [(4096, 4096), (11008, 4096)] {
        for format in [WeightFormat::F16, WeightFormat::Q8_0, WeightFormat::Q4_0, WeightFormat::F32] {
            let choices = matvec_choices(ctx, format);
            let w = rand_vec(n * k, 2);
            let matrices: Vec<(WeightStorage, Matrix)> = ctx
                .weight_storages()
                .into_iter()
                .map(|storage| {
                    (storage, Matrix::upload_split(ctx, &w, n, k, format, storage, ctx.max_binding_bytes()).unwrap())
                })
                .collect();
            let matrix = |storage| &matrices.iter().find(|(s, _)| *s == storage).expect("uploaded").1;
            // Room for a uniform binding whatever the context's own policy (pooled buffers
            // have it only under a uniform one), so that the uniform choices run uniform.
            let xb = ctx.scratch(k.max(X_UNIFORM_BYTES as usize / 4)).unwrap();
            ctx.write(&xb, 0, &rand_vec(k, 1)).unwrap();
            let y = ctx.scratch(n).unwrap();
            let mut gbs = vec![Vec::new(); choices.len()];
            for _ in 0..5 {
                for (i, (_, policy, storage)) in choices.iter().enumerate() {
                    let wm = matrix(*storage);
                    let uniform = policy.matvec_input == MatvecInput::Uniform;
                    assert_eq!(uniform_x(ctx, policy, Rows::dense(&xb, 1, k), k).is_some(), uniform, "{:?}", policy);
                    let s = time(3, || {
                        let mut rec = Recorder::new(ctx);
                        linear_with(&mut rec, policy, Rows::dense(&xb, 1, k), wm, None, Rows::dense(&y, 1, n), false)
                            .unwrap();
                        rec.submit().unwrap();
                        ctx.wait().unwrap();
                    });
                    gbs[i].push(wm.bytes() as f64 / s / 1e9);
                }
            }
            let row: Vec<String> = choices
                .iter()
                .zip(&mut gbs)
                .map(|((name, _, _), g)| {
                    g.sort_by(f64::total_cmp);
                    format!("{name} {:6.2} ({:4.2}x copy)", g[g.len() / 2], g[g.len() / 2] / copy_gbs)
                })
                .collect();
            println!("1x{n}x{k} {format:?}: {}", row.join(" | "));
        }
    }
}

fn bench_bandwidth(ctx: &GpuContext) {
    println!("\n## bandwidth-bound kernels (GB/s of bytes read + written)");
    let n = 16 << 20;
    let a = rand_vec(n, 3);
    let b = rand_vec(n, 4);
    let (ab, bb, out) = (ctx.upload(&a).unwrap(), ctx.upload(&b).unwrap(), ctx.scratch(n).unwrap());
    let rows = n / 4096;
    let gamma = ctx.upload(&vec![1.0f32; 4096]).unwrap();
    let gate_up = ctx.upload(&[a.as_slice(), b.as_slice()].concat()).unwrap();
    type Gpu<'a> = Box<dyn Fn(&mut Recorder) + 'a>;
    type Cpu<'a> = Box<dyn Fn() + 'a>;
    // (name, bytes read + written per value, GPU dispatch, CPU baseline)
    let kernels: Vec<(&str, f64, Gpu, Cpu)> = vec![
        (
            "add",
            12.0,
            Box::new(|r: &mut Recorder| add(r, n, Span::of(&ab), Span::of(&bb), Span::of(&out)).unwrap()),
            Box::new(|| {
                std::hint::black_box(cpu::add(&a, &b));
            }),
        ),
        (
            "silu_mul",
            12.0,
            // rows of [gate | up] as the decoder's stacked projection writes them
            Box::new(|r: &mut Recorder| {
                silu_mul_rows(r, Rows::dense(&gate_up, rows, 2 * 4096), 4096, Rows::dense(&out, rows, 4096)).unwrap()
            }),
            Box::new(|| {
                std::hint::black_box(cpu::silu_mul(&a, &b));
            }),
        ),
        (
            "rms_norm 4096",
            8.0,
            Box::new(|r: &mut Recorder| rms_norm(r, Rows::dense(&ab, rows, 4096), 4096, &gamma, 1e-5, &out).unwrap()),
            Box::new(|| {
                std::hint::black_box(cpu::rms_norm(&a, 4096));
            }),
        ),
    ];
    for (name, bytes_per, gpu, cpu_f) in kernels {
        let bytes = bytes_per * n as f64;
        let g = time(5, || {
            let mut rec = Recorder::new(ctx);
            gpu(&mut rec);
            rec.submit().unwrap();
            ctx.wait().unwrap();
        });
        let c = time(5, &cpu_f);
        println!(
            "{name:>14} {n} values: GPU {:7.2} GB/s | CPU {:7.2} GB/s | ratio {:5.2}",
            bytes / g / 1e9,
            bytes / c / 1e9,
            c / g
        );
    }
}

fn bench_topk(ctx: &GpuContext) {
    println!("\n## cosine top-2 over N x 1024 (queries/s; effective GB/s of embeddings scanned)");
    let dim = 1024;
    for (n, format) in [(100_000, WeightFormat::F32), (100_000, WeightFormat::F16), (1_000_000, WeightFormat::F16)] {
        let db = cpu::normalised(rand_vec(n * dim, 5), dim);
        let q = cpu::normalised(rand_vec(4 * dim, 6), dim);
        let m = Matrix::upload(ctx, &db, n, dim, format).unwrap();
        let g = time(3, || {
            std::hint::black_box(topk(ctx, &m, &q, 2, &[]).unwrap());
        });
        let c = time(3, || {
            std::hint::black_box(cpu::topk(&db, &q, dim, 2));
        });
        let qn = 4.0;
        println!(
            "{n:>8} x {dim} {format:?}: GPU {:8.1} q/s ({:6.2} GB/s, {} chunks) | CPU f32 {:8.1} q/s | ratio {:5.2}",
            qn / g,
            m.bytes() as f64 / g / 1e9,
            m.chunks.len(),
            qn / c,
            c / g
        );
    }
}

fn bench_decode(ctx: &GpuContext) {
    println!("\n## LLaMA decode (tokens/s) vs the memory-bandwidth bound");
    let copy_gbs = probe::gpu_copy_gbs(ctx);
    println!("measured GPU buffer copy bandwidth: {copy_gbs:.2} GB/s");
    for dir in ["fixtures/llama/f32-gqa", "fixtures/llama/f16"] {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(dir);
        let lm =
            ragdrive::models::llama::LanguageModel::open(ctx, &path, WeightFormat::F16, &ragdrive::progress::Silent)
                .unwrap();
        let tps = probe::decode_tokens_per_s(ctx, &lm.model, 32);
        let bound = copy_gbs * 1e9 / lm.model.weight_bytes() as f64;
        println!("{dir:>28}: {tps:8.1} tokens/s | bandwidth bound {bound:10.1} tokens/s | ratio {:5.3}", tps / bound);
    }
    // One 7B-shaped layer with random f16 weights, scaled to 32 layers + the LM head.
    let layer = probe::seven_b_layer_decode_seconds(ctx);
    let head = probe::seven_b_head_decode_seconds(ctx);
    let per_token = 32.0 * layer + head;
    let bytes = 32.0 * 2.0 * (4.0 * 4096.0 * 4096.0 + 3.0 * 11008.0 * 4096.0) + 2.0 * 32000.0 * 4096.0;
    let bound = copy_gbs * 1e9 / bytes;
    println!(
        "7B-shaped (1 layer {:.1} ms x 32 + head {:.1} ms): {:6.3} tokens/s | bandwidth bound {bound:6.3} tokens/s | ratio {:5.3}",
        layer * 1e3,
        head * 1e3,
        1.0 / per_token,
        (1.0 / per_token) / bound
    );
}

/// Median of `reps` timed runs after one warm-up, but a single timed run after the warm-up
/// when the warm-up exceeds `budget_s` (the per-query kernel at 7B shapes takes many
/// seconds on lavapipe). The warm-up also compiles the pipeline, which can take seconds.
fn time_budget(reps: usize, budget_s: f64, mut f: impl FnMut()) -> f64 {
    let s = Instant::now();
    f();
    if s.elapsed().as_secs_f64() > budget_s {
        let s = Instant::now();
        f();
        return s.elapsed().as_secs_f64();
    }
    time(reps, f)
}

fn bench_attention(ctx: &GpuContext) {
    println!("\n## attention (GFLOPS: 4 x head_dim per query-key pair seen; per-query = old kernel, tiled = new)");
    // (name, n_q, n_kv, heads, kv_heads, head_dim, batches, causal pos0)
    type Case = (&'static str, usize, usize, usize, usize, usize, usize, Option<usize>);
    let cases: [Case; 9] = [
        ("tiny prefill 1400", 1400, 1400, 4, 4, 16, 1, Some(0)),
        ("7B prefill 512", 512, 512, 32, 32, 128, 1, Some(0)),
        ("tiny chunk 200 after 1200", 200, 1400, 4, 4, 16, 1, Some(1200)),
        ("tiny decode at 1400", 1, 1400, 4, 4, 16, 1, Some(1399)),
        ("tiny 4 queries at 1400", 4, 1400, 4, 4, 16, 1, Some(1396)),
        ("tiny 8 queries at 1400", 8, 1400, 4, 4, 16, 1, Some(1392)),
        ("tiny 16 queries at 1400", 16, 1400, 4, 4, 16, 1, Some(1384)),
        ("CLIP ViT-L 8 frames x 257", 257, 257, 16, 16, 64, 8, None),
        ("temporal 8 frames x 257", 8, 8, 16, 16, 64, 257, None),
    ];
    let only = std::env::var("RAGDRIVE_BENCH_CASES").unwrap_or_default();
    let tiled_only = std::env::var("RAGDRIVE_BENCH_TILED_ONLY").is_ok();
    for (name, n_q, n_kv, heads, kv_heads, d, batches, causal) in cases {
        if !name.contains(only.as_str()) {
            continue;
        }
        let (qw, kw) = (heads * d, kv_heads * d);
        let q = ctx.upload(&rand_vec(batches * n_q * qw, 7)).unwrap();
        let k = ctx.upload(&rand_vec(batches * n_kv * kw, 8)).unwrap();
        let v = ctx.upload(&rand_vec(batches * n_kv * kw, 9)).unwrap();
        let out = ctx.scratch(batches * n_q * qw).unwrap();
        let a = Attention {
            q: Strided { buf: &q, offset: 0, seq_stride: qw, batch_stride: n_q * qw },
            k: Strided { buf: &k, offset: 0, seq_stride: kw, batch_stride: n_kv * kw },
            v: Strided { buf: &v, offset: 0, seq_stride: kw, batch_stride: n_kv * kw },
            out: Strided { buf: &out, offset: 0, seq_stride: qw, batch_stride: n_q * qw },
            n_q,
            n_kv,
            heads,
            kv_heads,
            head_dim: d,
            batches,
            causal,
            scale: 1.0 / (d as f32).sqrt(),
        };
        let pairs: usize = (0..n_q).map(|t| causal.map_or(n_kv, |p0| (p0 + t + 1).min(n_kv))).sum();
        let flops = 4.0 * (pairs * d * heads * batches) as f64;
        let mut secs = Vec::new();
        for kernel in [AttentionKernel::PerQuery, AttentionKernel::QueryTiled] {
            if tiled_only && kernel == AttentionKernel::PerQuery {
                secs.push(f64::NAN);
                continue;
            }
            secs.push(time_budget(3, 3.0, || {
                let mut rec = Recorder::new(ctx);
                attention_with(&mut rec, &a, kernel).unwrap();
                rec.submit().unwrap();
                ctx.wait().unwrap();
            }));
        }
        println!(
            "{name:>28} q{n_q} kv{n_kv} h{heads}x{d} b{batches}: per-query {:8.3} GFLOPS ({:9.2} ms) | tiled {:8.3} GFLOPS ({:9.2} ms) | speed-up {:6.2}",
            flops / secs[0] / 1e9,
            secs[0] * 1e3,
            flops / secs[1] / 1e9,
            secs[1] * 1e3,
            secs[0] / secs[1]
        );
    }
}

fn main() {
    let filter: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with('-')).collect();
    let run = |name: &str| filter.is_empty() || filter.iter().any(|f| name.contains(f.as_str()));
    let ctx = GpuContext::new(None).expect("a GPU adapter (lavapipe: apt-get install mesa-vulkan-drivers)");
    println!("# ragdrive engine benchmarks on {}", ctx.describe());
    if run("matmul") {
        bench_matmul(&ctx);
    }
    if run("matvec") {
        bench_matvec(&ctx);
    }
    if run("bandwidth") {
        bench_bandwidth(&ctx);
    }
    if run("topk") {
        bench_topk(&ctx);
    }
    if run("decode") {
        bench_decode(&ctx);
    }
    if run("attention") {
        bench_attention(&ctx);
    }
}
