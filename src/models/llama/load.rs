//! Opening an HF-layout model directory: config.json, weights, optional tokenizer.json and
//! generation_config.json.

use std::path::Path;

use anyhow::{anyhow, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};

use super::config::{ids_field, LlamaConfig};
use super::model::Llama;
use crate::gpu::{GpuContext, WeightFormat};
use crate::weights::WeightStore;

/// Reads and parses `dir/config.json`.
pub fn read_config_json(dir: &Path) -> Result<serde_json::Value> {
    let path = dir.join("config.json");
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

/// Stop ids from generation_config.json (if present) or the config's eos ids.
fn eos_ids(dir: &Path, cfg: &LlamaConfig) -> Result<Vec<u32>> {
    let path = dir.join("generation_config.json");
    if path.exists() {
        let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
        let json: serde_json::Value =
            serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
        let ids = ids_field(json.get("eos_token_id"));
        if !ids.is_empty() {
            return Ok(ids);
        }
    }
    Ok(cfg.eos_token_ids.clone())
}

/// A loaded language model with what generation needs beside the weights.
pub struct LanguageModel {
    pub model: Llama,
    pub tokenizer: Option<tokenizers::Tokenizer>,
    pub eos_ids: Vec<u32>,
    pub config_json: serde_json::Value,
}

/// The weight format to use: the request, else f16 where the adapter can unpack it.
pub fn choose_format(ctx: &GpuContext, requested: Option<WeightFormat>) -> WeightFormat {
    requested.unwrap_or(if ctx.adapter.f16_weights { WeightFormat::F16 } else { WeightFormat::F32 })
}

impl LanguageModel {
    /// Loads a model directory with a progress bar on stderr for large checkpoints.
    pub fn open(ctx: &GpuContext, dir: &Path, format: WeightFormat) -> Result<Self> {
        let config_json = read_config_json(dir)?;
        let cfg = LlamaConfig::from_json(&config_json).with_context(|| format!("{}/config.json", dir.display()))?;
        let store = WeightStore::open_dir(dir)?;
        let tensors = 3 + 9 * cfg.num_layers as u64;
        let bar = if tensors > 40 {
            ProgressBar::new(tensors).with_style(
                ProgressStyle::with_template("loading {bar:30} {pos}/{len} {msg}").expect("static template"),
            )
        } else {
            ProgressBar::hidden()
        };
        let model = Llama::load(ctx, &store, cfg.clone(), format, &|name| {
            bar.inc(1);
            bar.set_message(name.to_string());
        })?;
        bar.finish_and_clear();
        let tok_path = dir.join("tokenizer.json");
        let tokenizer = if tok_path.exists() {
            Some(tokenizers::Tokenizer::from_file(&tok_path).map_err(|e| anyhow!("{}: {e}", tok_path.display()))?)
        } else {
            None
        };
        Ok(Self { eos_ids: eos_ids(dir, &cfg)?, model, tokenizer, config_json })
    }

    pub fn tokenizer(&self) -> Result<&tokenizers::Tokenizer> {
        self.tokenizer
            .as_ref()
            .ok_or_else(|| anyhow!("the model directory has no tokenizer.json; pass --ids instead of --prompt"))
    }

    /// Tokenizes text; `bos` controls whether the tokenizer's special tokens (BOS) are added.
    pub fn encode(&self, text: &str, bos: bool) -> Result<Vec<u32>> {
        let enc = self.tokenizer()?.encode(text, bos).map_err(|e| anyhow!("tokenizing: {e}"))?;
        Ok(enc.get_ids().to_vec())
    }

    pub fn decode(&self, ids: &[u32]) -> Result<String> {
        self.tokenizer()?.decode(ids, true).map_err(|e| anyhow!("decoding: {e}"))
    }
}
