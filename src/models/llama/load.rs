//! The language model of a model directory with what generation needs beside the weights:
//! the tokenizer (`tokenizer.json` or `tokenizer.model`, optional) and the stop ids
//! (`generation_config.json`, optional).

use std::path::Path;

use anyhow::{anyhow, Result};
use serde::Deserialize;

use super::config::TokenIds;
use super::model::Llama;
use crate::gpu::{GpuContext, WeightFormat};
use crate::models::config_file;
use crate::models::model_dir::ModelDir;
use crate::models::tokenizer;
use crate::progress::Progress;

/// The part of `generation_config.json` read here.
#[derive(Deserialize)]
struct GenerationConfigJson {
    eos_token_id: Option<TokenIds>,
}

/// Stop ids from generation_config.json (if present and non-empty), else the config's.
fn eos_ids(dir: &Path, config_eos: &[u32]) -> Result<Vec<u32>> {
    let path = dir.join("generation_config.json");
    if path.exists() {
        let json: GenerationConfigJson = config_file::read(&path)?;
        let ids = json.eos_token_id.as_ref().map(TokenIds::ids).unwrap_or_default();
        if !ids.is_empty() {
            return Ok(ids);
        }
    }
    Ok(config_eos.to_vec())
}

/// A loaded language model with what generation needs beside the weights.
pub struct LanguageModel {
    pub model: Llama,
    pub tokenizer: Option<tokenizers::Tokenizer>,
    pub eos_ids: Vec<u32>,
}

/// The weight format to use: the request, else f16 where the adapter can unpack it.
pub fn choose_format(ctx: &GpuContext, requested: Option<WeightFormat>) -> WeightFormat {
    requested.unwrap_or(if ctx.adapter.f16_weights { WeightFormat::F16 } else { WeightFormat::F32 })
}

impl LanguageModel {
    /// Opens `dir` ([`ModelDir::open`]) and loads its language model.
    pub fn open(ctx: &GpuContext, dir: &Path, format: WeightFormat, progress: &dyn Progress) -> Result<Self> {
        Self::load(ctx, &ModelDir::open(dir, None)?, format, progress)
    }

    /// Loads the language model of an opened directory, reporting each tensor to
    /// `progress` (one job, `loading`).
    pub fn load(ctx: &GpuContext, dir: &ModelDir, format: WeightFormat, progress: &dyn Progress) -> Result<Self> {
        let cfg = dir.text()?.clone();
        progress.start("loading", Llama::tensor_count(&cfg));
        let model = Llama::load(&dir.vars(ctx, format).with_progress(progress), cfg);
        progress.finish();
        let model = model?;
        let tokenizer = tokenizer::load_dir(&dir.path)?;
        Ok(Self { eos_ids: eos_ids(&dir.path, &model.cfg.eos_token_ids)?, model, tokenizer })
    }

    pub fn tokenizer(&self) -> Result<&tokenizers::Tokenizer> {
        self.tokenizer.as_ref().ok_or_else(|| {
            anyhow!("the model directory has no tokenizer.json or tokenizer.model; pass --ids instead of --prompt")
        })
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
