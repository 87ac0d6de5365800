//! Video-LLaVA with a video spliced into the prompt, against HF
//! `VideoLlavaForConditionalGeneration` (fixtures/video_llava/hf, reference.json): full logits
//! and 16 greedy tokens, through both splicing paths (runs of `video_token_index` in the HF
//! port's ids; `<video>` in prompt text for the original layout), plus the errors.

mod common;
use common::{ctx, fixture};

use std::path::PathBuf;
use std::process::Command;

use ragdrive::gpu::WeightFormat;
use ragdrive::models::llama::{LanguageModel, Sampling, Session};
use ragdrive::models::multimodal::{positions, segments, LoadOptions, MultimodalModel, Part};
use ragdrive::models::video_features::VideoTokenBudget;
use ragdrive::progress::Silent;
use ragdrive::weights::WeightStore;

const PROMPT: &str = "USER: <video> What is the action of ego car? ASSISTANT:";

fn reference() -> WeightStore {
    WeightStore::open_files(&[fixture("video_llava/hf").join("reference.safetensors")]).unwrap()
}

fn open(name: &str) -> MultimodalModel {
    let options = LoadOptions::new(WeightFormat::F32, VideoTokenBudget::upstream());
    MultimodalModel::open(ctx(), &fixture(&format!("video_llava/{name}")), None, &options).unwrap()
}

fn ints(store: &WeightStore, name: &str) -> Vec<u32> {
    store.ints(name).unwrap().0.into_iter().map(|v| v as u32).collect()
}

/// max |a - b| / max |b|.
fn rel_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max) / scale
}

/// Logits for every position and 16 greedy tokens of `parts` with the reference video.
fn run(model: &MultimodalModel, parts: &[Part]) -> (Vec<f32>, Vec<u32>) {
    let r = reference();
    let pixels = r.f32("pixel_values_videos", &[1, 8, 3, 28, 28]).unwrap();
    let videos = model.encode_videos(ctx(), &pixels, 1).unwrap().rows;
    let n = positions(parts, model.rows_per_video());
    let mut session = Session::new(ctx(), &model.lm.model, n + 16, Sampling::default()).unwrap();
    session.prefill(&segments(parts, &videos).unwrap()).unwrap();
    let logits = session.logits(n).unwrap();
    let greedy = session.generate(16, &[], &|_| false, &mut |_| {}).unwrap();
    (logits, greedy)
}

#[test]
fn hf_port_ids_with_a_video_run_match_transformers() {
    let mut model = open("hf");
    let r = reference();
    let parts = model.id_parts(&ints(&r, "ids")).unwrap();
    assert_eq!(parts.len(), 3, "text, video, text");
    let (logits, greedy) = run(&model, &parts);
    let diff = rel_diff(&logits, &r.f32("logits", &[78, 402]).unwrap());
    assert!(diff <= 1e-4, "logits max|diff|/max|logit| = {diff}");
    assert_eq!(greedy, ints(&r, "greedy"));
}

#[test]
fn original_layout_splits_prompt_text_at_the_video_marker() {
    let model = open("original");
    let pieces = WeightStore::open_files(&[fixture("video_llava/original").join("reference.safetensors")]).unwrap();
    let parts = model.text_parts(PROMPT, true).unwrap();
    assert_eq!(
        parts,
        vec![Part::Tokens(ints(&pieces, "piece0_ids")), Part::Video(0), Part::Tokens(ints(&pieces, "piece1_ids"))]
    );
    let r = reference();
    let (logits, greedy) = run(&model, &parts);
    let diff = rel_diff(&logits, &r.f32("logits", &[78, 402]).unwrap());
    assert!(diff <= 1e-4, "logits max|diff|/max|logit| = {diff}");
    assert_eq!(greedy, ints(&r, "greedy"));
}

/// Runs `ragdrive probe mllm` (f32 weights: it is a parity check) on the reference video
/// with `extra` flags; the error is its stderr.
fn probe(extra: &[&str]) -> Result<PathBuf, String> {
    let out = std::env::temp_dir().join(format!("ragdrive-mllm-{}-{}.safetensors", std::process::id(), extra.len()));
    let pixels = fixture("video_llava/hf").join("reference.safetensors");
    let run = Command::new(env!("CARGO_BIN_EXE_ragdrive"))
        .args(["probe", "mllm", "--weights", "f32", "--model"])
        .arg(fixture("video_llava/hf"))
        .arg("--pixels")
        .arg(&pixels)
        .arg("--out")
        .arg(&out)
        .args(extra)
        // lavapipe complains on stderr without it; harmless either way.
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .output()
        .expect("run ragdrive");
    if run.status.success() {
        Ok(out)
    } else {
        Err(String::from_utf8_lossy(&run.stderr).into_owned())
    }
}

#[test]
fn probe_mllm_writes_the_reference_logits() {
    let ids = fixture("video_llava/hf").join("ids_file.safetensors");
    let out = probe(&["--ids-file", ids.to_str().unwrap(), "--video-cls", "keep", "--video-pool", "1"]).unwrap();
    let got = WeightStore::open_files(&[out]).unwrap().f32("logits", &[78, 402]).unwrap();
    let diff = rel_diff(&got, &reference().f32("logits", &[78, 402]).unwrap());
    assert!(diff <= 1e-4, "{diff}");
}

#[test]
fn the_hf_processors_video_run_is_accepted_under_the_default_budget() {
    // The ids hold a run of 40 = 8 frames x (4 patches + 1): the HF processor's layout, used
    // for that run whatever the budget (the default gives 8 rows per video).
    let ids = fixture("video_llava/hf").join("ids_file.safetensors");
    let out = probe(&["--ids-file", ids.to_str().unwrap()]).unwrap();
    let got = WeightStore::open_files(&[out]).unwrap().f32("logits", &[78, 402]).unwrap();
    let diff = rel_diff(&got, &reference().f32("logits", &[78, 402]).unwrap());
    assert!(diff <= 1e-4, "{diff}");
}

#[test]
fn a_video_run_matching_neither_layout_is_an_error() {
    // One video token fewer than the HF layout's 40; the default budget gives 8 rows.
    let mut ids = ints(&reference(), "ids");
    let video_id = 401;
    let at = ids.iter().position(|&t| t == video_id).expect("a video run");
    ids.remove(at);
    let list: Vec<String> = ids.iter().map(u32::to_string).collect();
    let err = probe(&["--ids", &list.join(",")]).unwrap_err();
    assert!(err.contains("run of 39 video tokens") && err.contains("8 rows") && err.contains("40"), "{err}");
}

#[test]
fn a_prompt_without_the_marker_is_an_error() {
    let err = probe(&["--prompt", "USER: What is the action of ego car? ASSISTANT:"]).unwrap_err();
    assert!(err.contains("0 video place(s) but 1 video(s)"), "{err}");
}

/// An original Video-LLaVA directory whose tower directory is not there (its
/// `mm_video_tower` may be a hub name) still opens as a language model; the tower is an
/// error that says how to give it.
#[test]
fn original_layout_without_its_tower_opens_the_decoder_only() {
    let dir = std::env::temp_dir().join(format!("ragdrive-mllm-{}-no-tower", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for file in ["config.json", "model.safetensors", "tokenizer.json"] {
        std::fs::copy(fixture("video_llava/original").join(file), dir.join(file)).unwrap();
    }
    let lm = LanguageModel::open(ctx(), &dir, WeightFormat::F32, &Silent).expect("the decoder opens");
    assert_eq!(lm.model.cfg.hidden_size, 64);
    let options = LoadOptions::new(WeightFormat::F32, VideoTokenBudget::upstream());
    let err = MultimodalModel::open(ctx(), &dir, None, &options).err().expect("no tower here");
    let _ = std::fs::remove_dir_all(&dir);
    let msg = format!("{err:#}");
    assert!(msg.contains("mm_video_tower") && msg.contains("--video-tower"), "{msg}");
}
