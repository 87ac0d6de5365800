//! `retriever.json`: the widths and options of the hybrid-embedding MLP.

use std::path::Path;

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

/// The configuration file's name inside a retriever directory.
pub const CONFIG_FILE: &str = "retriever.json";

/// The retriever's layout (docs/retrieval.md): an optional LayerNorm over the
/// `video_dim + signal_dim` inputs, then Linear layers of output widths `dims` with erf
/// GELU between them (none after the last), then L2 normalisation. RAG-Driver's public
/// code is `video_dim` 1024, `signal_dim` 28, `dims` [2048, 4096, 2048, 4096, 8192].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RetrieverConfig {
    pub video_dim: usize,
    pub signal_dim: usize,
    pub dims: Vec<usize>,
    #[serde(default = "default_layer_norm")]
    pub layer_norm: bool,
    #[serde(default = "default_layer_norm_eps")]
    pub layer_norm_eps: f64,
    /// Only `gelu` (erf form, PyTorch `nn.GELU()`) is supported.
    #[serde(default = "default_activation")]
    pub activation: String,
}

fn default_layer_norm() -> bool {
    true
}

fn default_layer_norm_eps() -> f64 {
    1e-5
}

fn default_activation() -> String {
    "gelu".into()
}

impl RetrieverConfig {
    /// RAG-Driver's public layout for a given video embedding width.
    pub fn with_dims(video_dim: usize, signal_dim: usize, dims: Vec<usize>, layer_norm: bool) -> Self {
        Self {
            video_dim,
            signal_dim,
            dims,
            layer_norm,
            layer_norm_eps: default_layer_norm_eps(),
            activation: default_activation(),
        }
    }

    /// Width of one input row: the video embedding, then the signals.
    pub fn input_dim(&self) -> usize {
        self.video_dim + self.signal_dim
    }

    /// Width of the embedding (the last layer's output).
    pub fn output_dim(&self) -> usize {
        *self.dims.last().expect("validated: at least one layer")
    }

    /// Input width of Linear layer `i`.
    pub fn layer_input_dim(&self, i: usize) -> usize {
        if i == 0 {
            self.input_dim()
        } else {
            self.dims[i - 1]
        }
    }

    pub fn validate(&self) -> Result<()> {
        if self.input_dim() == 0 {
            bail!("video_dim + signal_dim must be positive");
        }
        if self.dims.is_empty() {
            bail!("`dims` must list at least one layer width");
        }
        if let Some(i) = self.dims.iter().position(|&d| d == 0) {
            bail!("`dims[{i}]` is 0; layer widths must be positive");
        }
        if !(self.layer_norm_eps.is_finite() && self.layer_norm_eps > 0.0) {
            bail!("`layer_norm_eps` must be a positive number, got {}", self.layer_norm_eps);
        }
        if self.activation != "gelu" {
            bail!("`activation` must be \"gelu\" (erf GELU, as RAG-Driver's nn.GELU()), got \"{}\"", self.activation);
        }
        Ok(())
    }

    /// Reads and validates `DIR/retriever.json`.
    pub fn load(dir: &Path) -> Result<Self> {
        let path = dir.join(CONFIG_FILE);
        let config: Self = crate::models::config_file::read(&path)?;
        config.validate().with_context(|| format!("invalid {}", path.display()))?;
        Ok(config)
    }

    /// Writes `DIR/retriever.json` atomically.
    pub fn save(&self, dir: &Path) -> Result<()> {
        let mut text = serde_json::to_string_pretty(self).context("serialising the retriever config")?;
        text.push('\n');
        Ok(ragdrive_core::atomic::write_atomic(&dir.join(CONFIG_FILE), text.as_bytes())?)
    }
}
