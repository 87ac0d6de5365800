//! RA-ICL end to end through the `ragdrive` binary on small random fixtures: the original
//! Video-LLaVA fixture (its context widened to 2048 positions, which RoPE allows, so that a
//! two-example prompt fits), six synthetic clips, an untrained retriever and a memory.
//! - `prompt --json` equals a reference built here from RAG-Driver's prompt format
//!   (docs/prompt.md);
//! - `infer --json` on the KV cache gives the same tokens as re-encoding every turn;
//! - `eval` resumes without recomputing finished clips and refuses other settings;
//! - a prompt longer than the context fails with the token counts.

mod common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use common::{copy_dir, ragdrive as bin, ragdrive_fails as fails, ragdrive_ok as ok};
use serde_json::Value;

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

struct Setup {
    dir: PathBuf,
    memory: PathBuf,
    data: PathBuf,
    query: PathBuf,
}

fn setup() -> &'static Setup {
    static SETUP: OnceLock<Setup> = OnceLock::new();
    SETUP.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("ragdrive-ra-icl-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let model = dir.join("model");
        copy_dir(&Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/video_llava/original"), &model);
        let config = std::fs::read_to_string(model.join("config.json")).unwrap();
        std::fs::write(
            model.join("config.json"),
            config.replace("\"max_position_embeddings\": 256", "\"max_position_embeddings\": 2048"),
        )
        .unwrap();
        let data = dir.join("data");
        ok(&["data", "synth", "--out", s(&data), "--clips", "6", "--domain", "suburb", "--seed", "5", "--size", "28"]);
        let manifest = data.join("manifest.jsonl");
        let retriever = dir.join("retriever");
        ok(&[
            "retriever",
            "train",
            "--data",
            s(&manifest),
            "--model",
            s(&model),
            "--out",
            s(&retriever),
            "--epochs",
            "0",
            "--dims",
            "16",
        ]);
        let memory = dir.join("memory");
        ok(&[
            "memory",
            "build",
            "--model",
            s(&model),
            "--retriever",
            s(&retriever),
            "--data",
            s(&manifest),
            "--out",
            s(&memory),
        ]);
        let query = data.join("query.json");
        std::fs::write(&query, std::fs::read_to_string(&manifest).unwrap().lines().nth(2).unwrap()).unwrap();
        Setup { dir, memory, data: manifest, query }
    })
}

/// Python's `round(x, 2)` printed by `str()`, for the values of these fixtures.
fn py_round2(x: f64) -> String {
    let text = format!("{}", (x * 100.0).round() / 100.0);
    let text = if text == "-0" { "-0.0".to_string() } else { text };
    if text.contains('.') {
        text
    } else {
        format!("{text}.0")
    }
}

fn py_list(values: &[Value]) -> String {
    let items: Vec<String> = values[..7].iter().map(|v| py_round2(v.as_f64().unwrap())).collect();
    format!("[{}]", items.join(", "))
}

/// RAG-Driver's clip context of a manifest line (docs/prompt.md).
fn context(clip: &Value) -> String {
    let sig = &clip["signals"];
    let list = |name: &str| py_list(sig[name].as_array().unwrap());
    format!(
        "The current video records driving scenario: <video>\n Control Signal until current Frame Sequence is: Speed: {}\n Curvature: {}\n Acceleration: {}\n Course: {}",
        list("speed"),
        list("curvature"),
        list("acceleration"),
        list("course")
    )
}

fn clip_by_id(id: &str) -> Value {
    let text = std::fs::read_to_string(&setup().data).unwrap();
    text.lines().map(|l| serde_json::from_str::<Value>(l).unwrap()).find(|c| c["id"] == id).unwrap()
}

#[test]
fn prompt_text_is_ragdrives_format() {
    let st = setup();
    let out: Value =
        serde_json::from_str(&ok(&["prompt", "--memory", s(&st.memory), "--clip", s(&st.query), "--json"])).unwrap();
    let query: Value = serde_json::from_str(&std::fs::read_to_string(&st.query).unwrap()).unwrap();
    let examples: Vec<String> =
        out["examples"].as_array().unwrap().iter().map(|e| e[0].as_str().unwrap().to_string()).collect();
    assert_eq!(examples.len(), 2);
    assert!(!examples.contains(&query["id"].as_str().unwrap().to_string()), "the query retrieved itself");
    let mut icl = String::from(
        "Here are also some historical driving experience and corresponding question answering for your reference:",
    );
    for (i, id) in examples.iter().enumerate() {
        let ex = clip_by_id(id);
        icl.push_str(&format!(
            "Experience {i}:Human: {}\nWhat is the action of ego car?\nAssistant: {}\n\nHuman: Why does the ego car doing this?\nAssistant: {}\n\n\n",
            context(&ex),
            ex["action"].as_str().unwrap(),
            ex["justification"].as_str().unwrap()
        ));
    }
    icl.push_str(&"*".repeat(60));
    let expected = format!(
        "A chat between a curious user and an artificial intelligence assistant designed for autonomous driving. The assistant gives helpful, detailed, and polite answers to the user's questions including driving action justification and control signal. USER: {icl}\n{}\nWhat is the action of ego car? ASSISTANT:",
        context(&query)
    );
    assert_eq!(out["text"].as_str().unwrap(), expected);
    // Parts: text, video (example 0), text, video (example 1), text, video (query), text.
    let kinds: Vec<&str> = out["parts"].as_array().unwrap().iter().map(|p| p["kind"].as_str().unwrap()).collect();
    assert_eq!(kinds, ["text", "video", "text", "video", "text", "video", "text"]);
    let videos: Vec<&str> = out["parts"].as_array().unwrap().iter().filter_map(|p| p["video"].as_str()).collect();
    assert_eq!(videos, [examples[0].as_str(), examples[1].as_str(), "query"]);
    let positions: u64 = out["parts"].as_array().unwrap().iter().map(|p| p["positions"].as_u64().unwrap()).sum();
    assert_eq!(positions, out["positions"].as_u64().unwrap());
}

fn turn_ids(json: &str) -> Vec<Vec<u64>> {
    let v: Value = serde_json::from_str(json).unwrap();
    v["turns"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["ids"].as_array().unwrap().iter().map(|i| i.as_u64().unwrap()).collect())
        .collect()
}

#[test]
fn three_turns_on_the_kv_cache_equal_recomputing_each_turn() {
    let st = setup();
    let base = [
        "infer",
        "--memory",
        s(&st.memory),
        "--clip",
        s(&st.query),
        "--max-new-tokens",
        "6",
        "--weights",
        "f32",
        "--json",
    ];
    let cached = ok(&[&base[..], &["--turns", "kv-cache"]].concat());
    let recomputed = ok(&[&base[..], &["--turns", "recompute"]].concat());
    let (a, b) = (turn_ids(&cached), turn_ids(&recomputed));
    assert_eq!(a.len(), 3);
    assert!(a.iter().all(|t| !t.is_empty()));
    assert_eq!(a, b);
    let v: Value = serde_json::from_str(&cached).unwrap();
    assert_eq!(v["examples"].as_array().unwrap().len(), 2);
    // The second turn starts after the first prompt, its answer and the next question.
    let turns = v["turns"].as_array().unwrap();
    assert!(
        turns[1]["context_before"].as_u64().unwrap() > turns[0]["context_before"].as_u64().unwrap() + a[0].len() as u64
    );
}

#[test]
fn eval_resumes_without_recomputing_finished_clips() {
    let st = setup();
    let out = st.dir.join("eval");
    let args = |limit: &'static str| {
        vec![
            "eval",
            "--memory",
            s(&st.memory),
            "--data",
            s(&st.data),
            "--out",
            s(&out),
            "--max-new-tokens",
            "4",
            "--k",
            "1",
            "--limit",
            limit,
        ]
    };
    ok(&args("2"));
    let first = std::fs::read_to_string(out.join("results.jsonl")).unwrap();
    assert_eq!(first.lines().count(), 2);
    let resumed = bin(&args("3"));
    assert!(resumed.status.success(), "{}", String::from_utf8_lossy(&resumed.stderr));
    assert!(String::from_utf8_lossy(&resumed.stderr).contains("resuming, 2 of 3 clips already done"));
    let second = std::fs::read_to_string(out.join("results.jsonl")).unwrap();
    assert_eq!(second.lines().count(), 3);
    // The finished clips' lines (with their timings) are kept byte for byte.
    assert!(second.starts_with(&first));
    for name in ["action", "justification", "control_signal"] {
        let pred: Value =
            serde_json::from_str(&std::fs::read_to_string(out.join(format!("pred_{name}.json"))).unwrap()).unwrap();
        assert_eq!(pred.as_array().unwrap().len(), 3);
        assert!(out.join(format!("ref_{name}.json")).exists());
    }
    let metrics: Value = serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert!(metrics["action"]["CIDEr"].is_number() && metrics["control_signal"]["n"] == 3);
    // Other settings in the same directory are refused, not mixed in.
    let err = fails(&[
        "eval",
        "--memory",
        s(&st.memory),
        "--data",
        s(&st.data),
        "--out",
        s(&out),
        "--max-new-tokens",
        "5",
        "--k",
        "1",
        "--limit",
        "3",
    ]);
    assert!(err.contains("holds results of other settings"), "{err}");
}

#[test]
fn a_prompt_longer_than_the_context_is_an_error_with_token_counts() {
    let st = setup();
    let err = fails(&["infer", "--memory", s(&st.memory), "--clip", s(&st.query), "--context", "600"]);
    assert!(
        err.contains("does not fit the context of 600 positions") && err.contains("text tokens + 3 videos x 8 rows"),
        "{err}"
    );
}

#[test]
fn no_retrieval_needs_no_memory() {
    let st = setup();
    let model = st.dir.join("model");
    let out: Value = serde_json::from_str(&ok(&[
        "infer",
        "--model",
        s(&model),
        "--no-retrieval",
        "--clip",
        s(&st.query),
        "--max-new-tokens",
        "3",
        "--json",
    ]))
    .unwrap();
    assert!(out["examples"].as_array().unwrap().is_empty());
    assert_eq!(out["prompt"]["videos"], 1);
}

#[test]
fn queries_are_encoded_as_the_memory_was_whatever_the_decoder_weights() {
    let st = setup();
    // A copy of a memory clip under another id: not excluded from its own retrieval, so its
    // best example is the clip itself.
    let mut copy: Value = serde_json::from_str(&std::fs::read_to_string(&st.query).unwrap()).unwrap();
    let id = copy["id"].as_str().unwrap().to_string();
    copy["id"] = Value::from("copy-of-a-memory-clip");
    let copy_file = st.data.parent().unwrap().join("copy.json");
    std::fs::write(&copy_file, copy.to_string()).unwrap();
    // `memory search --clip` encodes with the tower as the memory records it.
    let search: Value =
        serde_json::from_str(&ok(&["memory", "search", "--memory", s(&st.memory), "--clip", s(&copy_file), "--json"]))
            .unwrap();
    let searched: Vec<(String, f64)> = search
        .as_array()
        .unwrap()
        .iter()
        .map(|h| (h["id"].as_str().unwrap().to_string(), h["score"].as_f64().unwrap()))
        .collect();
    assert_eq!(searched[0].0, id);
    assert!((searched[0].1 - 1.0).abs() < 1e-5, "similarity {}", searched[0].1);
    // The query keys of `prompt` are those keys, whichever format the decoder is stored in.
    for weights in ["f32", "f16"] {
        let out: Value = serde_json::from_str(&ok(&[
            "prompt",
            "--memory",
            s(&st.memory),
            "--clip",
            s(&copy_file),
            "--weights",
            weights,
            "--json",
        ]))
        .unwrap();
        let examples: Vec<(String, f64)> = out["examples"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| (e[0].as_str().unwrap().to_string(), e[1].as_f64().unwrap()))
            .collect();
        assert_eq!(examples, searched, "--weights {weights}");
    }
}
