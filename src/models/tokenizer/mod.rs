//! A model directory's tokenizer: `tokenizer.json` (HF `tokenizers` format) where it is
//! there, else a LLaMA SentencePiece `tokenizer.model` (the original Video-LLaVA ships only
//! that and `tokenizer_config.json`), converted as transformers converts it for
//! `LlamaTokenizerFast` ([`llama_spm`]).

pub mod llama_spm;
pub mod spm_proto;

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Result};
use serde::Deserialize;
use tokenizers::Tokenizer;

use crate::models::config_file;
use llama_spm::SpecialTokensAdded;
use spm_proto::SpmModel;

/// The tokenizer file of a model directory.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum TokenizerFile {
    /// `tokenizer.json`.
    Json(PathBuf),
    /// `tokenizer.model`, with `tokenizer_config.json` beside it when there is one.
    SentencePiece(PathBuf),
}

impl TokenizerFile {
    /// The tokenizer file in `dir`: `tokenizer.json` first, else `tokenizer.model`.
    pub fn find(dir: &Path) -> Option<Self> {
        let json = dir.join("tokenizer.json");
        let spm = dir.join("tokenizer.model");
        if json.exists() {
            Some(Self::Json(json))
        } else if spm.exists() {
            Some(Self::SentencePiece(spm))
        } else {
            None
        }
    }

    /// What the engine does differently from transformers with this file, for `ragdrive
    /// inspect`: a `tokenizer.model` whose `tokenizer_config.json` sets `legacy: false` is
    /// still converted in legacy mode (docs/checkpoints.md, "Tokenizer").
    pub fn note(&self) -> Result<Option<String>> {
        let Self::SentencePiece(path) = self else { return Ok(None) };
        let config = path.with_file_name("tokenizer_config.json");
        if !config.exists() || config_file::read::<TokenizerConfigJson>(&config)?.legacy != Some(false) {
            return Ok(None);
        }
        Ok(Some(format!(
            "{}: legacy is false, but tokenizer.model is converted in legacy mode: after a special token \
             (`</s>USER:`) the ids differ from transformers' LlamaTokenizer with legacy=False (docs/checkpoints.md)",
            config.display()
        )))
    }

    pub fn load(&self) -> Result<Tokenizer> {
        match self {
            Self::Json(path) => read_json_tokenizer(path),
            Self::SentencePiece(path) => {
                let config = path.with_file_name("tokenizer_config.json");
                let added = if config.exists() { special_tokens_added(&config)? } else { DEFAULT_ADDED };
                read_sentencepiece(path, added)
            }
        }
    }
}

/// The tokenizer of `dir` (see [`TokenizerFile::find`]), `None` where it has no tokenizer file.
pub fn load_dir(dir: &Path) -> Result<Option<Tokenizer>> {
    TokenizerFile::find(dir).map(|file| file.load()).transpose()
}

/// Reads a `tokenizer.json`. The library panics on some malformed files (an `expect` in its
/// decoder deserialisation); such a panic becomes an error here.
pub fn read_json_tokenizer(path: &Path) -> Result<Tokenizer> {
    match std::panic::catch_unwind(|| Tokenizer::from_file(path)) {
        Ok(result) => result.map_err(|e| anyhow!("{}: {e}", path.display())),
        Err(_) => bail!("{}: not a valid tokenizer file (the tokenizers library panicked on it)", path.display()),
    }
}

/// Reads a LLaMA SentencePiece BPE `tokenizer.model`; errors name the file.
pub fn read_sentencepiece(path: &Path, added: SpecialTokensAdded) -> Result<Tokenizer> {
    let data = std::fs::read(path).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    let model =
        SpmModel::parse(&data).map_err(|e| anyhow!("{}: not a valid SentencePiece model: {e}", path.display()))?;
    llama_spm::build(&model, added).map_err(|e| anyhow!("{}: {e}", path.display()))
}

/// `LlamaTokenizer`'s defaults: BOS added, EOS not.
const DEFAULT_ADDED: SpecialTokensAdded = SpecialTokensAdded { bos: true, eos: false };

/// The part of `tokenizer_config.json` read here.
#[derive(Deserialize)]
struct TokenizerConfigJson {
    add_bos_token: Option<bool>,
    add_eos_token: Option<bool>,
    legacy: Option<bool>,
}

fn special_tokens_added(path: &Path) -> Result<SpecialTokensAdded> {
    let json: TokenizerConfigJson = config_file::read(path)?;
    Ok(SpecialTokensAdded {
        bos: json.add_bos_token.unwrap_or(DEFAULT_ADDED.bos),
        eos: json.add_eos_token.unwrap_or(DEFAULT_ADDED.eos),
    })
}
