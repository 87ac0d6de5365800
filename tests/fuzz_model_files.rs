//! Bounded, seeded mutation fuzzing of the model-file parsers, starting from the valid
//! fixture files: safetensors headers (`WeightStore::open_files`), `config.json`
//! (`ModelDir::open` on a copy of a fixture directory, then loading and one decoding step
//! where it opens), `tokenizer.json` (through `LanguageModel::load`) and the shard index
//! (`WeightStore::open_dir`), PyTorch `.bin` archives (`WeightStore::open_files`: the zip
//! directory and the restricted unpickler). Mutations: bit flips, truncations, spans deleted or repeated,
//! length fields that lie, huge or negative numbers in shape fields, 1e300 and NaN in config
//! numbers, values of the wrong type, fields removed.
//!
//! Property, per attempt: an error or a valid value, never a panic, and at most
//! [`PEAK_LIMIT`] bytes of host memory allocated on top of what was live before (a counting
//! global allocator; the fuzz tests hold one lock, so the count is theirs). A failing input
//! is written to the temp directory and named in the panic. The iteration counts keep the
//! binary well under a minute in release on 2 cores; `RAGDRIVE_FUZZ_ITERS=N` runs N
//! attempts per target instead.

mod common;
use common::{copy_dir, ctx, fixture, scratch};

#[path = "common/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::CountingAlloc;

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc::new();

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use ragdrive::gpu::WeightFormat;
use ragdrive::models::llama::{LanguageModel, Sampling, Segment, Session};
use ragdrive::models::model_dir::ModelDir;
use ragdrive::models::vision::VisionModel;
use ragdrive::progress::Silent;
use ragdrive::weights::WeightStore;
use ragdrive_core::rng::SplitMix64;
use serde_json::{json, Value};

/// Host bytes one attempt may allocate beyond what was live when it started.
const PEAK_LIMIT: usize = 256 << 20;

/// The seed of every target's generator (each target mixes in its own name).
const SEED: u64 = 0x5EED_2024_F022;

/// The fuzz tests measure the whole process's allocations: one runs at a time.
static SERIAL: Mutex<()> = Mutex::new(());

/// Attempts per target: `default`, or `RAGDRIVE_FUZZ_ITERS`.
fn iterations(default: usize) -> usize {
    std::env::var("RAGDRIVE_FUZZ_ITERS").ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// One target's attempts: each checked, and counted for the report.
struct Campaign {
    target: &'static str,
    /// Where a failing input is kept.
    dir: PathBuf,
    attempts: usize,
    valid: usize,
    max_peak: usize,
}

impl Campaign {
    fn new(target: &'static str, dir: &Path) -> Self {
        Self { target, dir: dir.to_path_buf(), attempts: 0, valid: 0, max_peak: 0 }
    }

    /// Runs `attempt` on `input`, asserting it neither panics nor allocates more than
    /// [`PEAK_LIMIT`]; a failing input is kept for reproduction.
    fn check<T>(&mut self, input: &[u8], attempt: impl FnOnce() -> anyhow::Result<T>) {
        let i = self.attempts;
        ALLOC.reset_peak();
        let base = ALLOC.live();
        let outcome = catch_unwind(AssertUnwindSafe(attempt));
        let peak = ALLOC.peak().saturating_sub(base);
        let failure = match &outcome {
            Err(_) => Some("panicked".to_string()),
            Ok(_) if peak > PEAK_LIMIT => Some(format!("allocated {peak} bytes (limit {PEAK_LIMIT})")),
            Ok(_) => None,
        };
        if let Some(failure) = failure {
            let keep = self.dir.join(format!("failing-{i}"));
            std::fs::write(&keep, input).unwrap();
            panic!("{}: attempt {i} (seed {SEED:#x}) {failure}; input kept at {}", self.target, keep.display());
        }
        self.attempts += 1;
        self.valid += matches!(outcome, Ok(Ok(_))) as usize;
        self.max_peak = self.max_peak.max(peak);
    }
}

impl Drop for Campaign {
    /// Prints what the target did (shown with `--nocapture`).
    fn drop(&mut self) {
        eprintln!(
            "{}: {} attempts, seed {SEED:#x}: {} valid, {} errors, peak {} KiB allocated by one attempt",
            self.target,
            self.attempts,
            self.valid,
            self.attempts - self.valid,
            self.max_peak >> 10
        );
    }
}

/// Seeded mutations of bytes and JSON.
struct Mutator {
    rng: SplitMix64,
}

/// Numbers that break size arithmetic, JSON number parsing or float validation.
const NUMBERS: &[&str] = &[
    "0",
    "-1",
    "1",
    "3",
    "65535",
    "4294967296",
    "18446744073709551615",
    "18446744073709551616",
    "99999999999999999999999999",
    "1e300",
    "-1e300",
    "1e-300",
    "NaN",
    "Infinity",
    "0.5",
    "-0",
];

impl Mutator {
    fn new(target: &str) -> Self {
        let salt = target.bytes().fold(0u64, |h, b| h.wrapping_mul(31).wrapping_add(b as u64));
        Self { rng: SplitMix64::new(SEED ^ salt) }
    }

    fn below(&mut self, n: usize) -> usize {
        self.rng.below(n.max(1))
    }

    fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }

    /// One byte-level edit of `bytes` within `range` (bit flips, a truncation, a span deleted,
    /// repeated or overwritten with random bytes).
    fn bytes(&mut self, bytes: &mut Vec<u8>, range: std::ops::Range<usize>) {
        let len = range.end.min(bytes.len()).saturating_sub(range.start);
        if len == 0 {
            return;
        }
        let at = range.start + self.below(len);
        let span = 1 + self.below(16.min(bytes.len() - at));
        match self.below(5) {
            0 => {
                for _ in 0..1 + self.below(4) {
                    let i = range.start + self.below(len);
                    bytes[i] ^= 1 << self.below(8);
                }
            }
            1 => bytes.truncate(at),
            2 => {
                bytes.drain(at..at + span);
            }
            3 => {
                let copy = bytes[at..at + span].to_vec();
                bytes.splice(at..at, copy);
            }
            _ => {
                for b in &mut bytes[at..at + span] {
                    *b = self.rng.next_u64() as u8;
                }
            }
        }
    }

    /// One edit of JSON text: a number replaced by one of [`NUMBERS`], or a byte-level edit.
    fn json_text(&mut self, text: &mut String) {
        let numbers: Vec<(usize, usize)> = number_spans(text);
        if !numbers.is_empty() && self.below(2) == 0 {
            let (start, end) = *self.pick(&numbers);
            let replacement = *self.pick(NUMBERS);
            text.replace_range(start..end, replacement);
        } else {
            let mut bytes = std::mem::take(text).into_bytes();
            let len = bytes.len();
            self.bytes(&mut bytes, 0..len);
            *text = String::from_utf8_lossy(&bytes).into_owned();
        }
    }

    /// One structural edit of a JSON value: a field removed, or a value replaced by another
    /// kind or by an extreme number.
    fn json_value(&mut self, value: &mut Value) {
        let mut paths = Vec::new();
        collect_paths(value, &mut Vec::new(), &mut paths);
        let Some(path) = paths.get(self.below(paths.len())).cloned() else {
            return;
        };
        let replacements = [
            json!(0),
            json!(-1),
            json!(1),
            json!(1e300),
            json!(1e-300),
            json!(u64::MAX),
            json!(1u64 << 32),
            json!(1u64 << 40),
            json!(0.5),
            json!("x"),
            Value::Null,
            json!([]),
            json!({}),
            json!(true),
        ];
        let remove = self.below(4) == 0;
        let replacement = self.pick(&replacements).clone();
        let (last, parent) = path.split_last().expect("paths are never empty");
        let Some(parent) = pointer_mut(value, parent) else {
            return;
        };
        match (parent, last) {
            (Value::Object(map), Key::Field(k)) if remove => {
                map.remove(k);
            }
            (Value::Array(items), Key::Index(i)) if remove => {
                items.remove(*i);
            }
            (Value::Object(map), Key::Field(k)) => {
                map.insert(k.clone(), replacement);
            }
            (Value::Array(items), Key::Index(i)) => items[*i] = replacement,
            _ => {}
        }
    }

    /// A mutated copy of the JSON text `base`: 1 to 3 structural or textual edits, and now
    /// and then a byte order mark in front.
    fn json(&mut self, base: &str) -> String {
        let mut value: Value = serde_json::from_str(base).expect("fixture JSON parses");
        let edits = 1 + self.below(3);
        let textual = self.below(3) == 0;
        if !textual {
            for _ in 0..edits {
                self.json_value(&mut value);
            }
        }
        let mut text = serde_json::to_string_pretty(&value).unwrap();
        if textual {
            for _ in 0..edits {
                self.json_text(&mut text);
            }
        }
        if self.below(8) == 0 {
            text.insert(0, '\u{feff}');
        }
        text
    }

    /// A mutated copy of the torch.save archive `base`: one to three byte-level edits of its
    /// pickle, of its central directory and end records (the last 512 bytes), or anywhere.
    fn torch_bin(&mut self, base: &[u8]) -> Vec<u8> {
        let pickle = base.windows(2).position(|w| w == b"\x80\x02").expect("a pickle");
        let ranges = [pickle..pickle + 512, base.len().saturating_sub(512)..base.len(), 0..base.len()];
        let mut out = base.to_vec();
        for _ in 0..1 + self.below(3) {
            let range = self.pick(&ranges).clone();
            self.bytes(&mut out, range);
        }
        out
    }

    /// A mutated copy of the safetensors file `base`: edits of the header text (keeping the
    /// length field right, so that the checks behind it are reached), a length field that
    /// lies, or byte-level edits of the header region and truncations.
    fn safetensors(&mut self, base: &[u8]) -> Vec<u8> {
        let n = u64::from_le_bytes(base[..8].try_into().unwrap()) as usize;
        let (header, data) = (std::str::from_utf8(&base[8..8 + n]).unwrap(), &base[8 + n..]);
        let with_header = |text: &str| {
            let mut out = (text.len() as u64).to_le_bytes().to_vec();
            out.extend(text.as_bytes());
            out.extend(data);
            out
        };
        match self.below(5) {
            0 => {
                // Structural edits: fields removed, shapes and offsets made extreme, other kinds.
                let mut value: Value = serde_json::from_str(header).unwrap();
                for _ in 0..1 + self.below(3) {
                    self.json_value(&mut value);
                }
                with_header(&value.to_string())
            }
            1 => {
                // Another dtype: mostly one of the same size (a valid file, read another
                // way), else a wrong or unknown one.
                let mut text = header.to_string();
                for _ in 0..1 + self.below(3) {
                    let found: Vec<(usize, &str)> =
                        text.match_indices("\"F32\"").chain(text.match_indices("\"F16\"")).collect();
                    let Some(&(at, old)) = found.get(self.below(found.len())) else {
                        break;
                    };
                    let same: &[&str] =
                        if old == "\"F32\"" { &["\"I32\"", "\"U32\""] } else { &["\"BF16\"", "\"I16\""] };
                    let other = ["\"F64\"", "\"I8\"", "\"BOOL\"", "\"F4\"", "\"F6_E2M3\"", "\"XX\"", "7"];
                    let dtype = if self.below(3) > 0 { *self.pick(same) } else { *self.pick(&other) };
                    text.replace_range(at..at + 5, dtype);
                }
                with_header(&text)
            }
            2 => {
                let mut text = header.to_string();
                for _ in 0..1 + self.below(3) {
                    self.json_text(&mut text);
                }
                with_header(&text)
            }
            3 => {
                let mut out = base.to_vec();
                let lies = [u64::MAX, 1 << 63, n as u64 + 1, n as u64 - 1, base.len() as u64, 0, 100_000_001];
                let lie = *self.pick(&lies);
                out[..8].copy_from_slice(&lie.to_le_bytes());
                out
            }
            _ => {
                let mut out = base.to_vec();
                for _ in 0..1 + self.below(3) {
                    self.bytes(&mut out, 0..8 + n);
                }
                out
            }
        }
    }
}

/// A step of a path into a JSON value.
#[derive(Clone, Debug)]
enum Key {
    Field(String),
    Index(usize),
}

/// Every path to a value inside `value` (not the root itself).
fn collect_paths(value: &Value, prefix: &mut Vec<Key>, out: &mut Vec<Vec<Key>>) {
    let children: Vec<(Key, &Value)> = match value {
        Value::Object(map) => map.iter().map(|(k, v)| (Key::Field(k.clone()), v)).collect(),
        Value::Array(items) => items.iter().enumerate().map(|(i, v)| (Key::Index(i), v)).collect(),
        _ => return,
    };
    for (key, child) in children {
        prefix.push(key);
        out.push(prefix.clone());
        collect_paths(child, prefix, out);
        prefix.pop();
    }
}

fn pointer_mut<'v>(value: &'v mut Value, path: &[Key]) -> Option<&'v mut Value> {
    path.iter().try_fold(value, |v, key| match (v, key) {
        (Value::Object(map), Key::Field(k)) => map.get_mut(k),
        (Value::Array(items), Key::Index(i)) => items.get_mut(*i),
        _ => None,
    })
}

/// Byte ranges of the number literals of JSON text (outside strings).
fn number_spans(text: &str) -> Vec<(usize, usize)> {
    let bytes = text.as_bytes();
    let mut spans = Vec::new();
    let (mut i, mut in_string) = (0, false);
    while i < bytes.len() {
        let b = bytes[i];
        if in_string {
            match b {
                b'\\' => i += 1,
                b'"' => in_string = false,
                _ => {}
            }
        } else if b == b'"' {
            in_string = true;
        } else if b == b'-' || b.is_ascii_digit() {
            let start = i;
            while i < bytes.len() && matches!(bytes[i], b'0'..=b'9' | b'-' | b'+' | b'.' | b'e' | b'E') {
                i += 1;
            }
            spans.push((start, i));
            continue;
        }
        i += 1;
    }
    spans
}

/// Reads every tensor of `store` the way the models do (floats as f32, integers as i64).
fn read_all(store: &WeightStore) -> anyhow::Result<()> {
    let names: Vec<String> = store.names().map(str::to_owned).collect();
    for name in names {
        let shape = store.shape(&name).expect("listed tensor");
        if store.f32(&name, &shape).is_err() {
            store.ints(&name)?;
        }
    }
    Ok(())
}

#[test]
fn safetensors_headers() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("fuzz-safetensors");
    let bases: Vec<Vec<u8>> = [
        "llama/f16/model.safetensors",
        "llama/f16/ids_file.safetensors",
        "languagebind/video-tower/model.safetensors",
        "video_llava/hf/ids_file.safetensors",
    ]
    .iter()
    .map(|f| std::fs::read(fixture(f)).unwrap())
    .collect();
    let mut m = Mutator::new("safetensors");
    let mut campaign = Campaign::new("safetensors headers", &dir);
    let path = dir.join("model.safetensors");
    for i in 0..iterations(4000) {
        let input = m.safetensors(&bases[i % bases.len()]);
        std::fs::write(&path, &input).unwrap();
        campaign.check(&input, || read_all(&WeightStore::open_files(std::slice::from_ref(&path))?));
    }
}

#[test]
fn torch_bin_archives() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("fuzz-torch-bin");
    let bases: Vec<Vec<u8>> = [
        "torch_bin/llama-bf16-sharded/pytorch_model-00004-of-00004.bin",
        "torch_bin/zip64.bin",
        "torch_bin/original/video_tower/pytorch_model.bin",
    ]
    .iter()
    .map(|f| std::fs::read(fixture(f)).unwrap())
    .collect();
    let mut m = Mutator::new("torch bin");
    let mut campaign = Campaign::new("torch .bin archives", &dir);
    let path = dir.join("pytorch_model.bin");
    for i in 0..iterations(3000) {
        let input = m.torch_bin(&bases[i % bases.len()]);
        std::fs::write(&path, &input).unwrap();
        campaign.check(&input, || read_all(&WeightStore::open_files(std::slice::from_ref(&path))?));
    }
}

/// Opens `dir` and, where it opens, loads what it holds and runs one decoding step (a
/// context of 8) and one video through the tower.
fn open_and_run(dir: &Path) -> anyhow::Result<()> {
    let model = ModelDir::open(dir, None)?;
    if model.text().is_ok() {
        let lm = LanguageModel::load(ctx(), &model, WeightFormat::F32, &Silent)?;
        let mut session = Session::new(ctx(), &lm.model, 8, Sampling::default())?;
        session.prefill(&[Segment::Tokens(&[1, 2])])?;
        session.next_token()?;
    }
    if model.vision().is_ok() {
        let vision = VisionModel::load(ctx(), &model, WeightFormat::F32)?;
        let cfg = &vision.tower.cfg;
        let frames = cfg.frames_per_video();
        let pixels = vec![0.5f32; frames * cfg.num_channels * cfg.image_size * cfg.image_size];
        vision.tower.forward(ctx(), &pixels, frames)?;
    }
    Ok(())
}

/// Copies of the fixture directories `names` under `dir`, with their config texts.
fn fixture_copies(dir: &Path, names: &[&str]) -> Vec<(PathBuf, String)> {
    names
        .iter()
        .map(|name| {
            let copy = dir.join(name.replace('/', "-"));
            copy_dir(&fixture(name), &copy);
            let text = std::fs::read_to_string(copy.join("config.json")).unwrap();
            (copy, text)
        })
        .collect()
}

#[test]
fn config_json() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("fuzz-config");
    let copies = fixture_copies(
        &dir,
        &["llama/f16", "llama/bf16-tied", "video_llava/hf", "video_llava/original", "languagebind/video-tower"],
    );
    let mut m = Mutator::new("config.json");
    let mut campaign = Campaign::new("config.json", &dir);
    for i in 0..iterations(800) {
        let (copy, base) = &copies[i % copies.len()];
        let input = m.json(base);
        std::fs::write(copy.join("config.json"), &input).unwrap();
        campaign.check(input.as_bytes(), || open_and_run(copy));
    }
}

#[test]
fn tokenizer_json() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("fuzz-tokenizer");
    let (copy, _) = fixture_copies(&dir, &["llama/f32-gqa"]).remove(0);
    let base = std::fs::read_to_string(copy.join("tokenizer.json")).unwrap();
    let model = ModelDir::open(&copy, None).unwrap();
    let mut m = Mutator::new("tokenizer.json");
    let mut campaign = Campaign::new("tokenizer.json", &dir);
    for _ in 0..iterations(1200) {
        let input = m.json(&base);
        std::fs::write(copy.join("tokenizer.json"), &input).unwrap();
        campaign.check(input.as_bytes(), || {
            let lm = LanguageModel::load(ctx(), &model, WeightFormat::F32, &Silent)?;
            let ids = lm.encode("A road, 3 cars\nand a 🦙.", true)?;
            lm.decode(&ids)
        });
    }
}

#[test]
fn shard_index() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("fuzz-index");
    let (copy, _) = fixture_copies(&dir, &["llama/f32-gqa"]).remove(0);
    let index = copy.join("model.safetensors.index.json");
    let base = std::fs::read_to_string(&index).unwrap();
    let mut m = Mutator::new("shard index");
    let mut campaign = Campaign::new("shard index", &dir);
    for _ in 0..iterations(2500) {
        let input = m.json(&base);
        std::fs::write(&index, &input).unwrap();
        campaign.check(input.as_bytes(), || read_all(&WeightStore::open_dir(&copy)?));
    }
}
