//! LLaMA / Vicuna settings from a `config.json` object: the top level for `model_type`
//! `llama` and for original Video-LLaVA (`llava`, LlavaLlamaForCausalLM, a LlamaConfig
//! subclass), the `text_config` object for HF `video_llava`. Absent fields take
//! transformers' `LlamaConfig` defaults, the shape fields included (transformers 4 writes a
//! nested `text_config` as a difference from them); each default taken is recorded in
//! [`LlamaConfig::defaulted`] and checked against the checkpoint's tensor shapes at open
//! ([`super::defaulted`]). See docs/llm.md, "Config fields". Unsupported or impossible
//! settings are errors naming the field.

use anyhow::{bail, Result};
use serde::Deserialize;

use crate::models::config_file::Place;

/// The largest size field accepted (16 Mi): far beyond any checkpoint, and small enough that
/// the products of two sizes cannot overflow.
const MAX_SIZE: usize = 1 << 24;

/// transformers' `LlamaConfig` defaults (`configuration_llama.py`) for the shape fields.
const DEFAULT_SHAPES: [(&str, usize); 5] = [
    ("vocab_size", 32000),
    ("hidden_size", 4096),
    ("intermediate_size", 11008),
    ("num_hidden_layers", 32),
    ("num_attention_heads", 32),
];
const DEFAULT_RMS_NORM_EPS: f64 = 1e-6;
const DEFAULT_ROPE_THETA: f64 = 10000.0;
const DEFAULT_MAX_POSITIONS: usize = 2048;

/// The language-model fields of a config object, as written.
#[derive(Debug, Clone, Default, Deserialize)]
pub struct TextConfigJson {
    pub model_type: Option<String>,
    pub hidden_act: Option<String>,
    pub attention_bias: Option<bool>,
    pub mlp_bias: Option<bool>,
    pub pretraining_tp: Option<u64>,
    /// transformers 4 keeps `rope_theta` at the top level, transformers 5 inside
    /// `rope_parameters`.
    pub rope_theta: Option<f64>,
    pub rope_scaling: Option<RopeJson>,
    pub rope_parameters: Option<RopeJson>,
    pub vocab_size: Option<usize>,
    pub hidden_size: Option<usize>,
    pub intermediate_size: Option<usize>,
    pub num_hidden_layers: Option<usize>,
    pub num_attention_heads: Option<usize>,
    pub num_key_value_heads: Option<usize>,
    pub head_dim: Option<usize>,
    pub rms_norm_eps: Option<f64>,
    pub max_position_embeddings: Option<usize>,
    pub tie_word_embeddings: Option<bool>,
    pub bos_token_id: Option<TokenIds>,
    pub eos_token_id: Option<TokenIds>,
}

/// `rope_scaling` / `rope_parameters`.
#[derive(Debug, Clone, Deserialize)]
pub struct RopeJson {
    pub rope_type: Option<String>,
    /// The older spelling of `rope_type`.
    #[serde(rename = "type")]
    pub kind: Option<String>,
    pub rope_theta: Option<f64>,
}

/// A token id field given as one id or a list (`eos_token_id` may be either).
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum TokenIds {
    One(u32),
    Many(Vec<u32>),
}

impl TokenIds {
    pub fn ids(&self) -> Vec<u32> {
        match self {
            Self::One(id) => vec![*id],
            Self::Many(ids) => ids.clone(),
        }
    }
}

/// A field absent from the config that took transformers' `LlamaConfig` default.
#[derive(Debug, Clone, PartialEq)]
pub struct Defaulted {
    pub name: &'static str,
    /// The field as errors name it: `file: text_config.hidden_size`.
    pub field: String,
    /// The value used, as reported.
    pub value: String,
    /// Whether the checkpoint's tensor shapes confirmed the value ([`super::defaulted`]);
    /// false for fields the shapes do not show (`rms_norm_eps`, `rope_theta`, ...).
    pub checked: bool,
}

impl Defaulted {
    /// Records in `list` that `name` of the object at `place` took the default `value`.
    fn record(list: &mut Vec<Self>, place: &Place, name: &'static str, value: String) {
        list.push(Self { name, field: place.field(name), value, checked: false });
    }
}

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
    /// The fields that took transformers' defaults, in config order.
    pub defaulted: Vec<Defaulted>,
}

impl TextConfigJson {
    /// The settings of the object at `place`; `tie_word_embeddings` falls back to
    /// `outer_tie` (HF `video_llava` writes it at the top level).
    pub fn validate(&self, place: &Place, outer_tie: Option<bool>) -> Result<LlamaConfig> {
        if let Some(t) = self.model_type.as_deref().filter(|t| !matches!(*t, "llama" | "llava" | "llava_llama")) {
            bail!("{}: `{t}` is not supported (llama)", place.field("model_type"));
        }
        let act = self.hidden_act.as_deref().unwrap_or("silu");
        if act != "silu" {
            bail!("{}: `{act}` is not supported (silu)", place.field("hidden_act"));
        }
        for (flag, value) in [("attention_bias", self.attention_bias), ("mlp_bias", self.mlp_bias)] {
            if value == Some(true) {
                bail!("{}: true is not supported (LLaMA has no biases)", place.field(flag));
            }
        }
        if let Some(tp) = self.pretraining_tp.filter(|&tp| tp != 1) {
            bail!("{}: {tp} is not supported (1)", place.field("pretraining_tp"));
        }
        // Only the default (unscaled) rope type is implemented. `rope_theta` is read where it
        // was written, the rope object's value winning.
        let mut rope_theta = (self.rope_theta, "rope_theta".to_string());
        for (key, rope) in [("rope_scaling", &self.rope_scaling), ("rope_parameters", &self.rope_parameters)] {
            if let Some(rope) = rope {
                let kind = rope.rope_type.as_deref().or(rope.kind.as_deref()).unwrap_or("default");
                if kind != "default" {
                    bail!("{}: `{kind}` is not supported (default)", place.field(format!("{key}.rope_type")));
                }
                if let Some(theta) = rope.rope_theta {
                    rope_theta = (Some(theta), format!("{key}.rope_theta"));
                }
            }
        }
        let mut defaulted = Vec::new();
        let written = [
            self.vocab_size,
            self.hidden_size,
            self.intermediate_size,
            self.num_hidden_layers,
            self.num_attention_heads,
        ];
        let mut shapes = [0; 5];
        for ((&(field, fallback), out), value) in DEFAULT_SHAPES.iter().zip(&mut shapes).zip(written) {
            *out = match value {
                Some(v) if v == 0 || v > MAX_SIZE => {
                    bail!("{}: {v} is not a size of a LLaMA model (1..={MAX_SIZE})", place.field(field))
                }
                Some(v) => v,
                None => {
                    Defaulted::record(&mut defaulted, place, field, fallback.to_string());
                    fallback
                }
            };
        }
        let [vocab_size, hidden_size, intermediate_size, num_layers, num_heads] = shapes;
        let num_kv_heads = self.num_key_value_heads.unwrap_or_else(|| {
            Defaulted::record(
                &mut defaulted,
                place,
                "num_key_value_heads",
                format!("{num_heads} (num_attention_heads)"),
            );
            num_heads
        });
        let head_dim = match self.head_dim {
            Some(d) => d,
            None if hidden_size.is_multiple_of(num_heads) => {
                let value = format!("{} (hidden_size / num_attention_heads)", hidden_size / num_heads);
                Defaulted::record(&mut defaulted, place, "head_dim", value);
                hidden_size / num_heads
            }
            None => bail!(
                "{}: {hidden_size} is not a multiple of num_attention_heads = {num_heads} (and no head_dim is given){}",
                place.field("hidden_size"),
                defaults_note(&defaulted)
            ),
        };
        if num_kv_heads == 0 || !num_heads.is_multiple_of(num_kv_heads) {
            bail!(
                "{}: {num_kv_heads} must divide num_attention_heads = {num_heads}{}",
                place.field("num_key_value_heads"),
                defaults_note(&defaulted)
            );
        }
        if !head_dim.is_multiple_of(2) || head_dim > 256 || head_dim == 0 {
            bail!(
                "{}: {head_dim} is not supported (even, at most 256){}",
                place.field("head_dim"),
                defaults_note(&defaulted)
            );
        }
        if self.rms_norm_eps.is_none() {
            Defaulted::record(&mut defaulted, place, "rms_norm_eps", format!("{DEFAULT_RMS_NORM_EPS:e}"));
        }
        if rope_theta.0.is_none() {
            Defaulted::record(&mut defaulted, place, "rope_theta", DEFAULT_ROPE_THETA.to_string());
        }
        if self.max_position_embeddings.is_none() {
            Defaulted::record(&mut defaulted, place, "max_position_embeddings", DEFAULT_MAX_POSITIONS.to_string());
        }
        let rms_norm_eps = place.positive_f32("rms_norm_eps", self.rms_norm_eps, DEFAULT_RMS_NORM_EPS)? as f32;
        let rope_theta = place.positive_f32(&rope_theta.1, rope_theta.0, DEFAULT_ROPE_THETA)?;
        Ok(LlamaConfig {
            vocab_size,
            hidden_size,
            intermediate_size,
            num_layers,
            num_heads,
            num_kv_heads,
            head_dim,
            rms_norm_eps,
            rope_theta,
            max_position_embeddings: place.positive(
                "max_position_embeddings",
                self.max_position_embeddings,
                Some(DEFAULT_MAX_POSITIONS),
            )?,
            tie_word_embeddings: self.tie_word_embeddings.or(outer_tie).unwrap_or(false),
            bos_token_id: self.bos_token_id.as_ref().and_then(|ids| ids.ids().first().copied()),
            eos_token_ids: self.eos_token_id.as_ref().map(TokenIds::ids).unwrap_or_default(),
            defaulted,
        })
    }
}

/// For an error that defaulted fields may have caused: which ones, and the fix.
fn defaults_note(defaulted: &[Defaulted]) -> String {
    if defaulted.is_empty() {
        return String::new();
    }
    let listed: Vec<String> = defaulted.iter().map(|d| format!("{} = {}", d.name, d.value)).collect();
    format!(
        " (absent fields took transformers' LlamaConfig defaults: {}; add the checkpoint's values to the config)",
        listed.join(", ")
    )
}

impl LlamaConfig {
    pub fn q_width(&self) -> usize {
        self.num_heads * self.head_dim
    }

    pub fn kv_width(&self) -> usize {
        self.num_kv_heads * self.head_dim
    }

    /// A row of the stacked q / k / v projection: the queries, then the keys and the values.
    pub fn qkv_width(&self) -> usize {
        self.q_width() + 2 * self.kv_width()
    }
}
