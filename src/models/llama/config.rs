//! LLaMA / Vicuna settings from a `config.json` object: the top level for `model_type`
//! `llama` and for original Video-LLaVA (`llava`, LlavaLlamaForCausalLM, a LlamaConfig
//! subclass), the `text_config` object for HF `video_llava`. The shape fields are required;
//! the others, absent, take transformers' `LlamaConfig` defaults (docs/llm.md, "Config
//! fields"). Unsupported or impossible settings are errors naming the field.

use anyhow::{bail, Result};
use serde::Deserialize;

use crate::models::config_file::Place;

/// The largest size field accepted (16 Mi): far beyond any checkpoint, and small enough that
/// the products of two sizes cannot overflow.
const MAX_SIZE: usize = 1 << 24;

/// Appended to a missing shape field's error.
const SHAPE_FIELD_HINT: &str = " (shape fields have no default: a config written by transformers 4 as a \
     difference from LlamaConfig's defaults, as HF ports write `text_config`, needs them added; the defaults \
     are vocab_size 32000, hidden_size 4096, intermediate_size 11008, num_hidden_layers 32, num_attention_heads 32)";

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
        let shape = |field: &str, value: Option<usize>| -> Result<usize> {
            match value {
                None => bail!("{}: required field is missing{SHAPE_FIELD_HINT}", place.field(field)),
                Some(v) if v == 0 || v > MAX_SIZE => {
                    bail!("{}: {v} is not a size of a LLaMA model (1..={MAX_SIZE})", place.field(field))
                }
                Some(v) => Ok(v),
            }
        };
        let vocab_size = shape("vocab_size", self.vocab_size)?;
        let hidden_size = shape("hidden_size", self.hidden_size)?;
        let intermediate_size = shape("intermediate_size", self.intermediate_size)?;
        let num_layers = shape("num_hidden_layers", self.num_hidden_layers)?;
        let num_heads = shape("num_attention_heads", self.num_attention_heads)?;
        let num_kv_heads = self.num_key_value_heads.unwrap_or(num_heads);
        if num_kv_heads == 0 || !num_heads.is_multiple_of(num_kv_heads) {
            bail!(
                "{}: {num_kv_heads} must divide num_attention_heads = {num_heads}",
                place.field("num_key_value_heads")
            );
        }
        let head_dim = match self.head_dim {
            Some(d) => d,
            None if hidden_size.is_multiple_of(num_heads) => hidden_size / num_heads,
            None => bail!(
                "{}: {hidden_size} is not a multiple of num_attention_heads = {num_heads} (and no head_dim is given)",
                place.field("hidden_size")
            ),
        };
        if !head_dim.is_multiple_of(2) || head_dim > 256 || head_dim == 0 {
            bail!("{}: {head_dim} is not supported (even, at most 256)", place.field("head_dim"));
        }
        let rms_norm_eps = place.positive_f32("rms_norm_eps", self.rms_norm_eps, 1e-6)? as f32;
        let rope_theta = place.positive_f32(&rope_theta.1, rope_theta.0, 10000.0)?;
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
                Some(2048),
            )?,
            tie_word_embeddings: self.tie_word_embeddings.or(outer_tie).unwrap_or(false),
            bos_token_id: self.bos_token_id.as_ref().and_then(|ids| ids.ids().first().copied()),
            eos_token_ids: self.eos_token_id.as_ref().map(TokenIds::ids).unwrap_or_default(),
        })
    }
}

impl LlamaConfig {
    pub fn q_width(&self) -> usize {
        self.num_heads * self.head_dim
    }

    pub fn kv_width(&self) -> usize {
        self.num_kv_heads * self.head_dim
    }
}
