//! The `ragdrive` command line: one module per command that the engine crate implements;
//! the commands of the workspace crates (score, data, memory) are wired in `main.rs`.

pub mod adapters;
pub mod demo;
pub mod eval;
pub mod generate;
pub mod infer;
pub mod memory;
pub mod pixel_input;
pub mod probe_lm;
pub mod probe_mllm;
pub mod probe_topk;
pub mod probe_vision;
pub mod progress;
pub mod prompt;
pub mod query_input;
pub mod ra_icl;
pub mod retriever;
mod value_enums;
pub mod video_budget;

use std::path::Path;

use anyhow::{bail, Result};
use clap::ValueEnum;

use crate::gpu::WeightFormat;
use crate::weights::WeightStore;

/// `--weights`: how weights are stored on the GPU.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum WeightsArg {
    F32,
    F16,
}

impl From<WeightsArg> for WeightFormat {
    fn from(w: WeightsArg) -> Self {
        match w {
            WeightsArg::F32 => WeightFormat::F32,
            WeightsArg::F16 => WeightFormat::F16,
        }
    }
}

/// Parses `--ids 1,2,3`.
pub fn parse_ids(text: &str) -> Result<Vec<u32>> {
    text.split(',')
        .map(|t| t.trim())
        .filter(|t| !t.is_empty())
        .map(|t| t.parse::<u32>().map_err(|_| anyhow::anyhow!("`{t}` in --ids is not a token id")))
        .collect()
}

/// Reads the int64 (or int32) tensor `ids` of a safetensors file (`--ids-file`).
pub fn read_ids_file(path: &Path) -> Result<Vec<u32>> {
    let store = WeightStore::open_files(&[path.to_path_buf()])?;
    let (values, _) = store.ints("ids")?;
    values
        .into_iter()
        .map(|v| u32::try_from(v).map_err(|_| anyhow::anyhow!("{}: id {v} is not a valid token id", path.display())))
        .collect()
}

/// The prompt ids from exactly one of --ids / --ids-file (callers handle --prompt).
pub fn ids_from_args(ids: Option<&str>, ids_file: Option<&Path>) -> Result<Vec<u32>> {
    let out = match (ids, ids_file) {
        (Some(t), None) => parse_ids(t)?,
        (None, Some(p)) => read_ids_file(p)?,
        _ => bail!("give exactly one of --prompt, --ids, --ids-file"),
    };
    if out.is_empty() {
        bail!("the prompt has no tokens");
    }
    Ok(out)
}
