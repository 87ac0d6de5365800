//! `ragdrive bench` on the default adapter (lavapipe in CI): the JSON report's fields are
//! present and sane (positive, finite; no timed assertions), the table names the adapter,
//! bad arguments are clear errors; and the RA-ICL timing on a small shape.

mod common;

use common::{ctx, ragdrive_fails, ragdrive_ok};
use ragdrive::gpu::WeightFormat;
use ragdrive::models::llama::Llama;
use ragdrive::models::var_builder::VarBuilder;
use ragdrive::pipeline::bench::llm::{ra_icl, RaIclShape};
use ragdrive::pipeline::bench::shapes::{llama_tensors, ModelShape};
use ragdrive::weights::random::RandomWeights;
use serde_json::Value;

/// `ragdrive bench --shape tiny -p 16 -n N --reps 1 --json EXTRA...`, parsed.
fn bench_json(n: &str, extra: &[&str]) -> Value {
    let args = [&["bench", "--shape", "tiny", "-p", "16", "-n", n, "--reps", "1", "--json"], extra].concat();
    serde_json::from_str(&ragdrive_ok(&args)).expect("one JSON object")
}

/// `v[path]` is a positive finite number.
fn positive(v: &Value, path: &str) -> f64 {
    let x = v.pointer(path).and_then(Value::as_f64).unwrap_or_else(|| panic!("{path} is not a number in {v}"));
    assert!(x.is_finite() && x > 0.0, "{path} = {x} is not positive and finite");
    x
}

#[test]
fn json_report_has_sane_fields() {
    let v = bench_json("4", &[]);
    assert!(!v["adapter"].as_str().unwrap().is_empty());
    assert_eq!(v["weights"].as_str().unwrap(), if ctx().adapter.f16_weights { "f16" } else { "f32" });
    assert_eq!(v["layers"], 4);
    assert_eq!(v["pp_tokens"], 16);
    assert_eq!(v["tg_tokens"], 4);
    for path in [
        "/pp_tokens_per_s",
        "/tg_tokens_per_s",
        "/load_s",
        "/load_gb_per_s",
        "/weight_bytes",
        "/loaded_weight_bytes",
        "/rss_limit_bytes",
        "/limits/copy_gb_per_s",
        "/limits/weight_read_gb_per_s",
        "/limits/fma_gflops",
        "/pp_matmul_gflops",
        "/pp_fraction_of_fma_peak",
        "/tg_weight_gb_per_s",
        "/tg_fraction_of_copy_bandwidth",
        "/tg_fraction_of_weight_reads",
    ] {
        positive(&v, path);
    }
    for path in ["/pp_stddev", "/tg_stddev"] {
        assert_eq!(v.pointer(path).and_then(Value::as_f64), Some(0.0), "{path}: one run has no spread");
    }
    assert!(v["loaded_weight_bytes"].as_u64() > v["weight_bytes"].as_u64(), "the norms are loaded too");
    if cfg!(target_os = "linux") {
        positive(&v, "/peak_rss_bytes");
        let loaded = positive(&v, "/load_peak_rss_bytes");
        assert!(loaded <= positive(&v, "/peak_rss_bytes"), "a peak never falls");
        positive(&v, "/load_rss_fraction_of_limit");
    }
    assert!(v["tower"].is_null() && v["topk"].is_null() && v["ra_icl"].is_null(), "only the asked-for tests");
}

#[test]
fn tower_topk_and_f32_weights() {
    let v = bench_json("0", &["--tower", "--topk", "300", "--weights", "f32"]);
    assert_eq!(v["weights"], "f32");
    assert!(v["tg_tokens_per_s"].is_null(), "-n 0 skips decode");
    positive(&v, "/pp_tokens_per_s");
    positive(&v, "/tower/clips_per_s/median");
    assert_eq!(v["tower"]["frames"], 8);
    assert_eq!(v["tower"]["image_size"], 64);
    positive(&v, "/topk/queries_per_s/median");
    positive(&v, "/topk/gb_per_s");
    assert_eq!(v["topk"]["rows"], 300);
    assert_eq!(v["topk"]["dim"], 1024);
    assert_eq!(v["topk"]["format"], if ctx().adapter.f16_weights { "f16" } else { "f32" });
}

/// A model directory: the bundled demo model, its decoder and its video tower.
#[test]
fn model_directory_with_its_tower() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/model");
    let out = ragdrive_ok(&["bench", "--model", dir, "-p", "8", "-n", "2", "--reps", "1", "--tower", "--json"]);
    let v: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["model"], dir);
    assert_eq!((v["layers"].as_u64(), v["hidden_size"].as_u64()), (Some(4), Some(256)));
    positive(&v, "/pp_tokens_per_s");
    positive(&v, "/tg_tokens_per_s");
    positive(&v, "/load_gb_per_s");
    assert_eq!((v["tower"]["layers"].as_u64(), v["tower"]["image_size"].as_u64()), (Some(3), Some(64)));
    positive(&v, "/tower/clips_per_s/median");
}

#[test]
fn table_names_the_adapter_and_tests() {
    let out = ragdrive_ok(&["bench", "--shape", "tiny", "-p", "8", "-n", "2", "--reps", "1"]);
    assert!(out.contains(&ctx().adapter.name), "{out}");
    for needle in ["| pp8 |", "| tg2 |", "FMA peak", "buffer copy", "peak RSS", "load limit"] {
        assert!(out.contains(needle), "`{needle}` missing from\n{out}");
    }
}

#[test]
fn bad_arguments_are_clear_errors() {
    let err = ragdrive_fails(&["bench", "--shape", "tiny", "-p", "2000", "-n", "1", "--reps", "1"]);
    assert!(err.contains("-p 2000") && err.contains("1024"), "{err}");
    let err = ragdrive_fails(&["bench", "--shape", "13b"]);
    assert!(err.contains("13b") && err.contains("7b-2l"), "{err}");
    let err = ragdrive_fails(&["bench", "--reps", "0"]);
    assert!(err.contains("--reps"), "{err}");
    let err = ragdrive_fails(&["bench", "--layers", "0"]);
    assert!(err.contains("--layers"), "{err}");
    let err = ragdrive_fails(&["bench", "--shape", "tiny", "--topk", "1", "-p", "0", "-n", "0", "--reps", "1"]);
    assert!(err.contains("--topk 1"), "{err}");
    let err = ragdrive_fails(&["bench", "--model", "/nonexistent/model", "--shape", "tiny"]);
    assert!(err.contains("--shape"), "--model and --shape conflict: {err}");
    let err = ragdrive_fails(&["bench", "--model", "/nonexistent/model", "--reps", "1"]);
    assert!(err.contains("/nonexistent/model"), "{err}");
}

/// A random model is its loader's model: the tensor list is exactly what `Llama::load`
/// reads, a missing tensor is named, and an RA-ICL query of a small shape runs.
#[test]
fn random_model_and_ra_icl() {
    let ctx = ctx();
    let cfg = ModelShape::Tiny.llama(Some(2));
    let mut tensors = llama_tensors(&cfg);
    let weights = RandomWeights::new(tensors.clone(), 7).unwrap();
    let model = Llama::load(&VarBuilder::random(ctx, &weights, WeightFormat::F32), cfg.clone()).unwrap();
    let a = weights.f32("model.layers.1.mlp.up_proj.weight", &[704, 256]).unwrap();
    let b =
        RandomWeights::new(tensors.clone(), 7).unwrap().f32("model.layers.1.mlp.up_proj.weight", &[704, 256]).unwrap();
    assert_eq!(a, b, "random weights are deterministic");
    let bound = (3.0f32 / 256.0).sqrt();
    assert!(a.iter().all(|x| x.abs() <= bound), "matrices are scaled by fan-in");
    let shape =
        RaIclShape { videos: 2, rows_per_video: 3, text_tokens: 10, turns: 2, question_tokens: 2, answer_tokens: 3 };
    let t = ra_icl(ctx, &model, shape, 1).unwrap();
    assert!(t.prefill_s > 0.0 && t.answers_s > 0.0 && t.prefill_tokens_per_s.is_finite());
    assert_eq!(shape.positions(), 2 * 3 + 10 + 2 * (2 + 3));
    tensors.retain(|(name, _)| name != "model.norm.weight");
    let weights = RandomWeights::new(tensors, 7).unwrap();
    let err = Llama::load(&VarBuilder::random(ctx, &weights, WeightFormat::F32), cfg).err().unwrap();
    assert!(format!("{err:#}").contains("model.norm.weight"), "{err:#}");
}
