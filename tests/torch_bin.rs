//! PyTorch `.bin` checkpoints (fixtures/torch_bin, torch.save twins of safetensors fixtures
//! made by tools/fixtures_torch/generate.py): the twins hold bit-identical tensors (single
//! f32 file, bf16 shards with `pytorch_model.bin.index.json`, views into shared storages)
//! and give identical logits and tower outputs; hostile and damaged files are clear errors;
//! `ragdrive convert` writes safetensors directories that load to the same tensors.

mod common;
use common::{ctx, fixture, ragdrive_fails, ragdrive_ok, scratch};

use std::path::{Path, PathBuf};

use ragdrive::gpu::WeightFormat;
use ragdrive::models::llama::{LanguageModel, Sampling, Segment, Session};
use ragdrive::models::multimodal::{positions, segments, LoadOptions, MultimodalModel};
use ragdrive::models::retriever::{Retriever, RetrieverParams, TORCH_WEIGHTS_FILE};
use ragdrive::models::video_features::VideoTokenBudget;
use ragdrive::models::vision::VisionModel;
use ragdrive::pipeline::convert::{convert, ConvertOptions};
use ragdrive::progress::{Progress, Silent};
use ragdrive::weights::WeightStore;

/// The twins: (.bin directory, its safetensors source).
const TWINS: [(&str, &str); 4] = [
    ("torch_bin/llama-f32", "llama/f32-gqa"),
    ("torch_bin/llama-bf16-sharded", "llama/bf16-tied"),
    ("torch_bin/original", "video_llava/original"),
    ("torch_bin/original/video_tower", "video_llava/original/video_tower"),
];

/// Every tensor of `a` and `b`: the same names, dtypes, shapes and bytes.
fn assert_same_tensors(a: &WeightStore, b: &WeightStore, what: &str) {
    let mut names: Vec<&str> = a.names().collect();
    names.sort_unstable();
    let mut other: Vec<&str> = b.names().collect();
    other.sort_unstable();
    assert_eq!(names, other, "{what}: tensor names");
    for name in names {
        let (ta, tb) = (a.bytes(name).unwrap(), b.bytes(name).unwrap());
        assert_eq!((ta.dtype, ta.shape), (tb.dtype, tb.shape), "{what}: `{name}` dtype and shape");
        assert!(ta.bytes == tb.bytes, "{what}: `{name}` bytes differ");
    }
}

#[test]
fn twins_hold_bit_identical_tensors() {
    for (bin, st) in TWINS {
        let a = WeightStore::open_dir(&fixture(bin)).unwrap_or_else(|e| panic!("{bin}: {e:#}"));
        let b = WeightStore::open_dir(&fixture(st)).unwrap();
        assert!(a.files().iter().all(|f| f.to_string_lossy().contains(".bin")), "{bin}: read {:?}", a.files());
        assert_same_tensors(&a, &b, bin);
    }
    let sharded = WeightStore::open_dir(&fixture("torch_bin/llama-bf16-sharded")).unwrap();
    assert_eq!(sharded.files().len(), 5, "the index and four shards: {:?}", sharded.files());
    assert!(sharded.files()[0].ends_with("pytorch_model.bin.index.json"));
    assert_eq!(format!("{:?}", sharded.dtype("model.norm.weight").unwrap()), "BF16");
}

/// A zip64 archive (sizes, offsets and the end record in zip64 form, as torch writes past
/// 4 GiB) reads as the plain one it was rewritten from.
#[test]
fn zip64_archives_are_read() {
    let zip64 = WeightStore::open_files(&[fixture("torch_bin/zip64.bin")]).unwrap();
    let plain = fixture("torch_bin/llama-bf16-sharded/pytorch_model-00004-of-00004.bin");
    assert_same_tensors(&zip64, &WeightStore::open_files(&[plain]).unwrap(), "zip64");
}

/// The tower's q/k/v weights are slices of one fused storage and its fc2 weights transposed
/// views: both read as the safetensors twin's row-major values.
#[test]
fn views_into_shared_storages_read_row_major() {
    let bin = WeightStore::open_dir(&fixture("torch_bin/original/video_tower")).unwrap();
    let st = WeightStore::open_dir(&fixture("video_llava/original/video_tower")).unwrap();
    for name in ["self_attn.k_proj.weight", "self_attn.v_proj.weight", "mlp.fc2.weight"] {
        let name = format!("vision_model.encoder.layers.1.{name}");
        let shape = st.shape(&name).unwrap();
        assert_eq!(bin.f32(&name, &shape).unwrap(), st.f32(&name, &shape).unwrap(), "{name}");
    }
}

/// Logits of `ids` with a context of 64.
fn logits(dir: &Path, ids: &[u32]) -> Vec<f32> {
    let lm = LanguageModel::open(ctx(), dir, WeightFormat::F32, &Silent).unwrap_or_else(|e| panic!("{e:#}"));
    let mut s = Session::new(ctx(), &lm.model, 64, Sampling::default()).unwrap();
    s.prefill(&[Segment::Tokens(ids)]).unwrap();
    s.logits(ids.len()).unwrap()
}

#[test]
fn decoder_twins_give_identical_logits() {
    let ids = [1, 17, 230, 5, 99, 42, 3];
    for (bin, st) in &TWINS[..2] {
        assert_eq!(logits(&fixture(bin), &ids), logits(&fixture(st), &ids), "{bin}");
    }
}

#[test]
fn tower_twins_give_identical_outputs() {
    let reference = WeightStore::open_files(&[fixture("video_llava/hf/reference.safetensors")]).unwrap();
    let pixels = reference.f32("pixel_values_videos", &[1, 8, 3, 28, 28]).unwrap();
    let (bin, st) = TWINS[3];
    let run = |dir: &str| {
        let model = VisionModel::open(ctx(), &fixture(dir), None, WeightFormat::F32).unwrap();
        let out = model.tower.forward(ctx(), &pixels, 8).unwrap();
        (out.hidden, out.pooled)
    };
    assert_eq!(run(bin), run(st));
}

/// The original layout from `.bin` files: decoder, projector and the tower directory.
#[test]
fn original_layout_twins_give_identical_logits() {
    let reference = WeightStore::open_files(&[fixture("video_llava/hf/reference.safetensors")]).unwrap();
    let pixels = reference.f32("pixel_values_videos", &[1, 8, 3, 28, 28]).unwrap();
    let run = |dir: &str| {
        let options = LoadOptions::new(WeightFormat::F32, VideoTokenBudget::upstream());
        let model = MultimodalModel::open(ctx(), &fixture(dir), None, &options).unwrap();
        let parts = model.text_parts("USER: <video> What is the action of ego car? ASSISTANT:", true).unwrap();
        let videos = model.encode_videos(ctx(), &pixels, 1).unwrap().rows;
        let n = positions(&parts, model.rows_per_video());
        let mut session = Session::new(ctx(), &model.lm.model, n, Sampling::default()).unwrap();
        session.prefill(&segments(&parts, &videos).unwrap()).unwrap();
        session.logits(n).unwrap()
    };
    assert_eq!(run("torch_bin/original"), run("video_llava/original"));
}

/// A retriever directory with `retriever.bin` instead of `retriever.safetensors`.
#[test]
fn retriever_bin_gives_identical_embeddings() {
    let (bin, st) = (fixture("torch_bin/retriever"), fixture("retriever/tiny"));
    assert!(bin.join(TORCH_WEIGHTS_FILE).is_file());
    assert_eq!(RetrieverParams::load(&bin).unwrap().values, RetrieverParams::load(&st).unwrap().values);
    let reference = WeightStore::open_files(&[st.join("reference.safetensors")]).unwrap();
    let input = reference.f32("input", &reference.shape("input").unwrap()).unwrap();
    let embed = |dir: &Path| {
        let retriever = Retriever::load(ctx(), dir).unwrap();
        retriever.embed(ctx(), &input, input.len() / retriever.config.input_dim()).unwrap()
    };
    assert_eq!(embed(&bin), embed(&st));
}

#[test]
fn inspect_reads_bin_directories() {
    let bin = ragdrive_ok(&["inspect", "--json", "--model", fixture("torch_bin/original").to_str().unwrap()]);
    let st = ragdrive_ok(&["inspect", "--json", "--model", fixture("video_llava/original").to_str().unwrap()]);
    let parts = |text: &str| serde_json::from_str::<serde_json::Value>(text).unwrap()["parts"].clone();
    assert_eq!(parts(&bin), parts(&st));
}

const MARKER: &str = "/tmp/ragdrive-torch-bin-pwned";

/// A data.pkl that calls `os.system` (pickled as `posix.system`) is refused by name at its
/// GLOBAL, and nothing runs.
#[test]
fn malicious_pickle_is_refused_by_name() {
    let _ = std::fs::remove_file(MARKER);
    let dir = fixture("torch_bin/bad/malicious");
    let err = format!("{:#}", WeightStore::open_dir(&dir).err().expect("refused"));
    assert!(err.contains("`posix.system`") && err.contains("pytorch_model.bin"), "{err}");
    let cli = ragdrive_fails(&["inspect", "--model", dir.to_str().unwrap()]);
    assert!(cli.contains("posix.system"), "{cli}");
    assert!(!Path::new(MARKER).exists(), "the pickle's command ran");
}

#[test]
fn a_storage_of_the_wrong_size_is_named() {
    let path = fixture("torch_bin/bad/storage-size.bin");
    let err = format!("{:#}", WeightStore::open_files(&[path]).err().expect("refused"));
    assert!(err.contains("storage-size.bin") && err.contains("tensor `w`"), "{err}");
    assert!(err.contains("`data/0` holds 20 bytes") && err.contains("6 elements of 4 bytes"), "{err}");
}

/// The error of opening `bytes` as `pytorch_model.bin`.
fn open_error(tag: &str, bytes: &[u8]) -> String {
    let path = scratch(tag).join("pytorch_model.bin");
    std::fs::write(&path, bytes).unwrap();
    let err = format!("{:#}", WeightStore::open_files(std::slice::from_ref(&path)).err().expect("refused"));
    assert!(err.contains(path.to_str().unwrap()), "names the file: {err}");
    err
}

fn base() -> Vec<u8> {
    std::fs::read(fixture("torch_bin/llama-f32/pytorch_model.bin")).unwrap()
}

fn find(haystack: &[u8], needle: &[u8]) -> usize {
    haystack.windows(needle.len()).position(|w| w == needle).expect("present")
}

#[test]
fn damaged_archives_are_clear_errors() {
    let bytes = base();
    for cut in [bytes.len() - 10, bytes.len() / 2, 100] {
        let err = open_error("truncated", &bytes[..cut]);
        assert!(err.contains("truncated"), "cut at {cut}: {err}");
    }
    // A member past the end although the directory is intact.
    let mut gap = bytes.clone();
    let data = find(&gap, b"/data/0");
    gap.drain(data + 100..data + 1100);
    let err = open_error("gap", &gap);
    assert!(err.contains("damaged") || err.contains("truncated"), "{err}");

    let mut no_pickle = bytes.clone();
    while let Some(at) = no_pickle.windows(8).position(|w| w == b"data.pkl") {
        no_pickle[at + 7] = b'x';
    }
    let err = open_error("no-pickle", &no_pickle);
    assert!(err.contains("without `<name>/data.pkl`"), "{err}");

    let err = open_error("not-zip", &bytes[4..]);
    assert!(err.contains("not a torch.save zip archive"), "{err}");
}

#[test]
fn pickle_errors_name_the_byte_and_opcode() {
    let bytes = base();
    let start = find(&bytes, b"\x80\x02}");
    let mut unknown = bytes.clone();
    unknown[start + 2] = 0xff;
    let err = open_error("opcode", &unknown);
    assert!(err.contains("data.pkl`: byte 2 (opcode 0xff)") && err.contains("not one torch.save writes"), "{err}");

    let mut protocol = bytes.clone();
    protocol[start + 1] = 4;
    let err = open_error("protocol", &protocol);
    assert!(err.contains("pickle protocol 4"), "{err}");

    let mut big = bytes;
    let order = find(&big, b"little");
    big[order..order + 6].copy_from_slice(b"big\0\0\0");
    let err = open_error("byteorder", &big);
    assert!(err.contains("byteorder"), "{err}");
}

/// `convert` of every twin: the output loads to the same tensors; a small shard size gives
/// shards and an index; the configs and tokenizer are copied.
#[test]
fn convert_round_trip() {
    let dir = scratch("convert");
    for (i, (bin, _)) in TWINS.iter().enumerate() {
        let out = dir.join(format!("out{i}"));
        let options = ConvertOptions { shard_bytes: 5_000_000_000, force: false };
        let done = convert(&fixture(bin), &out, &options, &Silent).unwrap();
        assert_eq!(done.weight_files, ["model.safetensors"], "{bin}");
        let a = WeightStore::open_dir(&out).unwrap();
        assert_eq!(a.files(), [out.join("model.safetensors")]);
        assert_same_tensors(&a, &WeightStore::open_dir(&fixture(bin)).unwrap(), bin);
        assert!(out.join("config.json").is_file());
    }
    let skipped = convert(&fixture("torch_bin/original"), &dir.join("orig"), &small(), &Silent).unwrap().skipped_dirs;
    assert_eq!(skipped, [fixture("torch_bin/original/video_tower")]);

    let out = dir.join("sharded");
    let counted = Counted::default();
    let done = convert(&fixture("torch_bin/llama-f32"), &out, &small(), &counted).unwrap();
    assert_eq!(*counted.0.lock().unwrap(), (1, 21, 21, 1), "(starts, total, steps, finishes)");
    assert!(done.weight_files.len() > 3, "{:?}", done.weight_files);
    assert_eq!(done.weight_files.last().unwrap(), "model.safetensors.index.json");
    assert_eq!(done.copied, ["config.json", "generation_config.json", "tokenizer.json", "tokenizer_config.json"]);
    let store = WeightStore::open_dir(&out).unwrap();
    assert_eq!(store.files()[0], out.join("model.safetensors.index.json"));
    assert_same_tensors(&store, &WeightStore::open_dir(&fixture("llama/f32-gqa")).unwrap(), "sharded");
    let index: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("model.safetensors.index.json")).unwrap()).unwrap();
    assert_eq!(index["metadata"]["total_size"], done.bytes);
    assert_eq!(logits(&out, &[1, 2, 3]), logits(&fixture("llama/f32-gqa"), &[1, 2, 3]));
}

/// Counts progress reports: (starts, announced total, steps, finishes).
#[derive(Default)]
struct Counted(std::sync::Mutex<(u64, u64, u64, u64)>);

impl Progress for Counted {
    fn start(&self, _what: &str, total: u64) {
        let mut c = self.0.lock().unwrap();
        (c.0, c.1) = (c.0 + 1, total);
    }
    fn advance(&self, steps: u64, _detail: &str) {
        self.0.lock().unwrap().2 += steps;
    }
    fn finish(&self) {
        self.0.lock().unwrap().3 += 1;
    }
}

fn small() -> ConvertOptions {
    ConvertOptions { shard_bytes: 60_000, force: false }
}

#[test]
fn convert_cli_refuses_to_overwrite_without_force() {
    let dir = scratch("convert-cli");
    let out: PathBuf = dir.join("out");
    let model = fixture("torch_bin/llama-bf16-sharded");
    let args = |extra: &[&str]| {
        let mut a = vec!["convert", "--model", model.to_str().unwrap(), "--out", out.to_str().unwrap()];
        a.extend_from_slice(extra);
        a.into_iter().map(str::to_owned).collect::<Vec<String>>()
    };
    let run_ok = |a: Vec<String>| ragdrive_ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let printed = run_ok(args(&["--shard-size", "50KB"]));
    assert!(printed.contains("model.safetensors.index.json"), "{printed}");
    let again: Vec<String> = args(&[]);
    let err = ragdrive_fails(&again.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(err.contains("--force"), "{err}");
    run_ok(args(&["--force"]));
    let files: Vec<String> =
        std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert!(files.contains(&"model.safetensors".to_string()) && !files.iter().any(|f| f.contains("-of-")), "{files:?}");
    assert!(std::fs::read_dir(&dir).unwrap().all(|e| !e.unwrap().file_name().to_string_lossy().starts_with(".tmp-")));
    let err =
        ragdrive_fails(&["convert", "--model", model.to_str().unwrap(), "--out", "/tmp/x", "--shard-size", "5XB"]);
    assert!(err.contains("unknown unit"), "{err}");
}
