//! `ragdrive memory build | add | info | search | reembed | neighbours` and
//! `ragdrive retriever train --data`, run as the built binary on the small fixtures: the
//! LanguageBind fixture tower (32-wide pooled output, 28 px, 8 frames), a tiny untrained
//! retriever made by `retriever train --epochs 0`, and clips from `data synth --size 28`.

mod common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use common::{copy_dir, ragdrive_fails as fails, ragdrive_ok as ok, scratch};
use ragdrive_memory::search::top_k;
use ragdrive_memory::Memory;
use serde_json::Value;

const TOWER: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/languagebind/video-tower");
const CLIPS: usize = 10;

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Synthetic clips, an untrained retriever and a memory of all clips, made once.
struct Setup {
    data: PathBuf,
    manifest: PathBuf,
    retriever: PathBuf,
    memory: PathBuf,
}

fn setup() -> &'static Setup {
    static SETUP: OnceLock<Setup> = OnceLock::new();
    SETUP.get_or_init(|| {
        let root = scratch("setup");
        let data = root.join("data");
        ok(&[
            "data",
            "synth",
            "--out",
            s(&data),
            "--clips",
            &CLIPS.to_string(),
            "--domain",
            "suburb",
            "--size",
            "28",
            "--seed",
            "3",
        ]);
        let manifest = data.join("manifest.jsonl");
        let retriever = root.join("r0");
        ok(&[
            "retriever",
            "train",
            "--data",
            s(&manifest),
            "--model",
            TOWER,
            "--epochs",
            "0",
            "--dims",
            "24,16",
            "--holdout",
            "0",
            "--quiet",
            "--out",
            s(&retriever),
        ]);
        let memory = root.join("mem");
        ok(&[
            "memory",
            "build",
            "--model",
            TOWER,
            "--retriever",
            s(&retriever),
            "--data",
            s(&manifest),
            "--out",
            s(&memory),
        ]);
        Setup { data, manifest, retriever, memory }
    })
}

fn manifest_lines() -> Vec<String> {
    std::fs::read_to_string(&setup().manifest).unwrap().lines().map(str::to_owned).collect()
}

/// Writes `lines` as a manifest inside the synthetic data directory (its frame paths are
/// relative to it).
fn write_manifest(name: &str, lines: &[String]) -> PathBuf {
    let path = setup().data.join(name);
    std::fs::write(&path, lines.join("\n") + "\n").unwrap();
    path
}

fn hits(json: &str) -> Vec<(usize, String, f32)> {
    let v: Value = serde_json::from_str(json).unwrap();
    v.as_array()
        .unwrap()
        .iter()
        .map(|h| {
            (
                h["index"].as_u64().unwrap() as usize,
                h["id"].as_str().unwrap().to_owned(),
                h["score"].as_f64().unwrap() as f32,
            )
        })
        .collect()
}

/// The GPU hits equal a CPU brute force up to ties: same scores (1e-5), and every index
/// differing from the CPU's has a score tied with the CPU's hit at that rank.
fn assert_same_hits(gpu: &[(usize, String, f32)], cpu: &[ragdrive_memory::search::Hit]) {
    assert_eq!(gpu.len(), cpu.len(), "hit count");
    for ((index, _, score), want) in gpu.iter().zip(cpu) {
        assert!((score - want.score).abs() < 1e-5, "score {score} vs CPU {}", want.score);
        if *index != want.index {
            assert!((score - want.score).abs() < 1e-6, "index {index} vs CPU {} without a tie", want.index);
        }
    }
}

fn unit(v: &[f32]) -> Vec<f32> {
    let n = v.iter().map(|&x| x as f64 * x as f64).sum::<f64>().sqrt();
    v.iter().map(|&x| (x as f64 / n) as f32).collect()
}

#[test]
fn build_info_and_search_by_id_agree_with_cpu_brute_force() {
    let st = setup();
    let info: Value =
        serde_json::from_str(&ok(&["memory", "info", "--memory", s(&st.memory), "--json", "--verify"])).unwrap();
    assert_eq!(info["entries"], CLIPS);
    assert_eq!(info["header"]["embedding_dim"], 16);
    assert_eq!(info["header"]["retrieval_input_dim"], 32 + 28);
    assert_eq!(info["header"]["frames"], serde_json::json!({"t": 8, "h": 28, "w": 28}));
    for fp in ["model_fingerprint", "retriever_fingerprint"] {
        assert!(info["header"][fp].as_str().unwrap().starts_with("v1-"), "{fp}: {}", info["header"][fp]);
    }
    let memory = Memory::open(&st.memory).unwrap();
    let lines = manifest_lines();
    for (i, line) in lines.iter().enumerate() {
        let clip: Value = serde_json::from_str(line).unwrap();
        let record = memory.record(i);
        assert_eq!(record.id, clip["id"].as_str().unwrap(), "entries keep manifest order");
        assert_eq!(record.action, clip["action"].as_str().unwrap());
        let speed: Vec<f64> =
            clip["signals"]["speed"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        assert_eq!(&record.signals.speed[..], &speed[..]);
        let speed7: Vec<f32> = speed[..7].iter().map(|&v| v as f32).collect();
        assert_eq!(&memory.retrieval_input(i)[32..39], &speed7[..], "retrieval input = pooled ++ speed x7 ...");
    }
    let video_rows: Vec<f32> = (0..memory.len()).flat_map(|i| unit(&memory.retrieval_input(i)[..32])).collect();
    for i in [0, 3, CLIPS - 1] {
        let id = &memory.record(i).id;
        let got = hits(&ok(&["memory", "search", "--memory", s(&st.memory), "--id", id, "-k", "4", "--json"]));
        let want = top_k(memory.embeddings(), 16, memory.embedding(i), 4, Some(i));
        assert!(got.iter().all(|h| h.0 != i), "the query's own entry is excluded");
        assert_same_hits(&got, &want);
        let got = hits(&ok(&[
            "memory",
            "search",
            "--memory",
            s(&st.memory),
            "--id",
            id,
            "-k",
            "3",
            "--key",
            "video",
            "--json",
        ]));
        let want = top_k(&video_rows, 32, &video_rows[i * 32..(i + 1) * 32], 3, Some(i));
        assert_same_hits(&got, &want);
    }
}

#[test]
fn search_by_clip_finds_the_clip_itself_first() {
    let st = setup();
    let lines = manifest_lines();
    let clip_file = st.data.join("query-5.json");
    std::fs::write(&clip_file, &lines[5]).unwrap();
    let id: Value = serde_json::from_str(&lines[5]).unwrap();
    for key in ["hybrid", "video"] {
        let got = hits(&ok(&[
            "memory",
            "search",
            "--memory",
            s(&st.memory),
            "--clip",
            s(&clip_file),
            "--key",
            key,
            "--json",
        ]));
        assert_eq!(got.len(), 2);
        assert_eq!(got[0].1, id["id"].as_str().unwrap(), "{key}: {got:?}");
        assert!((got[0].2 - 1.0).abs() < 1e-4, "{key}: score {}", got[0].2);
    }
    // Flags override sources.json and must match the header's fingerprints.
    let other = scratch("other-retriever");
    ok(&[
        "retriever",
        "train",
        "--memory",
        s(&st.memory),
        "--epochs",
        "0",
        "--dims",
        "24,16",
        "--holdout",
        "0",
        "--seed",
        "9",
        "--quiet",
        "--out",
        s(&other),
    ]);
    let err =
        fails(&["memory", "search", "--memory", s(&st.memory), "--clip", s(&clip_file), "--retriever", s(&other)]);
    assert!(err.contains("fingerprint") && err.contains("reembed"), "{err}");
}

#[test]
fn add_refuses_duplicates_unless_replace() {
    let st = setup();
    let lines = manifest_lines();
    let first = write_manifest("first6.jsonl", &lines[..6]);
    let rest = write_manifest("from4.jsonl", &lines[4..]);
    let dir = scratch("add");
    let mem = dir.join("mem");
    ok(&["memory", "build", "--model", TOWER, "--retriever", s(&st.retriever), "--data", s(&first), "--out", s(&mem)]);
    let err = fails(&["memory", "add", "--memory", s(&mem), "--data", s(&rest)]);
    assert!(err.contains("from4.jsonl:1") && err.contains("already in memory") && err.contains("--replace"), "{err}");
    assert_eq!(Memory::open(&mem).unwrap().len(), 6, "a refused add changes nothing");
    // Model and retriever come from MEM/sources.json.
    ok(&["memory", "add", "--memory", s(&mem), "--data", s(&rest), "--replace"]);
    let memory = Memory::open(&mem).unwrap();
    assert_eq!(memory.len(), CLIPS);
    // Same pipeline: the entries equal those of the memory built in one go.
    let full = Memory::open(&st.memory).unwrap();
    for i in 0..CLIPS {
        let id = &full.record(i).id;
        let j = memory.find_id(id).unwrap();
        let worst =
            full.embedding(i).iter().zip(memory.embedding(j)).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "{id}: embeddings differ by {worst}");
        assert_eq!(full.frames(i).unwrap(), memory.frames(j).unwrap());
    }
}

#[test]
fn manifest_clip_without_action_is_an_error_naming_the_line() {
    let st = setup();
    let mut lines = manifest_lines();
    let mut clip: serde_json::Map<String, Value> = serde_json::from_str(&lines[2]).unwrap();
    clip.remove("action");
    lines[2] = serde_json::to_string(&clip).unwrap();
    let bad = write_manifest("no-action.jsonl", &lines[..4]);
    let out = scratch("no-action").join("mem");
    let err = fails(&[
        "memory",
        "build",
        "--model",
        TOWER,
        "--retriever",
        s(&st.retriever),
        "--data",
        s(&bad),
        "--out",
        s(&out),
    ]);
    assert!(err.contains("no-action.jsonl:3") && err.contains("action"), "{err}");
    assert!(!out.exists(), "a failed build leaves no memory behind");
    let err = fails(&["retriever", "train", "--data", s(&bad), "--model", TOWER, "--epochs", "0", "--out", s(&out)]);
    assert!(err.contains("no-action.jsonl:3") && err.contains("action"), "{err}");
}

#[test]
fn untrained_baseline_training_reembed_and_neighbours() {
    let st = setup();
    let dir = scratch("train");
    // --epochs 0 from the memory's stored inputs = the weights --data computed.
    let again = dir.join("r0-again");
    ok(&[
        "retriever",
        "train",
        "--memory",
        s(&st.memory),
        "--epochs",
        "0",
        "--dims",
        "24,16",
        "--holdout",
        "0",
        "--quiet",
        "--out",
        s(&again),
    ]);
    assert_eq!(
        std::fs::read(st.retriever.join("retriever.safetensors")).unwrap(),
        std::fs::read(again.join("retriever.safetensors")).unwrap(),
        "the untrained retriever is the same from --data and from --memory"
    );
    let mem = dir.join("mem");
    copy_dir(&st.memory, &mem);
    let trained = dir.join("r1");
    ok(&[
        "retriever",
        "train",
        "--memory",
        s(&mem),
        "--epochs",
        "2",
        "--batch",
        "4",
        "--dims",
        "24,16",
        "--holdout",
        "0",
        "--quiet",
        "--reembed",
        "--out",
        s(&trained),
    ]);
    let memory = Memory::open(&mem).unwrap();
    let before = Memory::open(&st.memory).unwrap();
    assert_ne!(memory.header().retriever_fingerprint, before.header().retriever_fingerprint);
    assert_eq!(memory.retrieval_inputs(), before.retrieval_inputs(), "re-embedding keeps the inputs");
    assert_ne!(memory.embeddings(), before.embeddings());
    // search --id over the new embeddings is still the brute force over them.
    let got = hits(&ok(&["memory", "search", "--memory", s(&mem), "--id", &memory.record(1).id, "-k", "3", "--json"]));
    assert_same_hits(&got, &top_k(memory.embeddings(), 16, memory.embedding(1), 3, Some(1)));
    // --clip now uses the new retriever (sources.json follows the re-embedding).
    let clip_file = st.data.join("query-1.json");
    std::fs::write(&clip_file, &manifest_lines()[1]).unwrap();
    let got = hits(&ok(&["memory", "search", "--memory", s(&mem), "--clip", s(&clip_file), "--json"]));
    assert_eq!(got[0].0, 1);
    assert!((got[0].2 - 1.0).abs() < 1e-4);

    let report: Value =
        serde_json::from_str(&ok(&["memory", "neighbours", "--memory", s(&mem), "--data", s(&st.manifest), "--json"]))
            .unwrap();
    assert_eq!(report["entries"], CLIPS);
    assert_eq!(report["neighbours"], 2 * CLIPS);
    // Recount from the hits of search --id.
    let kinds: Vec<String> = manifest_lines()
        .iter()
        .map(|l| serde_json::from_str::<Value>(l).unwrap()["kind"].as_str().unwrap().to_owned())
        .collect();
    let mut same = 0;
    for i in 0..CLIPS {
        let want = top_k(memory.embeddings(), 16, memory.embedding(i), 2, Some(i));
        same += want.iter().filter(|h| kinds[h.index] == kinds[i]).count();
    }
    assert_eq!(report["same_kind"], same);
    let per_kind_queries: u64 =
        report["per_kind"].as_object().unwrap().values().map(|v| v["queries"].as_u64().unwrap()).sum();
    assert_eq!(per_kind_queries, CLIPS as u64);
    let text = ok(&["memory", "neighbours", "--memory", s(&mem), "--key", "video"]);
    assert!(text.contains("same-kind fraction") && text.contains("video key"), "{text}");
}

#[test]
fn a_memory_records_its_tower_weights_and_clip_queries_use_them() {
    let st = setup();
    let dir = scratch("weights");
    let clip_file = st.data.join("query-7.json");
    std::fs::write(&clip_file, &manifest_lines()[7]).unwrap();
    let sources = |mem: &Path| -> Value {
        serde_json::from_str(&std::fs::read_to_string(mem.join("sources.json")).unwrap()).unwrap()
    };
    // A clip of the memory, encoded again by `search --clip`, gets its stored key back.
    let finds_itself = |mem: &Path| {
        for key in ["hybrid", "video"] {
            let got =
                hits(&ok(&["memory", "search", "--memory", s(mem), "--clip", s(&clip_file), "--key", key, "--json"]));
            assert_eq!(got[0].0, 7, "{key}: {got:?}");
            assert!((got[0].2 - 1.0).abs() < 1e-4, "{key}: score {}", got[0].2);
        }
    };
    let mut memories = Vec::new();
    for weights in ["f16", "f32"] {
        let mem = dir.join(format!("mem-{weights}"));
        ok(&[
            "memory",
            "build",
            "--model",
            TOWER,
            "--retriever",
            s(&st.retriever),
            "--data",
            s(&st.manifest),
            "--out",
            s(&mem),
            "--weights",
            weights,
        ]);
        assert_eq!(sources(&mem)["weights"], weights);
        finds_itself(&mem);
        memories.push(mem);
    }
    let (f16, f32) = (Memory::open(&memories[0]).unwrap(), Memory::open(&memories[1]).unwrap());
    assert_ne!(f16.retrieval_input(7), f32.retrieval_input(7), "the two formats give different keys");
    // A memory from before the weights were recorded was built with f32 and is read so.
    let mut legacy = sources(&memories[1]);
    legacy.as_object_mut().unwrap().remove("weights");
    std::fs::write(memories[1].join("sources.json"), legacy.to_string()).unwrap();
    finds_itself(&memories[1]);
    // `add` records the format it encoded with (the memory's).
    let more = write_manifest("one-more.jsonl", &manifest_lines()[..1]);
    ok(&["memory", "add", "--memory", s(&memories[1]), "--data", s(&more), "--replace"]);
    assert_eq!(sources(&memories[1])["weights"], "f32");
}
