//! LLaMA / Vicuna configuration from an HF `config.json`: `model_type` `llama` directly, the
//! `text_config` of HF `video_llava`, and the top level of original Video-LLaVA (`llava`,
//! LlavaLlamaForCausalLM, a LlamaConfig subclass). Unsupported settings are errors naming
//! the field.

use anyhow::{anyhow, bail, Result};
use serde_json::Value;

#[derive(Debug, Clone, PartialEq)]
pub struct LlamaConfig {
    pub vocab_size: usize,
    pub hidden_size: usize,
    pub intermediate_size: usize,
    pub num_layers: usize,
    pub num_heads: usize,
    pub num_kv_heads: usize,
    pub head_dim: usize,
    pub rms_norm_eps: f32,
    pub rope_theta: f64,
    pub max_position_embeddings: usize,
    pub tie_word_embeddings: bool,
    pub bos_token_id: Option<u32>,
    pub eos_token_ids: Vec<u32>,
}

fn usize_field(cfg: &Value, name: &str, default: Option<usize>) -> Result<usize> {
    match cfg.get(name) {
        Some(v) => v
            .as_u64()
            .map(|x| x as usize)
            .ok_or_else(|| anyhow!("config field `{name}` must be a non-negative integer, got {v}")),
        None => default.ok_or_else(|| anyhow!("config field `{name}` is missing")),
    }
}

/// A token id field given as one number or a list (`eos_token_id` may be either).
pub(crate) fn ids_field(v: Option<&Value>) -> Vec<u32> {
    match v {
        Some(Value::Number(n)) => n.as_u64().map(|x| vec![x as u32]).unwrap_or_default(),
        Some(Value::Array(a)) => a.iter().filter_map(|x| x.as_u64().map(|x| x as u32)).collect(),
        _ => Vec::new(),
    }
}

/// The part of a config.json that describes the language model.
pub fn text_config(root: &Value) -> Result<&Value> {
    match root.get("model_type").and_then(Value::as_str) {
        Some("llama") | Some("llava") | Some("llava_llama") | None => Ok(root),
        Some("video_llava") | Some("llava_next_video") => {
            root.get("text_config").ok_or_else(|| anyhow!("config field `text_config` is missing"))
        }
        Some(other) => bail!("config field `model_type` = `{other}` is not supported (llama, video_llava, llava)"),
    }
}

impl LlamaConfig {
    pub fn from_json(root: &Value) -> Result<Self> {
        let cfg = text_config(root)?;
        if let Some(t) = cfg.get("model_type").and_then(Value::as_str) {
            if !matches!(t, "llama" | "llava" | "llava_llama") {
                bail!("config field `text_config.model_type` = `{t}` is not supported (llama)");
            }
        }
        let act = cfg.get("hidden_act").and_then(Value::as_str).unwrap_or("silu");
        if act != "silu" {
            bail!("config field `hidden_act` = `{act}` is not supported (silu)");
        }
        for flag in ["attention_bias", "mlp_bias"] {
            if cfg.get(flag).and_then(Value::as_bool).unwrap_or(false) {
                bail!("config field `{flag}` = true is not supported (LLaMA has no biases)");
            }
        }
        if let Some(tp) = cfg.get("pretraining_tp").and_then(Value::as_u64) {
            if tp != 1 {
                bail!("config field `pretraining_tp` = {tp} is not supported (1)");
            }
        }
        // RoPE: `rope_theta` at top level (transformers 4) or inside `rope_parameters`
        // (transformers 5); only the default (unscaled) rope type is implemented.
        let mut rope_theta = cfg.get("rope_theta").and_then(Value::as_f64);
        for key in ["rope_scaling", "rope_parameters"] {
            if let Some(rp) = cfg.get(key).filter(|v| !v.is_null()) {
                let kind = rp.get("rope_type").or_else(|| rp.get("type")).and_then(Value::as_str).unwrap_or("default");
                if kind != "default" {
                    bail!("config field `{key}.rope_type` = `{kind}` is not supported (default)");
                }
                if let Some(t) = rp.get("rope_theta").and_then(Value::as_f64) {
                    rope_theta = Some(t);
                }
            }
        }
        let hidden_size = usize_field(cfg, "hidden_size", Some(4096))?;
        let num_heads = usize_field(cfg, "num_attention_heads", Some(32))?;
        if num_heads == 0 {
            bail!("config field `num_attention_heads` must be positive");
        }
        let num_kv_heads = usize_field(cfg, "num_key_value_heads", Some(num_heads))?;
        if num_kv_heads == 0 || num_heads % num_kv_heads != 0 {
            bail!("config field `num_key_value_heads` = {num_kv_heads} must divide num_attention_heads = {num_heads}");
        }
        let head_dim = match cfg.get("head_dim").filter(|v| !v.is_null()) {
            Some(_) => usize_field(cfg, "head_dim", None)?,
            None => hidden_size / num_heads,
        };
        if head_dim % 2 != 0 || head_dim > 256 || head_dim == 0 {
            bail!("config field `head_dim` = {head_dim} is not supported (even, at most 256)");
        }
        let eos = ids_field(cfg.get("eos_token_id"));
        Ok(Self {
            vocab_size: usize_field(cfg, "vocab_size", Some(32000))?,
            hidden_size,
            intermediate_size: usize_field(cfg, "intermediate_size", Some(11008))?,
            num_layers: usize_field(cfg, "num_hidden_layers", Some(32))?,
            num_heads,
            num_kv_heads,
            head_dim,
            rms_norm_eps: cfg.get("rms_norm_eps").and_then(Value::as_f64).unwrap_or(1e-6) as f32,
            rope_theta: rope_theta.unwrap_or(10000.0),
            max_position_embeddings: usize_field(cfg, "max_position_embeddings", Some(2048))?,
            tie_word_embeddings: cfg
                .get("tie_word_embeddings")
                .or_else(|| root.get("tie_word_embeddings"))
                .and_then(Value::as_bool)
                .unwrap_or(false),
            bos_token_id: ids_field(cfg.get("bos_token_id")).first().copied(),
            eos_token_ids: eos,
        })
    }

    pub fn q_width(&self) -> usize {
        self.num_heads * self.head_dim
    }

    pub fn kv_width(&self) -> usize {
        self.num_kv_heads * self.head_dim
    }
}

/// Where the language-model tensors live: one of the layouts of REFERENCE.md section 7.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TensorNames {
    /// Prefix of `embed_tokens`, `layers.N.*` and `norm` (e.g. `model.`).
    pub body: String,
    /// Full name of the LM head weight.
    pub lm_head: String,
}

impl TensorNames {
    /// Detects the layout from the tensor names present: plain `model.*` + `lm_head`,
    /// the HF port's `language_model.model.*` + `language_model.lm_head`, or transformers
    /// 5's `model.language_model.*` + `lm_head`.
    pub fn detect(has: impl Fn(&str) -> bool) -> Result<Self> {
        for (body, head) in [
            ("model.", "lm_head.weight"),
            ("language_model.model.", "language_model.lm_head.weight"),
            ("model.language_model.", "lm_head.weight"),
        ] {
            if has(&format!("{body}embed_tokens.weight")) {
                return Ok(Self { body: body.to_string(), lm_head: head.to_string() });
            }
        }
        bail!("no language-model tensors found (looked for model.embed_tokens.weight, language_model.model.embed_tokens.weight, model.language_model.embed_tokens.weight)")
    }

    pub fn get(&self, rest: &str) -> String {
        format!("{}{rest}", self.body)
    }

    pub fn layer(&self, i: usize, rest: &str) -> String {
        format!("{}layers.{i}.{rest}", self.body)
    }
}
