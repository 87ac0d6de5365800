//! Quantised decoders (`--weights q8_0 | q4_0`) against the f16 decoder of the same
//! checkpoint: greedy tokens on the LLM fixtures' 24-token runs, and teacher-forced top-1
//! agreement over the f16 greedy continuation of the fixtures and of the bundled demo's
//! RA-ICL prompts (docs/checkpoints.md records the measured numbers). Plus the formats'
//! refusals where weights become a memory's keys or a database's storage.

mod common;
use common::{ctx, fixture, ragdrive_fails, scratch};

use std::path::{Path, PathBuf};

use ragdrive::gpu::WeightFormat;
use ragdrive::models::llama::{LanguageModel, Llama, Sampling, Segment, Session};
use ragdrive::models::multimodal::{segments, LoadOptions, MultimodalModel};
use ragdrive::models::video_features::VideoTokenBudget;
use ragdrive::pipeline::open::{Pipeline, PipelineOptions};
use ragdrive::pipeline::sources::MemorySources;
use ragdrive::pipeline::{Options, Query, Timings};
use ragdrive::progress::Silent;
use ragdrive::weights::WeightStore;

/// The LLM fixtures with distinct weights (the name variants share f32-gqa's).
const LLMS: [&str; 3] = ["f32-gqa", "bf16-tied", "f16"];

fn prompt_ids(dir: &Path) -> Vec<u32> {
    let store = WeightStore::open_files(&[dir.join("reference.safetensors")]).unwrap();
    store.ints("ids").unwrap().0.iter().map(|&x| x as u32).collect()
}

fn argmax(row: &[f32]) -> u32 {
    let mut best = 0;
    for (i, v) in row.iter().enumerate() {
        if *v > row[best] {
            best = i;
        }
    }
    best as u32
}

/// `n` greedy tokens after `prompt`, stopping after one of `stop`.
fn greedy(model: &Llama, prompt: &[Segment], n: usize, stop: &[u32]) -> Vec<u32> {
    let mut s = Session::new(ctx(), model, model.cfg.max_position_embeddings, Sampling::default()).unwrap();
    s.prefill(prompt).unwrap();
    s.generate(n, stop, &|_| false, &mut |_| {}).unwrap()
}

/// The top-1 prediction at each token of `continuation`, fed after `prompt` (teacher forcing).
fn teacher_forced(model: &Llama, prompt: &[Segment], continuation: &[u32]) -> Vec<u32> {
    let mut s = Session::new(ctx(), model, model.cfg.max_position_embeddings, Sampling::default()).unwrap();
    s.prefill(prompt).unwrap();
    // The prompt's last position predicts the first token, each fed token the next.
    let mut rows = s.logits(1).unwrap();
    let fed = &continuation[..continuation.len() - 1];
    if !fed.is_empty() {
        s.prefill(&[Segment::Tokens(fed)]).unwrap();
        rows.extend(s.logits(fed.len()).unwrap());
    }
    rows.chunks(model.cfg.vocab_size).map(argmax).collect()
}

fn agreement(a: &[u32], b: &[u32]) -> (usize, usize) {
    assert_eq!(a.len(), b.len());
    (a.iter().zip(b).filter(|(x, y)| x == y).count(), a.len())
}

/// q8_0 decodes the fixtures' 24 greedy tokens exactly as f16 does; q4_0's teacher-forced
/// top-1 agreement with f16 over them (72 predictions) is measured and bounded.
#[test]
fn llm_fixtures_q8_0_greedy_equals_f16_and_q4_0_agreement() {
    let (mut same, mut total) = (0, 0);
    for name in LLMS {
        let dir = fixture(&format!("llama/{name}"));
        let ids = prompt_ids(&dir);
        let prompt = [Segment::Tokens(&ids)];
        let load = |format| LanguageModel::open(ctx(), &dir, format, &Silent).unwrap();
        let f16 = greedy(&load(WeightFormat::F16).model, &prompt, 24, &[]);
        assert_eq!(f16.len(), 24);
        let q8 = greedy(&load(WeightFormat::Q8_0).model, &prompt, 24, &[]);
        assert_eq!(q8, f16, "{name}: q8_0 greedy tokens");
        let q4 = teacher_forced(&load(WeightFormat::Q4_0).model, &prompt, &f16);
        let (s, t) = agreement(&q4, &f16);
        eprintln!("{name}: q4_0 top-1 agreement with f16 {s}/{t}");
        same += s;
        total += t;
    }
    let rate = same as f64 / total as f64;
    eprintln!("q4_0 top-1 agreement over the fixtures: {same}/{total} = {rate:.3}");
    assert!(rate >= Q4_FIXTURE_AGREEMENT, "q4_0 agreement {rate:.3} below {Q4_FIXTURE_AGREEMENT}");
}

/// Measured 55/72 = 0.764 on lavapipe (docs/checkpoints.md). The fixtures' random weights
/// give nearly flat logits (gaps between the top two often below q4_0's error of about
/// d / 2 per weight), so q4_0 flips about a quarter of them; q8_0 flips none. The bound
/// leaves four flips of room for another adapter's summation order.
const Q4_FIXTURE_AGREEMENT: f64 = 0.70;

fn assets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets")
}

/// The bundled demo's RA-ICL prompts (first turn) in f16: each clip's greedy answer, then
/// q8_0's and q4_0's teacher-forced top-1 agreement with it.
#[test]
fn demo_prompts_top1_agreement() {
    let a = assets();
    let options = PipelineOptions {
        memory: Some(a.join("memory")),
        sources: MemorySources { model: Some(a.join("model")), ..Default::default() },
        weights: Some(WeightFormat::F16),
        run: Options { k: 2, ..Default::default() },
        ..Default::default()
    };
    let pipeline = Pipeline::open(ctx(), options, &Silent).unwrap();
    let scheduler = pipeline.scheduler(ctx()).unwrap();
    let quantised: Vec<(WeightFormat, MultimodalModel)> = [WeightFormat::Q8_0, WeightFormat::Q4_0]
        .into_iter()
        .map(|format| {
            let load = LoadOptions {
                decoder: format,
                tower: WeightFormat::F16,
                budget: VideoTokenBudget::default(),
                progress: &Silent,
            };
            (format, MultimodalModel::open(ctx(), &a.join("model"), None, &load).unwrap())
        })
        .collect();
    let eos = pipeline.model.lm.eos_ids.clone();
    let mut counts = vec![(0, 0); quantised.len()];
    for domain in ["suburb", "city-night"] {
        let clips = ragdrive_data::manifest::read_manifest(&a.join(format!("clips/{domain}/manifest.jsonl"))).unwrap();
        for clip in clips.iter().take(DEMO_CLIPS) {
            let query = Query::from_clip(&pipeline.model, clip).unwrap();
            let prepared = scheduler.prepare(&query, &mut Timings::default()).unwrap();
            let prompt = segments(&prepared.parts, &prepared.videos).unwrap();
            let f16 = greedy(&pipeline.model.lm.model, &prompt, 40, &eos);
            for ((format, model), count) in quantised.iter().zip(&mut counts) {
                let (s, t) = agreement(&teacher_forced(&model.lm.model, &prompt, &f16), &f16);
                eprintln!("{} {format:?}: {s}/{t}", clip.id);
                count.0 += s;
                count.1 += t;
            }
        }
    }
    for ((format, _), (s, t)) in quantised.iter().zip(&counts) {
        let rate = *s as f64 / *t as f64;
        eprintln!("demo {format:?} top-1 agreement with f16: {s}/{t} = {rate:.4}");
        let bound = if *format == WeightFormat::Q8_0 { 0.99 } else { 0.90 };
        assert!(rate >= bound, "{format:?}: top-1 agreement {rate:.4} below {bound}");
    }
}

/// Clips per domain the test runs (each costs three RA-ICL prefills, about 20 s on
/// lavapipe); docs/checkpoints.md's numbers are from all 8 of each domain.
const DEMO_CLIPS: usize = 1;

/// Memories are built with an f32 or f16 tower: quantisation would shift every key.
#[test]
fn memory_build_refuses_quantised_towers() {
    let a = assets();
    let out = scratch("quant-memory").join("mem");
    for weights in ["q8_0", "q4_0"] {
        let err = ragdrive_fails(&[
            "memory",
            "build",
            "--model",
            a.join("model").to_str().unwrap(),
            "--retriever",
            a.join("retriever").to_str().unwrap(),
            "--data",
            a.join("memory-train.jsonl").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--weights",
            weights,
        ]);
        assert!(err.contains(&format!("--weights {weights}")) && err.contains("f32 or f16"), "{err}");
        assert!(!out.exists(), "a refused build writes nothing");
    }
}

/// The top-k database stays f32 / f16, asked for by `--weights` or its older name
/// `--storage`.
#[test]
fn topk_refuses_quantised_formats() {
    let dir = scratch("quant-topk");
    let (db, q) = (dir.join("db.safetensors"), dir.join("q.safetensors"));
    ragdrive::weights::write_f32_tensors(&db, &[("db", vec![2, 3], &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0])]).unwrap();
    ragdrive::weights::write_f32_tensors(&q, &[("queries", vec![1, 3], &[1.0, 0.0, 0.0])]).unwrap();
    for flag in ["--weights", "--storage"] {
        let err = ragdrive_fails(&[
            "probe",
            "topk",
            "--db",
            db.to_str().unwrap(),
            "--queries",
            q.to_str().unwrap(),
            "-k",
            "1",
            flag,
            "q8_0",
        ]);
        assert!(err.contains("--weights q8_0") && err.contains("f32 or f16"), "{flag}: {err}");
    }
}
