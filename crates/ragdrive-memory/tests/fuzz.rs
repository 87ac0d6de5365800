//! Bounded mutation fuzzing of every parser of a memory's files: MANIFEST, segment data
//! files, embedding files and video cache files (and the little-endian codec they share).
//! Each target starts from files this crate wrote, mutates one of them (and, most of the
//! time, seals it again: recomputes its checksums, and the lengths the manifest records,
//! so that the mutation reaches the checks behind them), then opens and verifies the
//! memory. The property: an error, or a memory whose every promise holds; never a panic,
//! and never more than 64 MiB plus 16 bytes per input byte allocated at once.
//!
//! `RAGDRIVE_FUZZ_ITERS=N` runs N cases per target, `RAGDRIVE_FUZZ_SEED` changes the seed.

mod common;

use common::layout::*;
use common::*;
use ragdrive_core::fuzz::{default_bound, write_case, CountingAlloc, Mutator, Target, Verdict};
use ragdrive_core::progress::Silent;
use ragdrive_core::prompt_markers::find_forbidden;
use ragdrive_memory::{DuplicatePolicy, Memory, VideoCache};
use serde_json::Value;
use std::path::{Path, PathBuf};

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

/// Cases per target in the default (CI) run.
const CASES: u64 = 20_000;

/// A memory of two segments (the first with a dead row) and a video cache entry.
struct Sample {
    _scratch: Scratch,
    dir: PathBuf,
    manifest: Vec<u8>,
    segment: PathBuf,
    embeddings: PathBuf,
}

fn sample(tag: &str) -> Sample {
    let scratch = Scratch::new(tag);
    let dir = scratch.mem();
    let mut mem = Memory::create(&dir, header()).unwrap();
    mem.append(&[entry("a", 1), entry("b", 2)], DuplicatePolicy::Refuse, &Silent).unwrap();
    mem.append(&[entry("c", 3), entry("a", 4)], DuplicatePolicy::Replace, &Silent).unwrap();
    let first = |part: &str| {
        let name = file_names(&dir).into_iter().find(|n| n.starts_with("seg-00000001") && n.contains(part)).unwrap();
        dir.join(name)
    };
    Sample {
        manifest: std::fs::read(dir.join("MANIFEST")).unwrap(),
        segment: first(".data"),
        embeddings: first(".emb-"),
        dir,
        _scratch: scratch,
    }
}

/// The MANIFEST with the first segment's `field` (`data_len` or `embeddings_len`) set
/// to `len`, sealed.
fn manifest_recording(manifest: &[u8], field: &str, len: usize) -> Vec<u8> {
    let mut body: Value = serde_json::from_slice(&manifest[MANIFEST_PREAMBLE_LEN..]).unwrap();
    body["segments"][0][field] = Value::from(len);
    let mut out = manifest[..MANIFEST_PREAMBLE_LEN].to_vec();
    out.extend(serde_json::to_vec_pretty(&body).unwrap());
    seal_manifest(&mut out);
    out
}

/// Opens and verifies the memory in `dir`, checking every promise of an accepted one.
fn judge(dir: &Path) -> Verdict {
    let Ok(mem) = Memory::open(dir) else {
        return Verdict::Refused;
    };
    let (n, h) = (mem.len(), mem.header().clone());
    if mem.records().len() != n
        || mem.embeddings().len() != n * h.embedding_dim as usize
        || mem.retrieval_inputs().len() != n * h.retrieval_input_dim as usize
    {
        return Verdict::Invalid(format!("{n} entries but inconsistent tables (header {h:?})"));
    }
    if let Some(i) = (0..n).find(|&i| mem.find_id(&mem.record(i).id) != Some(i)) {
        return Verdict::Invalid(format!("entry {i} is not found by its id"));
    }
    if mem.verify(&Silent).is_err() {
        return Verdict::Refused;
    }
    // What verify passes is usable: finite numbers, prompt-safe texts.
    for (i, r) in mem.records().iter().enumerate() {
        if let Some(bad) = r.signals.to_flat().iter().find(|v| !v.is_finite()) {
            return Verdict::Invalid(format!("verify passed entry {:?} with signal {bad}", r.id));
        }
        if let Some(marker) = find_forbidden(&r.action).or(find_forbidden(&r.justification)) {
            return Verdict::Invalid(format!("verify passed entry {:?} with {marker:?} in its texts", r.id));
        }
        if mem.embedding(i).iter().chain(mem.retrieval_input(i)).any(|v| !v.is_finite()) {
            return Verdict::Invalid(format!("verify passed entry {:?} with a non-finite embedding or input", r.id));
        }
    }
    Verdict::Accepted
}

fn report(report: ragdrive_core::fuzz::Report) {
    println!("{report}");
}

#[test]
fn fuzz_manifest() {
    let s = sample("fuzz-manifest");
    let fields = [12, 20];
    let target = Target { name: "memory-manifest", default_iterations: CASES, bound: &default_bound };
    report(target.run(
        |m: &mut Mutator| {
            let mut bytes = m.mutate(&s.manifest, &fields);
            if m.rng().below(4) > 0 {
                seal_manifest(&mut bytes);
            }
            bytes
        },
        |bytes| {
            write_case(&s.dir.join("MANIFEST"), bytes);
            judge(&s.dir)
        },
    ));
}

/// How to mutate one kind of file.
struct FileKind<'a> {
    /// Offsets of the file's integer and float fields.
    fields: &'a [usize],
    /// Recomputes the file's checksums.
    seal: fn(&mut [u8]),
    /// The manifest field that, most of the time, records the mutated file's new length,
    /// so that insertions and deletions get past the length check.
    record: Option<&'a str>,
}

/// Mutates the sample's file at `path` as `kind` says and judges the memory with `judge`.
fn fuzz_file(target: Target, s: &Sample, path: &Path, kind: FileKind, judge: impl Fn(&Path) -> Verdict) {
    let FileKind { fields, seal, record } = kind;
    let original = std::fs::read(path).unwrap();
    report(target.run(
        |m: &mut Mutator| {
            let mut bytes = m.mutate(&original, fields);
            if m.rng().below(4) > 0 {
                seal(&mut bytes);
            }
            let manifest = match record {
                Some(field) if m.rng().below(4) > 0 && bytes.len() != original.len() => {
                    manifest_recording(&s.manifest, field, bytes.len())
                }
                _ => s.manifest.clone(),
            };
            write_case(&s.dir.join("MANIFEST"), &manifest);
            bytes
        },
        |bytes| {
            write_case(path, bytes);
            judge(&s.dir)
        },
    ));
    std::fs::write(path, original).unwrap();
    std::fs::write(s.dir.join("MANIFEST"), &s.manifest).unwrap();
}

#[test]
fn fuzz_segment() {
    let s = sample("fuzz-segment");
    let bytes = std::fs::read(&s.segment).unwrap();
    let (meta, _) = segment_meta(&bytes);
    let footer = bytes.len() - SEGMENT_FOOTER_LEN;
    let signals = first_row_signals(&bytes);
    let input = first_row_retrieval_input(&bytes);
    let fields = [
        12,
        footer,
        footer + 8,
        footer + 16,
        meta,
        signals,
        signals + 8 * 9,
        input - 4,
        input,
        input + 4 * INPUT_DIM as usize,
        input + 4 * INPUT_DIM as usize + 12,
        input + 4 * INPUT_DIM as usize + 20,
    ];
    let target = Target { name: "memory-segment", default_iterations: CASES, bound: &default_bound };
    let kind = FileKind { fields: &fields, seal: seal_segment, record: Some("data_len") };
    fuzz_file(target, &s, &s.segment, kind, judge);
}

#[test]
fn fuzz_embeddings() {
    let s = sample("fuzz-embeddings");
    let fields = [8, 12, 16, EMB_HEADER_LEN, EMB_HEADER_LEN + 4 * DIM as usize];
    let records = Memory::open(&s.dir).unwrap().records().to_vec();
    let target = Target { name: "memory-embeddings", default_iterations: CASES, bound: &default_bound };
    // Only an embedding file is damaged: the memory always opens for re-embedding, with
    // every record intact.
    fuzz_file(target, &s, &s.embeddings, FileKind { fields: &fields, seal: seal_embeddings, record: None }, |dir| {
        match Memory::open_for_reembed(dir) {
            Ok(m) if m.records() == records => judge(dir),
            Ok(_) => Verdict::Invalid("records changed".into()),
            Err(e) => Verdict::Invalid(format!("cannot open for re-embedding: {e}")),
        }
    });
}

#[test]
fn fuzz_video_cache() {
    let scratch = Scratch::new("fuzz-cache");
    let mem = Memory::create(scratch.mem(), header()).unwrap();
    let cache = VideoCache::new(mem.dir());
    let (rows, width) = (3u32, 5u32);
    cache.put("clip-a", "model-1", rows, width, &values(3, 15)).unwrap();
    let fp_dir = std::fs::read_dir(mem.dir().join("cache")).unwrap().next().unwrap().unwrap().path();
    let file = std::fs::read_dir(&fp_dir).unwrap().next().unwrap().unwrap().path();
    let original = std::fs::read(&file).unwrap();
    let fields = [8, 12, 16, 20, 30];
    let target = Target { name: "memory-video-cache", default_iterations: CASES, bound: &default_bound };
    report(target.run(
        |m: &mut Mutator| {
            let mut bytes = m.mutate(&original, &fields);
            if m.rng().below(4) > 0 {
                seal_cache(&mut bytes);
            }
            bytes
        },
        |bytes| {
            write_case(&file, bytes);
            match cache.get("clip-a", "model-1") {
                None => Verdict::Refused,
                Some(v) if v.data.len() == v.rows as usize * v.width as usize => Verdict::Accepted,
                Some(v) => Verdict::Invalid(format!("{} values for {} x {}", v.data.len(), v.rows, v.width)),
            }
        },
    ));
}
