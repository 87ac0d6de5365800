//! Broken or hostile model files give errors that name the file, the field or tensor, the
//! value and the fix: never a panic, a silent nonsense answer, or an allocation sized by an
//! untrusted number (the counting allocator refuses any single allocation above 1 GiB, so
//! such a regression aborts this binary instead of exhausting the machine). Each test edits
//! a copy of a fixture under fixtures/.

mod common;
use common::{copy_dir, ctx, fixture, scratch};

#[path = "common/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::CountingAlloc;

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc::new();

use std::path::{Path, PathBuf};

use ragdrive::gpu::WeightFormat;
use ragdrive::models::llama::{LanguageModel, Sampling, Segment, Session};
use ragdrive::models::model_dir::ModelDir;
use ragdrive::models::vision::VisionModel;
use ragdrive::progress::Silent;
use ragdrive::weights::{write_f32_tensors, WeightStore};
use serde_json::{json, Value};

/// A copy of `fixtures/{name}` in a fresh scratch directory named after `tag`.
fn copy_fixture(name: &str, tag: &str) -> PathBuf {
    let dir = scratch(&format!("hardening-{tag}"));
    copy_dir(&fixture(name), &dir);
    dir
}

fn read_config(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("config.json")).unwrap()).unwrap()
}

/// Rewrites `dir/config.json` with `edit` applied.
fn edit_config(dir: &Path, edit: impl FnOnce(&mut Value)) {
    let mut config = read_config(dir);
    edit(&mut config);
    std::fs::write(dir.join("config.json"), serde_json::to_string_pretty(&config).unwrap()).unwrap();
}

/// The error of opening `dir`, in full.
fn open_error(dir: &Path) -> String {
    format!("{:#}", ModelDir::open(dir, None).err().expect("the edited directory is refused"))
}

fn open_lm(dir: &Path) -> anyhow::Result<LanguageModel> {
    LanguageModel::open(ctx(), dir, WeightFormat::F32, &Silent)
}

/// Rewrites the safetensors file `file` as f32 tensors with `edit` applied to each tensor's
/// values.
fn edit_tensors(file: &Path, edit: impl Fn(&str, &mut Vec<f32>)) {
    let store = WeightStore::open_files(&[file.to_path_buf()]).unwrap();
    let mut names: Vec<String> = store.names().map(str::to_owned).collect();
    names.sort();
    let tensors: Vec<(String, Vec<usize>, Vec<f32>)> = names
        .into_iter()
        .map(|n| {
            let shape = store.shape(&n).unwrap();
            let mut data = store.f32(&n, &shape).unwrap();
            edit(&n, &mut data);
            (n, shape, data)
        })
        .collect();
    drop(store);
    let views: Vec<(&str, Vec<usize>, &[f32])> =
        tensors.iter().map(|(n, s, d)| (n.as_str(), s.clone(), d.as_slice())).collect();
    write_f32_tensors(file, &views).unwrap();
}

// 1. Non-finite numbers

/// NaN weights make every logit NaN: greedy decoding (the GPU argmax) and sampling both
/// fail naming the position, instead of answering token 4294967295.
#[test]
fn nan_weights_fail_decoding_naming_the_position() {
    let dir = copy_fixture("llama/f16", "nan-weights");
    edit_tensors(&dir.join("model.safetensors"), |name, data| {
        if name == "model.norm.weight" {
            data[3] = f32::NAN;
        }
    });
    let lm = open_lm(&dir).unwrap();
    for sampling in [Sampling::default(), Sampling { temperature: 0.7, ..Default::default() }] {
        let mut s = Session::new(ctx(), &lm.model, 16, sampling.clone()).unwrap();
        s.prefill(&[Segment::Tokens(&[1, 5, 9])]).unwrap();
        let err = format!("{:#}", s.generate(4, &[], &|_| false, &mut |_| {}).expect_err("NaN logits"));
        assert!(err.contains("position 3") && err.contains("not finite"), "{sampling:?}: {err}");
    }
}

#[test]
fn rope_theta_and_eps_must_be_finite_and_positive() {
    let dir = copy_fixture("llama/f16", "rope-eps");
    ModelDir::open(&dir, None).expect("the fixture opens");
    let base = read_config(&dir);
    for (edit, needle) in [
        (json!({"rope_parameters": {"rope_type": "default", "rope_theta": 0.0}}), "rope_parameters.rope_theta"),
        (json!({"rope_parameters": {"rope_type": "default", "rope_theta": -10000.0}}), "rope_parameters.rope_theta"),
        // Finite in f64, infinite in f32 (where the RoPE table is computed).
        (json!({"rope_parameters": null, "rope_theta": 1e300}), "rope_theta"),
        (json!({"rms_norm_eps": -1e-5}), "rms_norm_eps"),
        (json!({"rms_norm_eps": 0.0}), "rms_norm_eps"),
        (json!({"rms_norm_eps": 1e-300}), "rms_norm_eps"),
    ] {
        edit_config(&dir, |c| {
            *c = base.clone();
            for (k, v) in edit.as_object().unwrap() {
                c[k] = v.clone();
            }
        });
        let err = open_error(&dir);
        assert!(
            err.contains(needle) && err.contains("config.json") && err.contains("finite positive"),
            "{edit}: {err}"
        );
    }
}

#[test]
fn hidden_size_not_a_multiple_of_heads_names_both_fields() {
    let dir = copy_fixture("llama/f16", "heads");
    edit_config(&dir, |c| {
        c.as_object_mut().unwrap().remove("head_dim");
        c["num_attention_heads"] = json!(5);
        c["num_key_value_heads"] = json!(5);
    });
    let err = open_error(&dir);
    assert!(err.contains("hidden_size") && err.contains("num_attention_heads = 5") && !err.contains("tensor"), "{err}");
}

#[test]
fn config_json_must_be_an_object() {
    let dir = copy_fixture("llama/f16", "not-object");
    for text in ["[1, 2]", "5", "\"llama\"", "null"] {
        std::fs::write(dir.join("config.json"), text).unwrap();
        let err = open_error(&dir);
        assert!(err.contains("config.json") && err.contains("must be a JSON object"), "{text}: {err}");
    }
    let dir = copy_fixture("video_llava/hf", "text-config-array");
    edit_config(&dir, |c| c["text_config"] = json!([1]));
    let err = open_error(&dir);
    assert!(err.contains("text_config: must be a JSON object"), "{err}");
}

/// An absent shape field takes LlamaConfig's default, which the tensor shapes then refute:
/// an error naming the field, the default, the tensor and the value to add (docs/llm.md);
/// the fields the shapes do not show keep their documented defaults.
#[test]
fn absent_shape_fields_take_defaults_that_the_tensors_refute() {
    let dir = copy_fixture("llama/f16", "missing");
    let base = read_config(&dir);
    for (field, default, tensor, value) in [
        ("vocab_size", 32000, "model.embed_tokens.weight` is [320, 64]", 320),
        ("hidden_size", 4096, "model.embed_tokens.weight` is [320, 64]", 64),
        ("intermediate_size", 11008, "model.layers.0.mlp.gate_proj.weight` is [112, 64]", 112),
        ("num_hidden_layers", 32, "model.layers.1`", 2),
        ("num_attention_heads", 32, "model.layers.0.self_attn.q_proj.weight` is [64, 64]", 4),
    ] {
        edit_config(&dir, |c| {
            *c = base.clone();
            c.as_object_mut().unwrap().remove(field);
        });
        let err = open_error(&dir);
        let fix = format!("add `\"{field}\": {value}`");
        assert!(
            err.contains(&format!("config.json: {field}: absent"))
                && err.contains(&format!("LlamaConfig default {default} "))
                && err.contains(tensor)
                && err.contains(&fix),
            "{field}: {err}"
        );
    }
    let hf = copy_fixture("video_llava/hf", "missing-text");
    edit_config(&hf, |c| {
        c["text_config"].as_object_mut().unwrap().remove("num_hidden_layers");
    });
    let err = open_error(&hf);
    assert!(
        err.contains("text_config.num_hidden_layers: absent") && err.contains("`\"num_hidden_layers\": 2`"),
        "{err}"
    );
    edit_config(&dir, |c| {
        *c = base.clone();
        for field in ["rms_norm_eps", "rope_parameters", "max_position_embeddings", "num_key_value_heads", "hidden_act"]
        {
            c.as_object_mut().unwrap().remove(field);
        }
    });
    let dir = ModelDir::open(&dir, None).expect("documented defaults");
    let cfg = dir.text().unwrap();
    assert_eq!((cfg.rms_norm_eps, cfg.rope_theta, cfg.max_position_embeddings), (1e-6, 10000.0, 2048));
    assert_eq!(cfg.num_kv_heads, cfg.num_heads);
    let defaulted: Vec<(&str, bool)> = cfg.defaulted.iter().map(|d| (d.name, d.checked)).collect();
    assert_eq!(
        defaulted,
        [
            ("num_key_value_heads", true),
            ("rms_norm_eps", false),
            ("rope_theta", false),
            ("max_position_embeddings", false)
        ]
    );
}

#[test]
fn non_finite_sampling_settings_are_refused() {
    let lm = open_lm(&fixture("llama/f16")).unwrap();
    for (temperature, top_p, needle) in [
        (f32::NAN, 1.0, "temperature"),
        (f32::INFINITY, 1.0, "temperature"),
        (-0.5, 1.0, "temperature"),
        (0.7, f32::NAN, "top-p"),
        (0.7, 0.0, "top-p"),
        (0.7, 1.5, "top-p"),
    ] {
        let sampling = Sampling { temperature, top_p, seed: 0 };
        let err = Session::new(ctx(), &lm.model, 8, sampling).err().expect("refused").to_string();
        assert!(
            err.contains(needle) && err.contains(&format!("{}", if needle == "top-p" { top_p } else { temperature })),
            "{err}"
        );
    }
}

// 2. Allocations sized by untrusted numbers

/// The RoPE table and the KV cache are sized by the context used: a config claiming a
/// billion positions loads and decodes with a context of 8.
#[test]
fn huge_max_position_embeddings_costs_nothing_with_a_small_context() {
    let dir = copy_fixture("llama/f16", "max-positions");
    edit_config(&dir, |c| c["max_position_embeddings"] = json!(1_000_000_000u64));
    let lm = open_lm(&dir).unwrap();
    let mut s = Session::new(ctx(), &lm.model, 8, Sampling::default()).unwrap();
    s.prefill(&[Segment::Tokens(&[1, 5, 9])]).unwrap();
    assert_eq!(s.generate(3, &[], &|_| false, &mut |_| {}).unwrap().len(), 3);
}

#[test]
fn a_kv_cache_over_the_binding_limit_says_so_and_how_to_fix_it() {
    let dir = copy_fixture("llama/f16", "kv-limit");
    edit_config(&dir, |c| c["max_position_embeddings"] = json!(1_000_000_000u64));
    let lm = open_lm(&dir).unwrap();
    let err = Session::new(ctx(), &lm.model, 1_000_000_000, Sampling::default()).err().expect("refused").to_string();
    // kv width 4 x 16: 256 bytes per position and layer.
    assert!(err.contains("KV cache") && err.contains("256000000000 bytes") && err.contains("--context N"), "{err}");
}

/// A tower config whose image size the checkpoint's position embedding does not have is
/// refused before any per-token buffer is made (65534 = 14 x 4681: 21.9 M tokens a frame).
#[test]
fn tower_geometry_is_checked_against_the_checkpoint_first() {
    let dir = copy_fixture("languagebind/video-tower", "image-size");
    let set_size = |size: u64| edit_config(&dir, |c| c["vision_config"]["image_size"] = json!(size));
    set_size(65534);
    let err = format!("{:#}", VisionModel::open(ctx(), &dir, None, WeightFormat::F32).err().expect("refused"));
    assert!(err.contains("position_embedding.weight") && err.contains("[21911762, 32]"), "{err}");
    set_size(1 << 20);
    let err = open_error(&dir);
    assert!(err.contains("vision_config.image_size") && err.contains("at most"), "{err}");
}

// 3. Checkpoints the config does not describe, unclear headers, byte order marks

#[test]
fn decoder_layers_beyond_the_config_are_listed() {
    let dir = copy_fixture("llama/f16", "layers");
    edit_config(&dir, |c| c["num_hidden_layers"] = json!(1));
    let err = format!("{:#}", open_lm(&dir).err().expect("refused"));
    assert!(err.contains("`model.layers.1.*` (9 tensors)") && err.contains("num_hidden_layers = 1"), "{err}");
}

/// Writes a safetensors file of one F32 tensor `w` whose header says `shape` over `bytes`
/// bytes of data.
fn write_raw_safetensors(path: &Path, shape: &[usize], bytes: usize) {
    let header = json!({"w": {"dtype": "F32", "shape": shape, "data_offsets": [0, bytes]}}).to_string();
    let mut file = (header.len() as u64).to_le_bytes().to_vec();
    file.extend(header.as_bytes());
    file.extend(vec![0u8; bytes]);
    std::fs::write(path, file).unwrap();
}

#[test]
fn a_tensor_whose_shape_and_bytes_disagree_is_named() {
    let dir = scratch("hardening-header");
    let path = dir.join("model.safetensors");
    write_raw_safetensors(&path, &[2, 2], 12);
    let err = format!("{:#}", WeightStore::open_files(std::slice::from_ref(&path)).err().expect("refused"));
    assert!(
        err.contains("model.safetensors")
            && err.contains("`w`")
            && err.contains("F32")
            && err.contains("[2, 2]")
            && err.contains("0..12")
            && err.contains("16 bytes"),
        "{err}"
    );
    // A header length past the end of the file.
    let mut file = std::fs::read(&path).unwrap();
    file[..8].copy_from_slice(&u64::MAX.to_le_bytes());
    std::fs::write(&path, file).unwrap();
    let err = format!("{:#}", WeightStore::open_files(std::slice::from_ref(&path)).err().expect("refused"));
    assert!(err.contains("model.safetensors") && err.contains("header length"), "{err}");
}

#[test]
fn byte_order_marks_are_accepted() {
    let dir = copy_fixture("llama/f32-gqa", "bom");
    for file in ["config.json", "generation_config.json", "model.safetensors.index.json"] {
        let text = std::fs::read_to_string(dir.join(file)).unwrap();
        std::fs::write(dir.join(file), format!("\u{feff}{text}")).unwrap();
    }
    let lm = open_lm(&dir).unwrap();
    assert_eq!(lm.eos_ids, vec![2]);
}

#[test]
fn a_shard_index_that_does_not_match_the_shards_is_refused() {
    let dir = copy_fixture("llama/f32-gqa", "index");
    let path = dir.join("model.safetensors.index.json");
    let index: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    for (name, file, needle) in [
        ("lm_head.weight", "model-00001-of-00002.safetensors", "it is in"),
        ("model.extra.weight", "model-00001-of-00002.safetensors", "no shard holds it"),
        ("lm_head.weight", "../model-00002-of-00002.safetensors", "not a file name"),
    ] {
        let mut edited = index.clone();
        edited["weight_map"][name] = json!(file);
        std::fs::write(&path, edited.to_string()).unwrap();
        let err = format!("{:#}", WeightStore::open_dir(&dir).err().expect("refused"));
        assert!(err.contains("model.safetensors.index.json") && err.contains(needle), "{name}: {err}");
    }
}

/// A syntax error inside `decoder` makes the tokenizers library panic (an `expect` in its
/// decoder deserialisation; found by tests/fuzz_model_files.rs): loading reports it as an
/// error naming the file.
#[test]
fn a_tokenizer_json_the_library_panics_on_is_an_error() {
    let dir = copy_fixture("llama/f32-gqa", "tokenizer");
    let path = dir.join("tokenizer.json");
    let text = std::fs::read_to_string(&path).unwrap();
    let decoder = text.find("\"decoder\"").expect("a decoder");
    let fuse = decoder + text[decoder..].find("\"Fuse\"").expect("a Fuse step");
    std::fs::write(&path, format!("{}\"Fuse\",,{}", &text[..fuse], &text[fuse + 6..])).unwrap();
    let err = format!("{:#}", open_lm(&dir).err().expect("refused"));
    assert!(err.contains("tokenizer.json"), "{err}");
}
