//! The video tower, projector and video-token selection against the reference fixtures:
//! `fixtures/languagebind/video-tower` (LanguageBind's own code, temporal attention, 8 frames)
//! and `fixtures/video_llava/{hf,original}` (HF `VideoLlavaForConditionalGeneration`).
//! Tolerance: max |diff| <= 1e-4 x max |reference| in f32 (f16 weights: 1e-2).

mod common;
use common::{assert_close, ctx, fixture};

use std::path::{Path, PathBuf};

use ragdrive::gpu::{Recorder, WeightFormat};
use ragdrive::models::model_dir::{Layout, ModelDir};
use ragdrive::models::video_features::{ClsPolicy, VideoTokenBudget, VideoTokens};
use ragdrive::models::vision::{VisionConfig, VisionModel, VisionTower};
use ragdrive::weights::{write_f32_tensors, WeightStore};

const F32_TOLERANCE: f32 = 1e-4;

/// A reference tensor with its expected shape.
fn reference(dir: &str, name: &str, shape: &[usize]) -> Vec<f32> {
    let store = WeightStore::open_files(&[fixture(dir).join("reference.safetensors")]).expect("reference file opens");
    store.f32(name, shape).unwrap_or_else(|e| panic!("{dir}: {e:#}"))
}

fn open(dir: &str) -> VisionModel {
    VisionModel::open(ctx(), &fixture(dir), None, WeightFormat::F32).unwrap_or_else(|e| panic!("{dir}: {e:#}"))
}

const LB: &str = "languagebind/video-tower";

#[test]
fn languagebind_tower_matches_reference() {
    let model = open(LB);
    assert_eq!(model.layout, Layout::Tower);
    assert!(model.projector.is_none());
    let pixels = reference(LB, "pixel_values", &[8, 3, 28, 28]);
    let out = model.tower.forward(ctx(), &pixels, 8).expect("forward");
    assert_eq!((out.frames, out.tokens, out.width, out.clips), (8, 5, 32, 1));
    assert_close(
        "languagebind hidden_layer_m2",
        &out.hidden,
        &reference(LB, "hidden_layer_m2", &[8, 5, 32]),
        F32_TOLERANCE,
    );
    assert_close("languagebind pooled", &out.pooled, &reference(LB, "pooled", &[32]), F32_TOLERANCE);
    assert_close(
        "languagebind pooled_per_frame",
        &out.pooled_frames,
        &reference(LB, "pooled_per_frame", &[8, 32]),
        F32_TOLERANCE,
    );
}

#[test]
fn languagebind_two_clips_stay_apart() {
    let model = open(LB);
    let pixels = reference(LB, "batch2.pixel_values", &[16, 3, 28, 28]);
    let out = model.tower.forward_clips(ctx(), &pixels, 2, 8).expect("forward");
    assert_close(
        "languagebind batch2.hidden_layer_m2",
        &out.hidden,
        &reference(LB, "batch2.hidden_layer_m2", &[16, 5, 32]),
        F32_TOLERANCE,
    );
    assert_close("languagebind batch2.pooled", &out.pooled, &reference(LB, "batch2.pooled", &[2, 32]), F32_TOLERANCE);
}

#[test]
fn languagebind_feature_layer_selects_hidden_state() {
    let dir = ModelDir::open(&fixture(LB), None).expect("model directory");
    let mut cfg = dir.vision().expect("config").clone();
    cfg.feature_layer = -1;
    let tower = VisionTower::load(&dir.tower_vars(ctx(), WeightFormat::F32).expect("weights"), cfg).expect("load");
    let out = tower.forward(ctx(), &reference(LB, "pixel_values", &[8, 3, 28, 28]), 8).expect("forward");
    assert_close(
        "languagebind last_hidden (layer -1)",
        &out.hidden,
        &reference(LB, "last_hidden", &[8, 5, 32]),
        F32_TOLERANCE,
    );
}

#[test]
fn languagebind_needs_num_frames() {
    let model = open(LB);
    let pixels = reference(LB, "pixel_values", &[8, 3, 28, 28]);
    let err = model.tower.forward(ctx(), &pixels[..4 * 3 * 28 * 28], 4).expect_err("4 frames");
    assert!(format!("{err:#}").contains("num_frames = 8"), "{err:#}");
    let err = model.tower.forward(ctx(), &pixels[1..], 8).expect_err("short pixels");
    assert!(format!("{err:#}").contains("pixel values"), "{err:#}");
}

const HF: &str = "video_llava/hf";

/// Tower hidden state, per-frame pooled rows and projected rows (upstream budget), the
/// rows made and projected on the GPU in the tower's submit.
fn video_llava_outputs(model: &VisionModel) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let pixels = reference(HF, "pixel_values_videos", &[1, 8, 3, 28, 28]);
    let tokens = VideoTokenBudget::upstream().layout(&model.tower.cfg, 8).expect("layout");
    assert_eq!(tokens.rows_per_video(), 40);
    let out = model.forward(ctx(), &pixels, 8, Some(&tokens)).expect("forward");
    (out.tower.hidden, out.tower.pooled_frames, out.projected.expect("projected rows"))
}

#[test]
fn hf_video_llava_matches_reference() {
    let model = open(HF);
    assert_eq!(model.layout, Layout::HfVideoLlava);
    let (hidden, pooled, projected) = video_llava_outputs(&model);
    assert_close("hf video_hidden", &hidden, &reference(HF, "video_hidden", &[8, 5, 32]), F32_TOLERANCE);
    assert_close("hf video_pooled", &pooled, &reference(HF, "video_pooled", &[8, 32]), F32_TOLERANCE);
    assert_close("hf projected", &projected, &reference(HF, "projected", &[40, 64]), F32_TOLERANCE);
}

#[test]
fn original_layout_gives_identical_results() {
    let original = open("video_llava/original");
    assert_eq!(original.layout, Layout::OriginalVideoLlava);
    let (hidden, pooled, projected) = video_llava_outputs(&original);
    assert_close("original video_hidden", &hidden, &reference(HF, "video_hidden", &[8, 5, 32]), F32_TOLERANCE);
    assert_close("original projected", &projected, &reference(HF, "projected", &[40, 64]), F32_TOLERANCE);
    let hf = video_llava_outputs(&open(HF));
    assert!(hidden == hf.0 && pooled == hf.1 && projected == hf.2, "original and HF layouts differ");
}

#[test]
fn f16_weights_stay_close() {
    let model = VisionModel::open(ctx(), &fixture(HF), None, WeightFormat::F16).expect("f16 load");
    let (hidden, _, projected) = video_llava_outputs(&model);
    assert_close("hf video_hidden (f16 weights)", &hidden, &reference(HF, "video_hidden", &[8, 5, 32]), 1e-2);
    assert_close("hf projected (f16 weights)", &projected, &reference(HF, "projected", &[40, 64]), 1e-2);
}

/// A copy of the LanguageBind fixture in a fresh temp dir with `edit` applied to its
/// tensors and `config_edit` to its config text.
fn edited_tower(
    name: &str,
    edit: impl Fn(&mut Vec<(String, Vec<usize>, Vec<f32>)>),
    config_edit: impl Fn(String) -> String,
) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ragdrive-vision-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let store = WeightStore::open_dir(&fixture(LB)).expect("fixture");
    let mut names: Vec<String> = store.names().map(str::to_owned).collect();
    names.sort();
    let mut tensors: Vec<(String, Vec<usize>, Vec<f32>)> = names
        .into_iter()
        .map(|n| {
            let shape = store.shape(&n).expect("shape");
            let data = store.f32(&n, &shape).expect("tensor");
            (n, shape, data)
        })
        .collect();
    edit(&mut tensors);
    let views: Vec<(&str, Vec<usize>, &[f32])> =
        tensors.iter().map(|(n, s, d)| (n.as_str(), s.clone(), d.as_slice())).collect();
    write_f32_tensors(&dir.join("model.safetensors"), &views).expect("write weights");
    let config = std::fs::read_to_string(fixture(LB).join("config.json")).expect("config");
    std::fs::write(dir.join("config.json"), config_edit(config)).expect("write config");
    dir
}

fn open_error(dir: &Path) -> String {
    let result = VisionModel::open(ctx(), dir, None, WeightFormat::F32);
    let _ = std::fs::remove_dir_all(dir);
    format!("{:#}", result.err().expect("opening must fail"))
}

#[test]
fn missing_tensor_is_named() {
    let name = "vision_model.encoder.layers.1.temporal_attn.k_proj.bias";
    let dir = edited_tower("missing", |t| t.retain(|(n, _, _)| n != name), |c| c);
    let err = open_error(&dir);
    assert!(err.contains(name) && err.contains("missing"), "{err}");
}

#[test]
fn misshaped_tensor_is_named() {
    let name = "vision_model.encoder.layers.2.mlp.fc1.weight";
    let dir = edited_tower(
        "misshaped",
        |t| {
            let entry = t.iter_mut().find(|(n, _, _)| n == name).expect("tensor present");
            entry.1 = vec![32, 64];
        },
        |c| c,
    );
    let err = open_error(&dir);
    assert!(err.contains(name) && err.contains("[32, 64]") && err.contains("[64, 32]"), "{err}");
}

#[test]
fn unsupported_activation_names_the_field() {
    let dir = edited_tower(
        "act",
        |_| {},
        |c| {
            c.replace(
                "\"hidden_act\": \"gelu\",\n    \"hidden_size\": 32",
                "\"hidden_act\": \"relu\",\n    \"hidden_size\": 32",
            )
        },
    );
    let err = open_error(&dir);
    assert!(err.contains("vision_config.hidden_act") && err.contains("relu"), "{err}");
}

#[test]
fn temporal_weights_without_add_time_attn_are_refused() {
    let dir = edited_tower("notime", |_| {}, |c| c.replace("\"add_time_attn\": true", "\"add_time_attn\": false"));
    let err = open_error(&dir);
    assert!(err.contains("temporal_embedding") && err.contains("add_time_attn"), "{err}");
}

#[test]
fn video_tower_override_needs_original_layout() {
    let err = VisionModel::open(ctx(), &fixture(HF), Some(&fixture(LB)), WeightFormat::F32).err().expect("refused");
    assert!(format!("{err:#}").contains("--video-tower"), "{err:#}");
}

/// The 7B tower geometry (LanguageBind video, ViT-L/14 at 224 px).
fn vit_l14() -> VisionConfig {
    let mut cfg = ModelDir::open(&fixture(LB), None).expect("model directory").vision().expect("config").clone();
    (cfg.hidden_size, cfg.num_heads, cfg.num_layers, cfg.intermediate_size, cfg.image_size) = (1024, 16, 24, 4096, 224);
    cfg
}

#[test]
fn default_budget_fits_three_videos_in_4096() {
    let cfg = vit_l14();
    let default = VideoTokenBudget::default().layout(&cfg, 8).expect("default");
    assert_eq!(default.rows_per_video(), 8 * 64);
    default.check_context(3, 2000, 4096).expect("three videos and 2000 text tokens fit");
    let upstream = VideoTokenBudget::upstream().layout(&cfg, 8).expect("upstream");
    assert_eq!(upstream.rows_per_video(), 8 * 257);
    let err = format!("{:#}", upstream.check_context(3, 300, 4096).expect_err("6168 rows overflow"));
    assert!(err.contains("6468") && err.contains("4096"), "{err}");
    let fewer = VideoTokenBudget { cls: ClsPolicy::Keep, pool: 2, frames: Some(4) }.layout(&cfg, 8).expect("4 frames");
    assert_eq!((fewer.rows_per_video(), fewer.frame_ids()), (4 * 65, &[0, 2, 4, 7][..]));
    assert!(VideoTokenBudget { cls: ClsPolicy::Drop, pool: 3, frames: None }.layout(&cfg, 8).is_err());
    assert!(VideoTokenBudget { cls: ClsPolicy::Drop, pool: 1, frames: Some(9) }.layout(&cfg, 8).is_err());
}

#[test]
fn cls_policy_config_follows_the_config() {
    let hf_cfg = open(HF).tower.cfg;
    // vision_feature_select_strategy "default" drops CLS (for images upstream).
    let tokens = VideoTokenBudget { cls: ClsPolicy::Config, pool: 1, frames: None }.layout(&hf_cfg, 8).expect("layout");
    assert_eq!(tokens.rows_per_video(), 8 * 4);
}

/// The rows `tokens` makes of host features `hidden` of `videos` videos, on the GPU.
fn select(tokens: &VideoTokens, hidden: &[f32], videos: usize, width: usize) -> Vec<f32> {
    let input = ctx().upload(hidden).expect("upload");
    let n = videos * tokens.rows_per_video() * width;
    let out = ctx().zeros(n).expect("output");
    let mut rec = Recorder::new(ctx());
    tokens.record(&mut rec, &input, videos, &out).expect("record");
    rec.submit().expect("submit");
    ctx().read(&out, 0, n).expect("read")
}

#[test]
fn pooling_averages_2x2_windows_and_keeps_cls() {
    // 2 frames, 4 x 4 grid (56 px / 14), width 1: token value = 100 * frame + token index.
    let mut cfg = vit_l14();
    (cfg.image_size, cfg.hidden_size) = (56, 1);
    let hidden: Vec<f32> = (0..2).flat_map(|f| (0..17).map(move |t| (100 * f + t) as f32)).collect();
    let tokens = VideoTokenBudget { cls: ClsPolicy::Keep, pool: 2, frames: Some(1) }.layout(&cfg, 2).expect("layout");
    let rows = select(&tokens, &hidden, 1, 1);
    // Patch p at (y, x) is token 1 + 4y + x; window (0, 0) holds tokens 1, 2, 5, 6.
    assert_eq!(rows, vec![0.0, 3.5, 5.5, 11.5, 13.5]);
    let last = VideoTokenBudget { cls: ClsPolicy::Drop, pool: 1, frames: Some(1) }.layout(&cfg, 1).expect("layout");
    assert_eq!(select(&last, &hidden[..17], 1, 1), (1..17).map(|t| t as f32).collect::<Vec<_>>());
}

/// Runs `ragdrive probe vision ARGS...` and requires success.
fn probe_vision(args: &[&std::ffi::OsStr]) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_ragdrive"))
        .args(["probe", "vision"])
        .args(args)
        // lavapipe complains on stderr without it; harmless either way.
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .output()
        .expect("run ragdrive");
    assert!(out.status.success(), "probe vision {args:?} failed:\n{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn probe_vision_cli_writes_reference_outputs() {
    let out = std::env::temp_dir().join(format!("ragdrive-vision-{}-probe.safetensors", std::process::id()));
    let model = fixture(HF);
    let pixels = fixture(HF).join("reference.safetensors");
    let args = [
        "--model".as_ref(),
        model.as_os_str(),
        "--pixels".as_ref(),
        pixels.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--weights".as_ref(),
        "f32".as_ref(),
    ];
    probe_vision(
        &[&args[..], &["--video-cls".as_ref(), "keep".as_ref(), "--video-pool".as_ref(), "1".as_ref()]].concat(),
    );
    let written = WeightStore::open_files(std::slice::from_ref(&out)).expect("output opens");
    assert_close(
        "probe hidden",
        &written.f32("hidden", &[8, 5, 32]).expect("hidden"),
        &reference(HF, "video_hidden", &[8, 5, 32]),
        F32_TOLERANCE,
    );
    assert_close(
        "probe projected",
        &written.f32("projected", &[40, 64]).expect("projected"),
        &reference(HF, "projected", &[40, 64]),
        F32_TOLERANCE,
    );
    assert_eq!(written.shape("pooled"), Some(vec![32]));
    // The default budget: CLS dropped, the 2 x 2 grid pooled to one row per frame.
    probe_vision(&args);
    assert_eq!(
        WeightStore::open_files(std::slice::from_ref(&out)).expect("output").shape("projected"),
        Some(vec![8, 64])
    );
    let _ = std::fs::remove_file(&out);
}

#[test]
fn probe_vision_preprocesses_a_frame_directory() {
    use ragdrive_data::frames::{load_clip, PreprocessConfig};
    use ragdrive_data::manifest::ClipSource;
    let frames = fixture("data/preprocess/portrait_300x500");
    let out = std::env::temp_dir().join(format!("ragdrive-vision-{}-frames.safetensors", std::process::id()));
    let model = fixture(LB);
    probe_vision(&[
        "--model".as_ref(),
        model.as_os_str(),
        "--frames".as_ref(),
        frames.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--weights".as_ref(),
        "f32".as_ref(),
        "--video-cls".as_ref(),
        "drop".as_ref(),
        "--video-pool".as_ref(),
        "2".as_ref(),
    ]);
    let written = WeightStore::open_files(std::slice::from_ref(&out)).expect("output opens");
    let pixels = written.f32("pixel_values", &[8, 3, 28, 28]).expect("pixel_values written");
    let config = PreprocessConfig { num_frames: 8, size: 28, ..Default::default() };
    assert_eq!(pixels, load_clip(&ClipSource::FrameDir(frames), &config).expect("clip").normalised());
    let want = open(LB).tower.forward(ctx(), &pixels, 8).expect("forward");
    assert_eq!(written.f32("hidden", &[8, 5, 32]).expect("hidden"), want.hidden);
    assert!(!written.contains("projected"), "a bare tower has no projector");
    let _ = std::fs::remove_file(&out);
}

/// The fixture's config with non-zero LoRA settings (rank 4, alpha 8), as LanguageBind releases
/// its configs.
fn with_lora_settings(config: String) -> String {
    config.replace("\"lora_r\": 0,", "\"lora_r\": 4,").replace("\"lora_alpha\": 16,", "\"lora_alpha\": 8,")
}

/// Small deterministic values in [-0.5, 0.5).
fn noise(n: usize, seed: u64) -> Vec<f32> {
    let mut s = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    (0..n)
        .map(|_| {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 40) as f32 / (1u64 << 24) as f32) - 0.5
        })
        .collect()
}

fn tower_outputs(dir: &Path) -> (Vec<f32>, Vec<f32>) {
    let model = VisionModel::open(ctx(), dir, None, WeightFormat::F32).unwrap_or_else(|e| panic!("{e:#}"));
    let out = model.tower.forward(ctx(), &reference(LB, "pixel_values", &[8, 3, 28, 28]), 8).expect("forward");
    (out.hidden, out.pooled)
}

#[test]
fn lora_settings_without_lora_tensors_load_the_weights_as_stored() {
    let dir = edited_tower("lora-settings", |_| {}, with_lora_settings);
    let opened = ModelDir::open(&dir, None).expect("opens");
    assert!(opened.notes().iter().any(|n| n.contains("no LoRA tensors")), "{:?}", opened.notes());
    let (hidden, pooled) = tower_outputs(&dir);
    let _ = std::fs::remove_dir_all(&dir);
    assert_close("lora-settings hidden", &hidden, &reference(LB, "hidden_layer_m2", &[8, 5, 32]), F32_TOLERANCE);
    assert_close("lora-settings pooled", &pooled, &reference(LB, "pooled", &[32]), F32_TOLERANCE);
}

/// The adapted layers: (stem, out, in, base moved to `base_layer`).
const ADAPTED: [(&str, usize, usize, bool); 2] = [
    ("vision_model.encoder.layers.0.self_attn.q_proj", 32, 32, true),
    ("vision_model.encoder.layers.1.mlp.fc1", 64, 32, false),
];

/// A (rank 4) and B for each adapted layer.
fn adapter(i: usize, out: usize, inp: usize) -> (Vec<f32>, Vec<f32>) {
    (noise(4 * inp, 2 * i as u64), noise(out * 4, 2 * i as u64 + 1))
}

#[test]
fn lora_tensors_are_merged_at_load() {
    let peft = edited_tower(
        "lora-peft",
        |t| {
            for (i, (stem, out, inp, moved)) in ADAPTED.into_iter().enumerate() {
                if moved {
                    for (name, _, _) in t.iter_mut().filter(|(n, _, _)| n.starts_with(&format!("{stem}."))) {
                        *name = name.replacen(stem, &format!("{stem}.base_layer"), 1);
                    }
                }
                let (a, b) = adapter(i, out, inp);
                t.push((format!("{stem}.lora_A.weight"), vec![4, inp], a));
                t.push((format!("{stem}.lora_B.default.weight"), vec![out, 4], b));
            }
        },
        with_lora_settings,
    );
    // The same weights merged here: W + (8 / 4) B A.
    let merged = edited_tower(
        "lora-merged",
        |t| {
            for (i, (stem, out, inp, _)) in ADAPTED.into_iter().enumerate() {
                let (a, b) = adapter(i, out, inp);
                let w = &mut t.iter_mut().find(|(n, _, _)| *n == format!("{stem}.weight")).expect("base weight").2;
                for o in 0..out {
                    for c in 0..inp {
                        w[o * inp + c] += 2.0 * (0..4).map(|k| b[o * 4 + k] * a[k * inp + c]).sum::<f32>();
                    }
                }
            }
        },
        |c| c,
    );
    let opened = ModelDir::open(&peft, None).expect("opens");
    assert!(opened.notes().iter().any(|n| n.contains("merged 2 LoRA adapters")), "{:?}", opened.notes());
    let (got, want) = (tower_outputs(&peft), tower_outputs(&merged));
    let plain = reference(LB, "hidden_layer_m2", &[8, 5, 32]);
    let _ = (std::fs::remove_dir_all(&peft), std::fs::remove_dir_all(&merged));
    assert!(got.0.iter().zip(&plain).any(|(x, y)| (x - y).abs() > 1e-3), "the adapters change the outputs");
    assert_close("lora hidden", &got.0, &want.0, F32_TOLERANCE);
    assert_close("lora pooled", &got.1, &want.1, F32_TOLERANCE);
}

#[test]
fn lora_tensors_that_are_not_a_pair_are_named() {
    let stem = "vision_model.encoder.layers.0.self_attn.q_proj";
    let dir = edited_tower(
        "lora-half",
        |t| t.push((format!("{stem}.lora_A.weight"), vec![4, 32], noise(128, 7))),
        with_lora_settings,
    );
    let err = ModelDir::open(&dir, None).err().map(|e| format!("{e:#}")).expect("a lone lora_A is an error");
    let _ = std::fs::remove_dir_all(&dir);
    assert!(err.contains(&format!("{stem}.lora_A.weight")) && err.contains("pair"), "{err}");
}

#[test]
fn lora_tensors_without_lora_r_are_refused() {
    let stem = "vision_model.encoder.layers.0.self_attn.q_proj";
    let dir = edited_tower(
        "lora-norank",
        |t| {
            t.push((format!("{stem}.lora_A.weight"), vec![4, 32], noise(128, 7)));
            t.push((format!("{stem}.lora_B.weight"), vec![32, 4], noise(128, 8)));
        },
        |c| c,
    );
    let err = ModelDir::open(&dir, None).err().map(|e| format!("{e:#}")).expect("LoRA tensors need lora_r");
    let _ = std::fs::remove_dir_all(&dir);
    assert!(err.contains("lora_r") && err.contains(&format!("{stem}.lora_B.weight")), "{err}");
}
