//! `ragdrive inspect --json` on the fixtures: the layout, the parts with their tensor and
//! parameter counts, the context, a clip's video rows, the weight memory per format, and
//! the warnings (unused tensors, a missing tokenizer, LoRA settings without adapters).

mod common;
use common::{copy_dir, fixture, ragdrive_fails, ragdrive_ok, scratch};

use std::path::Path;

use serde_json::Value;

fn inspect(dir: &Path) -> Value {
    let out = ragdrive_ok(&["inspect", "--json", "--model", dir.to_str().unwrap()]);
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}"))
}

const KEYS: [&str; 8] =
    ["model", "layout", "parts", "defaulted", "context", "video_rows_per_clip", "memory_bytes", "warnings"];

/// Checks the top-level keys and returns (tensors, parameters) of `part` (None: absent).
fn part(report: &Value, name: &str) -> Option<(u64, u64)> {
    let keys: Vec<&str> = report.as_object().unwrap().keys().map(String::as_str).collect();
    assert_eq!(keys.len(), KEYS.len(), "{keys:?}");
    assert!(KEYS.iter().all(|k| keys.contains(k)), "{keys:?}");
    let p = &report["parts"][name];
    (!p.is_null()).then(|| (p["tensors"].as_u64().unwrap(), p["parameters"].as_u64().unwrap()))
}

fn warnings(report: &Value) -> Vec<String> {
    report["warnings"].as_array().unwrap().iter().map(|w| w.as_str().unwrap().to_string()).collect()
}

#[test]
fn llama_decoder_alone() {
    let r = inspect(&fixture("llama/f32-gqa"));
    assert_eq!(r["layout"], "llama");
    assert_eq!(part(&r, "decoder"), Some((21, 102420)));
    assert_eq!((part(&r, "tower"), part(&r, "projector")), (None, None));
    assert_eq!(r["parts"]["tokenizer"], "tokenizer.json");
    assert_eq!(r["parts"]["decoder"]["dtypes"], serde_json::json!(["F32"]));
    assert_eq!(r["context"], 256);
    assert!(r["video_rows_per_clip"].is_null());
    assert_eq!(r["memory_bytes"]["f32"], 4 * 102420);
    let f16 = r["memory_bytes"]["f16"].as_u64().unwrap();
    assert!(f16 < 4 * 102420 && f16 > 2 * 102420, "matrices in f16, vectors in f32: {f16}");
    let (q8, q4) = (r["memory_bytes"]["q8_0"].as_u64().unwrap(), r["memory_bytes"]["q4_0"].as_u64().unwrap());
    // Rows of 60 and 97 values pad to 64 and 128 (whole blocks of 32), so each q format
    // takes more than its 8.5 / 4.5 bits here, and still less than the format above it.
    assert!(q4 < q8 && q8 < f16, "q8_0 {q8}, q4_0 {q4}, f16 {f16}");
    assert!(warnings(&r).is_empty(), "{:?}", warnings(&r));
}

#[test]
fn hf_video_llava_parts_and_its_unused_image_tower() {
    let r = inspect(&fixture("video_llava/hf"));
    assert_eq!(r["layout"], "hf_video_llava");
    assert_eq!(part(&r, "decoder"), Some((21, 122944)));
    assert_eq!(part(&r, "tower"), Some((55, 39503)));
    assert_eq!(part(&r, "projector"), Some((4, 6272)));
    assert_eq!(r["video_rows_per_clip"], serde_json::json!({"frames": 8, "budget_rows": 8, "upstream_rows": 40}));
    assert_eq!(r["memory_bytes"]["f32"], 4 * (122944 + 39503 + 6272));
    let w = warnings(&r);
    assert!(w.len() == 1 && w[0].contains("55 unused tensors") && w[0].contains("image_tower.encoder"), "{w:?}");
}

#[test]
fn original_video_llava_counts_its_tower_directory() {
    let r = inspect(&fixture("video_llava/original"));
    assert_eq!(r["layout"], "original_video_llava");
    assert_eq!(part(&r, "decoder"), Some((21, 122944)));
    assert_eq!(part(&r, "tower"), Some((55, 39503)));
    assert_eq!(part(&r, "projector"), Some((4, 6272)));
    assert_eq!(r["context"], 256);
    assert!(warnings(&r).is_empty(), "{:?}", warnings(&r));
}

#[test]
fn languagebind_tower_alone() {
    let r = inspect(&fixture("languagebind/video-tower"));
    assert_eq!(r["layout"], "tower");
    assert_eq!(part(&r, "tower"), Some((88, 58400)));
    assert_eq!((part(&r, "decoder"), part(&r, "projector")), (None, None));
    assert_eq!(r["parts"]["tokenizer"], "none");
    assert!(r["context"].is_null());
    assert_eq!(r["video_rows_per_clip"]["upstream_rows"], 40);
    let w = warnings(&r);
    assert!(w.len() == 1 && w[0].contains("`visual_projection.*` (1)"), "{w:?}");
}

#[test]
fn a_missing_tokenizer_is_a_warning() {
    let dir = scratch("inspect-no-tokenizer");
    copy_dir(&fixture("llama/f32-gqa"), &dir);
    std::fs::remove_file(dir.join("tokenizer.json")).unwrap();
    let r = inspect(&dir);
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(r["parts"]["tokenizer"], "none");
    assert!(warnings(&r).iter().any(|w| w.contains("no tokenizer.json or tokenizer.model")), "{:?}", warnings(&r));
}

/// A SentencePiece `tokenizer.model` (the original Video-LLaVA ships only that) is the
/// directory's tokenizer, with no warning.
#[test]
fn a_tokenizer_model_is_the_tokenizer() {
    let dir = scratch("inspect-spm");
    copy_dir(&fixture("llama/f32-gqa"), &dir);
    std::fs::remove_file(dir.join("tokenizer.json")).unwrap();
    std::fs::copy(fixture("tokenizer/spm/tokenizer.model"), dir.join("tokenizer.model")).unwrap();
    std::fs::copy(fixture("tokenizer/spm/tokenizer_config.json"), dir.join("tokenizer_config.json")).unwrap();
    let r = inspect(&dir);
    assert_eq!(r["parts"]["tokenizer"], "tokenizer.model");
    assert!(warnings(&r).is_empty(), "{:?}", warnings(&r));
    // `legacy: false` is not what the conversion does: said, not silently ignored.
    std::fs::write(dir.join("tokenizer_config.json"), r#"{"legacy": false}"#).unwrap();
    let r = inspect(&dir);
    let _ = std::fs::remove_dir_all(&dir);
    let w = warnings(&r);
    assert!(w.len() == 1 && w[0].contains("tokenizer_config.json: legacy is false"), "{w:?}");
}

#[test]
fn lora_settings_without_adapters_are_a_warning() {
    let dir = scratch("inspect-lora");
    copy_dir(&fixture("languagebind/video-tower"), &dir);
    let config = std::fs::read_to_string(dir.join("config.json")).unwrap().replace("\"lora_r\": 0,", "\"lora_r\": 16,");
    std::fs::write(dir.join("config.json"), config).unwrap();
    let r = inspect(&dir);
    let _ = std::fs::remove_dir_all(&dir);
    assert!(warnings(&r).iter().any(|w| w.contains("lora_r") && w.contains("no LoRA tensors")), "{:?}", warnings(&r));
}

#[test]
fn text_report_and_errors() {
    let out = ragdrive_ok(&["inspect", "--model", fixture("video_llava/hf").to_str().unwrap()]);
    assert!(out.contains("hf_video_llava") && out.contains("tower: 55 tensors") && out.contains("warning:"), "{out}");
    let err = ragdrive_fails(&["inspect", "--model", "/nonexistent-model-dir"]);
    assert!(err.contains("config.json"), "{err}");
}
