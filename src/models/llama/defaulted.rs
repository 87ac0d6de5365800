//! The config fields that took transformers' `LlamaConfig` defaults ([`Defaulted`]),
//! checked against the checkpoint's tensor shapes when a model directory opens, so that a
//! diff-style config whose omitted field does not equal the default is an error naming the
//! field, the default used, the shape found and the fix, not a 7B-sized load or a silently
//! wrong model. What the shapes show (docs/llm.md, "Config fields"):
//! - `vocab_size`, `hidden_size`: `embed_tokens.weight` is [vocab_size, hidden_size];
//! - `intermediate_size`: `layers.0.mlp.gate_proj.weight` is [intermediate_size, hidden_size];
//! - `num_hidden_layers`: the layer indices in the tensor names;
//! - `num_key_value_heads`: `layers.0.self_attn.k_proj.weight` has kv_heads x head_dim rows;
//! - `num_attention_heads`: `q_proj` has heads x head_dim rows where `head_dim` is written,
//!   else `k_proj` has kv_heads x hidden / heads rows where `num_key_value_heads` is written;
//!   with both head counts and `head_dim` absent the shapes do not show it.
//!
//! `head_dim` (hidden / heads), `rms_norm_eps`, `rope_theta` and `max_position_embeddings`
//! are not in the shapes; they stay unchecked and `ragdrive inspect` lists them as such.

use anyhow::{bail, Result};

use super::config::{Defaulted, LlamaConfig};
use super::model::decoder_tensor_names;
use crate::weights::WeightStore;

/// What the checkpoint says about one field: where it shows, and the value it implies.
struct Evidence {
    /// The tensor, or the layers, that show the field.
    seen: String,
    /// What the config's value needs there.
    expected: usize,
    found: usize,
    /// The field's value that gives `found` (`None`: none does).
    implied: Option<usize>,
}

/// The number of layers the checkpoint holds under `{body}.layers.N.`, `None` without any.
fn layer_count(store: &WeightStore, body: &str) -> Option<usize> {
    let prefix = format!("{body}.layers.");
    store.names().filter_map(|n| n.strip_prefix(&prefix)?.split('.').next()?.parse::<usize>().ok()).max().map(|n| n + 1)
}

/// `numerator / denominator` where it divides evenly.
fn exact_div(numerator: usize, denominator: usize) -> Option<usize> {
    (denominator != 0 && numerator.is_multiple_of(denominator)).then(|| numerator / denominator)
}

/// Checks `cfg`'s defaulted fields against `store`, marking those the shapes confirm. A
/// checkpoint without decoder tensors is left for loading to report.
pub fn check(cfg: &mut LlamaConfig, store: &WeightStore) -> Result<()> {
    let Some((body, _)) = decoder_tensor_names(store) else { return Ok(()) };
    let is_defaulted = |name: &str| cfg.defaulted.iter().any(|d| d.name == name);
    let (head_dim_given, kv_given) = (!is_defaulted("head_dim"), !is_defaulted("num_key_value_heads"));
    let tensor = |name: &str| {
        let name = format!("{body}.{name}");
        store.shape(&name).filter(|s| s.len() == 2).map(|shape| (format!("`{name}` is {shape:?}"), shape))
    };
    let embed = tensor("embed_tokens.weight");
    let gate = tensor("layers.0.mlp.gate_proj.weight");
    let q = tensor("layers.0.self_attn.q_proj.weight");
    let k = tensor("layers.0.self_attn.k_proj.weight");
    let evidence = |name: &str| -> Option<Evidence> {
        let dim_of = |t: &Option<(String, Vec<usize>)>,
                      dim: usize,
                      expected: usize,
                      implied: &dyn Fn(usize) -> Option<usize>| {
            t.as_ref().map(|(seen, shape)| Evidence {
                seen: seen.clone(),
                expected,
                found: shape[dim],
                implied: implied(shape[dim]),
            })
        };
        match name {
            "vocab_size" => dim_of(&embed, 0, cfg.vocab_size, &Some),
            "hidden_size" => dim_of(&embed, 1, cfg.hidden_size, &Some),
            "intermediate_size" => dim_of(&gate, 0, cfg.intermediate_size, &Some),
            "num_hidden_layers" => layer_count(store, body).map(|n| Evidence {
                seen: format!("the checkpoint holds `{body}.layers.0` .. `{body}.layers.{}`", n - 1),
                expected: cfg.num_layers,
                found: n,
                implied: Some(n),
            }),
            "num_key_value_heads" => dim_of(&k, 0, cfg.kv_width(), &|r| exact_div(r, cfg.head_dim)),
            "num_attention_heads" if head_dim_given => dim_of(&q, 0, cfg.q_width(), &|r| exact_div(r, cfg.head_dim)),
            "num_attention_heads" if kv_given => {
                dim_of(&k, 0, cfg.kv_width(), &|r| exact_div(cfg.num_kv_heads * cfg.hidden_size, r))
            }
            _ => None,
        }
    };
    let mut checked = Vec::new();
    for d in &cfg.defaulted {
        let Some(e) = evidence(d.name) else { continue };
        if e.found != e.expected {
            bail!("{}", mismatch(d, &e));
        }
        checked.push(d.name);
    }
    for d in &mut cfg.defaulted {
        d.checked = checked.contains(&d.name);
    }
    Ok(())
}

fn mismatch(d: &Defaulted, e: &Evidence) -> String {
    let fix = match e.implied {
        Some(v) => format!("add `\"{}\": {v}` there", d.name),
        None => format!("add the checkpoint's `{}` there", d.name),
    };
    format!(
        "{}: absent, so transformers' LlamaConfig default {} was used, which needs {} where {} ({} found); {fix}",
        d.field, d.value, e.expected, e.seen, e.found
    )
}
