//! Decoder configs written as a difference from transformers' `LlamaConfig` defaults (as
//! transformers 4 writes a nested `text_config`): absent fields take those defaults, each is
//! checked against the checkpoint's tensor shapes where they show it, a default the shapes
//! refute is an error naming the field, the default, the tensor and the value to add, and
//! `ragdrive inspect` lists the defaulted fields (docs/llm.md, "Config fields").

mod common;

use std::path::{Path, PathBuf};

use common::{copy_dir, fixture, ragdrive_fails, ragdrive_ok, scratch};
use ragdrive::models::config_file::Place;
use ragdrive::models::llama::config::TextConfigJson;
use ragdrive::models::llama::LlamaConfig;
use ragdrive::models::model_dir::ModelDir;
use serde_json::{json, Value};

/// A copy of `fixtures/{name}` whose config has `edit` applied.
fn edited(name: &str, tag: &str, edit: impl FnOnce(&mut Value)) -> PathBuf {
    let dir = scratch(&format!("defaults-{tag}"));
    copy_dir(&fixture(name), &dir);
    let path = dir.join("config.json");
    let mut config: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    edit(&mut config);
    std::fs::write(&path, serde_json::to_string_pretty(&config).unwrap()).unwrap();
    dir
}

fn remove(object: &mut Value, fields: &[&str]) {
    for field in fields {
        object.as_object_mut().unwrap().remove(*field).unwrap_or_else(|| panic!("{field} is in the fixture"));
    }
}

fn text(dir: &Path) -> LlamaConfig {
    ModelDir::open(dir, None).unwrap().text().unwrap().clone()
}

fn defaulted(cfg: &LlamaConfig) -> Vec<(&'static str, bool)> {
    cfg.defaulted.iter().map(|d| (d.name, d.checked)).collect()
}

/// The `text_config` of a llava-hf style Video-LLaVA 7B config as transformers 4 wrote it:
/// only the fields that differ from `LlamaConfig()`.
#[test]
fn a_diff_style_7b_text_config_has_the_7b_shapes() {
    let text_config = json!({
        "_name_or_path": "lmsys/vicuna-7b-v1.5",
        "architectures": ["LlamaForCausalLM"],
        "max_position_embeddings": 4096,
        "model_type": "llama",
        "pad_token_id": 0,
        "rms_norm_eps": 1e-05,
        "torch_dtype": "float16",
        "vocab_size": 32064
    });
    let place = Place::file(Path::new("config.json")).object("text_config");
    let json: TextConfigJson = serde_json::from_value(text_config).unwrap();
    let cfg = json.validate(&place, Some(false)).unwrap();
    let shapes = (cfg.vocab_size, cfg.hidden_size, cfg.intermediate_size, cfg.num_layers, cfg.num_heads);
    assert_eq!(shapes, (32064, 4096, 11008, 32, 32));
    assert_eq!((cfg.num_kv_heads, cfg.head_dim, cfg.max_position_embeddings), (32, 128, 4096));
    assert_eq!((cfg.rms_norm_eps, cfg.rope_theta, cfg.tie_word_embeddings), (1e-5, 10000.0, false));
    let names: Vec<&str> = cfg.defaulted.iter().map(|d| d.name).collect();
    let want = [
        "hidden_size",
        "intermediate_size",
        "num_hidden_layers",
        "num_attention_heads",
        "num_key_value_heads",
        "head_dim",
        "rope_theta",
    ];
    assert_eq!(names, want);
    assert_eq!(cfg.defaulted[0].field, "config.json: text_config.hidden_size");
    assert_eq!(cfg.defaulted[0].value, "4096");
}

/// Fields equal to the defaults left out of a tiny HF `video_llava` checkpoint: the same
/// decoder, the shape-visible default confirmed, the others listed as unchecked.
#[test]
fn omitted_fields_equal_to_the_defaults_give_the_same_decoder() {
    let full = text(&fixture("video_llava/hf"));
    let dir = edited("video_llava/hf", "equal", |c| {
        remove(&mut c["text_config"], &["num_key_value_heads", "head_dim", "rope_parameters"]);
    });
    let cfg = text(&dir);
    assert_eq!(defaulted(&cfg), [("num_key_value_heads", true), ("head_dim", false), ("rope_theta", false)]);
    assert_eq!(LlamaConfig { defaulted: Vec::new(), ..cfg }, full);

    let report = ragdrive_ok(&["inspect", "--model", dir.to_str().unwrap()]);
    let line = "  defaulted (transformers' LlamaConfig): num_key_value_heads = 4 (num_attention_heads) (matches the \
                weights), head_dim = 16 (hidden_size / num_attention_heads) (not shown by the weights), rope_theta = \
                10000 (not shown by the weights)\n";
    assert!(report.contains(line), "{report}");
    let json: Value =
        serde_json::from_str(&ragdrive_ok(&["inspect", "--json", "--model", dir.to_str().unwrap()])).unwrap();
    assert_eq!(
        json["defaulted"][0],
        json!({"field": "num_key_value_heads", "value": "4 (num_attention_heads)", "checked": true})
    );
    assert_eq!(json["defaulted"].as_array().unwrap().len(), 3);
    let full_json: Value = serde_json::from_str(&ragdrive_ok(&[
        "inspect",
        "--json",
        "--model",
        fixture("video_llava/hf").to_str().unwrap(),
    ]))
    .unwrap();
    assert_eq!(full_json["defaulted"], json!([]));
}

/// A default the tensors refute fails every command that opens the directory, naming the
/// field, the default, the tensor and the value to add.
#[test]
fn a_default_the_tensors_refute_is_an_error_naming_the_fix() {
    let hf = edited("video_llava/hf", "hidden", |c| remove(&mut c["text_config"], &["hidden_size"]));
    let err = ragdrive_fails(&["inspect", "--model", hf.to_str().unwrap()]);
    for part in [
        "config.json: text_config.hidden_size: absent, so transformers' LlamaConfig default 4096 was used",
        "`language_model.model.embed_tokens.weight` is [402, 64]",
        "add `\"hidden_size\": 64` there",
    ] {
        assert!(err.contains(part), "{part}: {err}");
    }

    let original = edited("video_llava/original", "inter", |c| remove(c, &["intermediate_size"]));
    let err = format!("{:#}", ModelDir::open(&original, None).err().expect("refused"));
    assert!(
        err.contains("config.json: intermediate_size: absent")
            && err.contains("default 11008")
            && err.contains("`model.layers.0.mlp.gate_proj.weight` is [100, 64]")
            && err.contains("`\"intermediate_size\": 100`"),
        "{err}"
    );

    // Grouped-query attention: the default (as many KV heads as heads) is refuted by k_proj.
    let gqa = edited("llama/f32-gqa", "kv", |c| remove(c, &["num_key_value_heads"]));
    let err = format!("{:#}", ModelDir::open(&gqa, None).err().expect("refused"));
    assert!(
        err.contains("num_key_value_heads: absent")
            && err.contains("default 6 (num_attention_heads)")
            && err.contains("`model.layers.0.self_attn.k_proj.weight` is [20, 60]")
            && err.contains("`\"num_key_value_heads\": 2`"),
        "{err}"
    );

    // A default that makes the config impossible names the defaults it took.
    let heads = edited("llama/f32-gqa", "heads", |c| remove(c, &["num_attention_heads"]));
    let err = format!("{:#}", ModelDir::open(&heads, None).err().expect("refused"));
    assert!(
        err.contains("hidden_size: 60 is not a multiple of num_attention_heads = 32")
            && err.contains("LlamaConfig defaults: num_attention_heads = 32"),
        "{err}"
    );

    // num_attention_heads with head_dim written: q_proj shows it.
    let q = edited("video_llava/hf", "q", |c| remove(&mut c["text_config"], &["num_attention_heads"]));
    let err = format!("{:#}", ModelDir::open(&q, None).err().expect("refused"));
    assert!(err.contains("q_proj.weight` is [64, 64]") && err.contains("`\"num_attention_heads\": 4`"), "{err}");
}
