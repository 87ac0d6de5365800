//! `ragdrive retriever embed | train` and `ragdrive probe topk`, run as the built binary,
//! and the top-k probe of the engine API: embed round trip, top-k against a CPU reference,
//! and small training runs (determinism, the memory and file sources agreeing, the
//! held-out loss going down, errors).

mod common;
use common::{ctx, fixture, scratch};

use std::path::{Path, PathBuf};

use ragdrive::gpu::WeightFormat;
use ragdrive::models::retriever::train::data::TrainingSet;
use ragdrive::models::retriever::RetrieverParams;
use ragdrive::pipeline::probes::topk;
use ragdrive::weights::{write_f32_tensors, WeightStore};
use ragdrive_core::rng::SplitMix64;

/// Runs `ragdrive ARGS...`; the error is its stderr.
fn ragdrive(args: &[&str]) -> Result<(), String> {
    let out = common::ragdrive(args);
    if out.status.success() {
        Ok(())
    } else {
        Err(String::from_utf8_lossy(&out.stderr).into_owned())
    }
}

/// Runs `ragdrive retriever ARGS...`.
fn run_cli(args: &[&str]) -> Result<(), String> {
    ragdrive(&[&["retriever"], args].concat())
}

#[test]
fn embed_command_writes_the_reference_embedding() {
    let dir = scratch("embed");
    let out = dir.join("emb.safetensors");
    let input = fixture("retriever/tiny").join("reference.safetensors");
    run_cli(&[
        "embed",
        "--retriever",
        fixture("retriever/tiny").to_str().unwrap(),
        "--input",
        input.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ])
    .unwrap();
    let got = WeightStore::open_files(&[out]).unwrap().f32("embedding", &[37, 12]).unwrap();
    let want = WeightStore::open_files(&[input]).unwrap().f32("embedding", &[37, 12]).unwrap();
    let worst = got.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(worst < 1e-4, "max |diff| {worst}");
}

#[test]
fn embed_command_rejects_wrong_width() {
    let dir = scratch("embed-width");
    let input = dir.join("in.safetensors");
    write_f32_tensors(&input, &[("input", vec![2, 40], &[0.5; 80])]).unwrap();
    let err = run_cli(&[
        "embed",
        "--retriever",
        fixture("retriever/tiny").to_str().unwrap(),
        "--input",
        input.to_str().unwrap(),
        "--out",
        dir.join("o").to_str().unwrap(),
    ])
    .unwrap_err();
    assert!(err.contains("40 columns"), "{err}");
}

fn random_rows(rng: &mut SplitMix64, rows: usize, cols: usize) -> Vec<f32> {
    (0..rows * cols).map(|_| (rng.uniform() * 2.0 - 1.0) as f32).collect()
}

/// Exact top-k in f64 over unit rows, ties to the lower index.
fn cpu_topk(db: &[f32], queries: &[f32], dim: usize, k: usize) -> Vec<Vec<usize>> {
    let unit = |v: &[f32]| {
        let n = v.iter().map(|&x| x as f64 * x as f64).sum::<f64>().sqrt();
        v.iter().map(|&x| x as f64 / n).collect::<Vec<f64>>()
    };
    let rows: Vec<Vec<f64>> = db.chunks(dim).map(unit).collect();
    queries
        .chunks(dim)
        .map(|q| {
            let q = unit(q);
            let mut scored: Vec<(f64, usize)> =
                rows.iter().enumerate().map(|(i, r)| (r.iter().zip(&q).map(|(a, b)| a * b).sum(), i)).collect();
            scored.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
            scored[..k].iter().map(|s| s.1).collect()
        })
        .collect()
}

#[test]
fn probe_topk_matches_cpu_reference_in_f32_and_f16() {
    let dir = scratch("topk");
    let mut rng = SplitMix64::new(7);
    let (n, q, dim, k) = (3001, 5, 67, 4);
    let db = random_rows(&mut rng, n, dim);
    let queries = random_rows(&mut rng, q, dim);
    let (db_path, q_path) = (dir.join("db.safetensors"), dir.join("q.safetensors"));
    write_f32_tensors(&db_path, &[("db", vec![n, dim], &db)]).unwrap();
    write_f32_tensors(&q_path, &[("queries", vec![q, dim], &queries)]).unwrap();
    let want = cpu_topk(&db, &queries, dim, k);
    for format in [WeightFormat::F32, WeightFormat::F16] {
        let f16 = format == WeightFormat::F16;
        if f16 && !ctx().adapter.f16_weights {
            continue;
        }
        let got = topk(ctx(), &db_path, &q_path, k, format).unwrap();
        assert_eq!(got.score.len(), q);
        if !f16 {
            assert_eq!(got.index, want, "f32 top-k");
        } else {
            // f16 rows may swap near-ties; the best hit must agree.
            assert!(got.index.iter().zip(&want).all(|(g, w)| g[0] == w[0]), "f16 top-1");
        }
    }
    let out = dir.join("hits.json");
    let k_text = k.to_string();
    ragdrive(&[
        "probe",
        "topk",
        "--db",
        db_path.to_str().unwrap(),
        "--queries",
        q_path.to_str().unwrap(),
        "-k",
        &k_text,
        "--weights",
        "f32",
        "--out",
        out.to_str().unwrap(),
    ])
    .unwrap();
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(json["index"].as_array().unwrap().len(), q);
    assert_eq!(json["score"][0].as_array().unwrap().len(), k);
    let err = topk(ctx(), &db_path, &q_path, 33, WeightFormat::F32).unwrap_err();
    assert!(err.to_string().contains("-k must be in 1..=32"), "{err}");
}

#[test]
fn probe_topk_names_a_zero_row() {
    let dir = scratch("topk-zero");
    let db_path = dir.join("db.safetensors");
    let mut db = vec![1.0f32; 12];
    db[4..8].fill(0.0);
    write_f32_tensors(&db_path, &[("db", vec![3, 4], &db)]).unwrap();
    let err = topk(ctx(), &db_path, &db_path, 1, WeightFormat::F32).unwrap_err();
    assert!(err.to_string().contains("row 1 of `db`"), "{err}");
}

/// A small training set: 6 actions x 5 reasons, 4 samples each; the video part of every
/// input row carries its text's class plus noise, so that training can learn something.
/// Returns [n, 40] input rows and (action, justification) per row.
fn training_samples() -> (Vec<f32>, Vec<(String, String)>) {
    let actions = [
        "the car stops",
        "the car turns left",
        "the car accelerates",
        "the car slows down",
        "the car merges right",
        "the car drives forward",
    ];
    let reasons = [
        "because the light is red",
        "because traffic is moving",
        "because a pedestrian crosses",
        "because the lane ends",
        "because the road is clear",
    ];
    let mut rng = SplitMix64::new(3);
    let (mut inputs, mut texts) = (Vec::new(), Vec::new());
    for copy in 0..4 {
        for (a, action) in actions.iter().enumerate() {
            for (r, reason) in reasons.iter().enumerate() {
                for c in 0..VIDEO_DIM {
                    let signal = if c == a || c == 6 + r { 2.0 } else { 0.0 };
                    inputs.push(signal + 0.3 * (rng.uniform() * 2.0 - 1.0) as f32);
                }
                inputs.extend((0..28).map(|_| (rng.uniform() * 4.0) as f32));
                texts.push((action.to_string(), format!("{reason} {copy}")));
            }
        }
    }
    (inputs, texts)
}

const VIDEO_DIM: usize = 12;

/// [`training_samples`] as an inputs file and a texts file.
fn write_training_set(dir: &Path) -> (PathBuf, PathBuf) {
    let (inputs, texts) = training_samples();
    let json: Vec<serde_json::Value> =
        texts.iter().map(|(a, j)| serde_json::json!({"action": a, "justification": j})).collect();
    let (inputs_path, texts_path) = (dir.join("inputs.safetensors"), dir.join("texts.json"));
    write_f32_tensors(&inputs_path, &[("input", vec![texts.len(), VIDEO_DIM + 28], &inputs)]).unwrap();
    std::fs::write(&texts_path, serde_json::to_string(&json).unwrap()).unwrap();
    (inputs_path, texts_path)
}

/// [`training_samples`] as a memory database (placeholder embeddings and 1x2x2 frames).
fn write_training_memory(dir: &Path) -> PathBuf {
    use ragdrive_memory::{DuplicatePolicy, FrameGeometry, Frames, Memory, MemoryEntry, MemoryHeader, Signals};
    let (inputs, texts) = training_samples();
    let frames = FrameGeometry { t: 1, h: 2, w: 2 };
    let header = MemoryHeader {
        embedding_dim: 2,
        retrieval_input_dim: (VIDEO_DIM + 28) as u32,
        retriever_fingerprint: "test".into(),
        model_fingerprint: "test".into(),
        frames,
    };
    let path = dir.join("mem");
    let mut memory = Memory::create(&path, header).unwrap();
    let entries: Vec<MemoryEntry> = texts
        .iter()
        .enumerate()
        .map(|(i, (action, justification))| MemoryEntry {
            id: format!("clip{i}"),
            embedding: vec![1.0, 0.0],
            retrieval_input: inputs[i * (VIDEO_DIM + 28)..(i + 1) * (VIDEO_DIM + 28)].to_vec(),
            signals: Signals::default(),
            action: action.clone(),
            justification: justification.clone(),
            source: String::new(),
            frames: Frames { t: 1, h: 2, w: 2, data: vec![0; frames.byte_len() as usize] },
        })
        .collect();
    memory.append(&entries, DuplicatePolicy::Refuse, &ragdrive::progress::Silent).unwrap();
    path
}

#[test]
fn train_from_memory_equals_train_from_files() {
    let dir = scratch("train-memory");
    let (inputs, texts) = write_training_set(&dir);
    let memory = write_training_memory(&dir);
    let common = ["--epochs", "1", "--batch", "32", "--dims", "8", "--seed", "2", "--quiet"];
    let (from_files, from_memory) = (dir.join("files"), dir.join("memory"));
    let mut args = vec![
        "train",
        "--inputs",
        inputs.to_str().unwrap(),
        "--texts",
        texts.to_str().unwrap(),
        "--out",
        from_files.to_str().unwrap(),
    ];
    args.extend(common);
    run_cli(&args).unwrap();
    let mut args = vec!["train", "--memory", memory.to_str().unwrap(), "--out", from_memory.to_str().unwrap()];
    args.extend(common);
    run_cli(&args).unwrap();
    assert_eq!(RetrieverParams::load(&from_files).unwrap(), RetrieverParams::load(&from_memory).unwrap());
}

#[test]
fn train_command_is_deterministic_and_saves_a_loadable_retriever() {
    let dir = scratch("train");
    let (inputs, texts) = write_training_set(&dir);
    let mut saved = Vec::new();
    for run in ["a", "b"] {
        let out = dir.join(run);
        run_cli(&[
            "train",
            "--inputs",
            inputs.to_str().unwrap(),
            "--texts",
            texts.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--epochs",
            "2",
            "--batch",
            "16",
            "--dims",
            "16,8",
            "--seed",
            "11",
            "--quiet",
        ])
        .unwrap();
        saved.push(std::fs::read(out.join("retriever.safetensors")).unwrap());
        let params = RetrieverParams::load(&out).unwrap();
        assert_eq!(params.config.dims, vec![16, 8]);
        assert_eq!(params.config.video_dim, 12);
    }
    assert!(saved[0] == saved[1], "two runs with the same seed differ");
}

#[test]
fn training_lowers_the_held_out_loss() {
    use ragdrive::models::retriever::train::{train, TrainOptions};
    use ragdrive::progress::Silent;
    let dir = scratch("train-loss");
    let (inputs, texts) = write_training_set(&dir);
    let set = TrainingSet::from_files(&inputs, &texts).unwrap();
    let options =
        TrainOptions { epochs: 15, batch: 16, dims: vec![32, 16], holdout: 0.3, seed: 5, ..TrainOptions::default() };
    let outcome = train(ctx(), &set, &options, &Silent).unwrap();
    let first = outcome.epochs.first().unwrap().held_out_loss.unwrap();
    let last = outcome.epochs.last().unwrap().held_out_loss.unwrap();
    eprintln!(
        "held-out loss {first:.4} -> {last:.4}; train loss {:.4} -> {:.4}",
        outcome.epochs[0].train_loss,
        outcome.epochs.last().unwrap().train_loss
    );
    assert!(last < first, "held-out loss did not fall: {first} -> {last}");
}

#[test]
fn train_command_needs_a_model_for_data_and_names_bad_texts() {
    let dir = scratch("train-errors");
    // --data is encoded by the video tower of --model (tests/memory_cli.rs runs it).
    let err = run_cli(&["train", "--data", "clips.jsonl", "--out", dir.join("o").to_str().unwrap()]).unwrap_err();
    assert!(err.contains("--model"), "{err}");
    let (inputs, texts) = write_training_set(&dir);
    std::fs::write(&texts, r#"[{"action": "stop", "justificaton": "red"}]"#).unwrap();
    let err = run_cli(&[
        "train",
        "--inputs",
        inputs.to_str().unwrap(),
        "--texts",
        texts.to_str().unwrap(),
        "--out",
        dir.join("o").to_str().unwrap(),
    ])
    .unwrap_err();
    assert!(err.contains("texts.json"), "{err}");
}
