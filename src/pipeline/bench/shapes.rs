//! The model shapes `ragdrive bench` builds with random weights: Vicuna-7B (the LLM of
//! RAG-Driver / Video-LLaVA-7B) with LanguageBind's ViT-L/14 video tower, and the bundled
//! demo model (`assets/model`), each with the tensor names their loaders read.

use crate::kernels::Activation;
use crate::models::llama::LlamaConfig;
use crate::models::vision::{ConfigSelect, VisionConfig};

/// A named model shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModelShape {
    /// Vicuna-7B v1.5: hidden 4096, MLP 11008, 32 heads, vocab 32000, 4096 positions, 32
    /// layers (unless cut); LanguageBind ViT-L/14 tower, 8 frames of 224 px.
    SevenB,
    /// The demo model of `assets/model`: hidden 256, MLP 704, 4 heads, vocab 868, 4 layers;
    /// its 3-layer 128-wide tower on 8 frames of 64 px.
    Tiny,
}

impl ModelShape {
    /// The decoder, with `layers` layers instead of the shape's own count when given.
    pub fn llama(self, layers: Option<usize>) -> LlamaConfig {
        let (vocab, hidden, intermediate, own_layers, heads, positions) = match self {
            ModelShape::SevenB => (32000, 4096, 11008, 32, 32, 4096),
            ModelShape::Tiny => (868, 256, 704, 4, 4, 1024),
        };
        LlamaConfig {
            vocab_size: vocab,
            hidden_size: hidden,
            intermediate_size: intermediate,
            num_layers: layers.unwrap_or(own_layers),
            num_heads: heads,
            num_kv_heads: heads,
            head_dim: hidden / heads,
            rms_norm_eps: 1e-5,
            rope_theta: 10000.0,
            max_position_embeddings: positions,
            tie_word_embeddings: false,
            bos_token_id: Some(1),
            eos_token_ids: vec![2],
            defaulted: Vec::new(),
        }
    }

    /// The video tower (LanguageBind: temporal attention over 8 frames, erf GELU).
    pub fn tower(self) -> VisionConfig {
        let (hidden, intermediate, heads, layers, image, patch) = match self {
            ModelShape::SevenB => (1024, 4096, 16, 24, 224, 14),
            ModelShape::Tiny => (128, 512, 4, 3, 64, 16),
        };
        VisionConfig {
            hidden_size: hidden,
            intermediate_size: intermediate,
            num_heads: heads,
            num_layers: layers,
            num_channels: 3,
            image_size: image,
            patch_size: patch,
            layer_norm_eps: 1e-5,
            activation: Activation::Gelu,
            temporal_frames: Some(8),
            feature_layer: -2,
            select: ConfigSelect::Patches,
            lora: None,
        }
    }
}

/// The tensors of a LLaMA checkpoint of `cfg` (HF `LlamaForCausalLM` names, untied head).
pub fn llama_tensors(cfg: &LlamaConfig) -> Vec<(String, Vec<usize>)> {
    let (v, h, i) = (cfg.vocab_size, cfg.hidden_size, cfg.intermediate_size);
    let (qw, kvw) = (cfg.q_width(), cfg.kv_width());
    let mut t = vec![("model.embed_tokens.weight".to_string(), vec![v, h])];
    for l in 0..cfg.num_layers {
        let p = format!("model.layers.{l}");
        t.extend([
            (format!("{p}.input_layernorm.weight"), vec![h]),
            (format!("{p}.self_attn.q_proj.weight"), vec![qw, h]),
            (format!("{p}.self_attn.k_proj.weight"), vec![kvw, h]),
            (format!("{p}.self_attn.v_proj.weight"), vec![kvw, h]),
            (format!("{p}.self_attn.o_proj.weight"), vec![h, qw]),
            (format!("{p}.post_attention_layernorm.weight"), vec![h]),
            (format!("{p}.mlp.gate_proj.weight"), vec![i, h]),
            (format!("{p}.mlp.up_proj.weight"), vec![i, h]),
            (format!("{p}.mlp.down_proj.weight"), vec![h, i]),
        ]);
    }
    t.push(("model.norm.weight".to_string(), vec![h]));
    t.push(("lm_head.weight".to_string(), vec![v, h]));
    t
}

/// `{scope}.{q,k,v,out}_proj.{weight,bias}` of a width-`d` CLIP attention.
fn attention_tensors(scope: &str, d: usize) -> Vec<(String, Vec<usize>)> {
    ["q_proj", "k_proj", "v_proj", "out_proj"]
        .iter()
        .flat_map(|p| [(format!("{scope}.{p}.weight"), vec![d, d]), (format!("{scope}.{p}.bias"), vec![d])])
        .collect()
}

/// `{scope}.{weight,bias}` of a LayerNorm of width `d`.
fn norm_tensors(scope: &str, d: usize) -> [(String, Vec<usize>); 2] {
    [(format!("{scope}.weight"), vec![d]), (format!("{scope}.bias"), vec![d])]
}

/// The tensors of a CLIP vision tower of `cfg` (HF `CLIPVisionTransformer` names, at the
/// root), with LanguageBind's temporal parts when `cfg` has temporal frames.
pub fn tower_tensors(cfg: &VisionConfig) -> Vec<(String, Vec<usize>)> {
    let (d, i, p, c) = (cfg.hidden_size, cfg.intermediate_size, cfg.patch_size, cfg.num_channels);
    let mut t = vec![
        ("embeddings.patch_embedding.weight".to_string(), vec![d, c, p, p]),
        ("embeddings.class_embedding".to_string(), vec![d]),
        ("embeddings.position_embedding.weight".to_string(), vec![cfg.tokens(), d]),
    ];
    t.extend(norm_tensors("pre_layrnorm", d));
    for l in 0..cfg.num_layers {
        let s = format!("encoder.layers.{l}");
        t.extend(norm_tensors(&format!("{s}.layer_norm1"), d));
        t.extend(norm_tensors(&format!("{s}.layer_norm2"), d));
        t.extend(attention_tensors(&format!("{s}.self_attn"), d));
        t.extend([
            (format!("{s}.mlp.fc1.weight"), vec![i, d]),
            (format!("{s}.mlp.fc1.bias"), vec![i]),
            (format!("{s}.mlp.fc2.weight"), vec![d, i]),
            (format!("{s}.mlp.fc2.bias"), vec![d]),
        ]);
        if let Some(frames) = cfg.temporal_frames {
            t.push((format!("{s}.temporal_embedding"), vec![1, frames, d]));
            t.extend(norm_tensors(&format!("{s}.temporal_layer_norm1"), d));
            t.extend(attention_tensors(&format!("{s}.temporal_attn"), d));
        }
    }
    t.extend(norm_tensors("post_layernorm", d));
    t
}
