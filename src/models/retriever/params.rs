//! `retriever.safetensors`: the retriever's parameters on the host, by name.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use super::config::RetrieverConfig;
use crate::weights::{write_f32_tensors, WeightStore};

/// The weights file's name inside a retriever directory.
pub const WEIGHTS_FILE: &str = "retriever.safetensors";

/// The same parameters saved by PyTorch (`torch.save` of the state dict), read where
/// [`WEIGHTS_FILE`] is absent.
pub const TORCH_WEIGHTS_FILE: &str = "retriever.bin";

/// The weights file of the retriever directory `dir`: [`WEIGHTS_FILE`], else
/// [`TORCH_WEIGHTS_FILE`] where only that exists.
pub fn weights_path(dir: &Path) -> PathBuf {
    let torch = dir.join(TORCH_WEIGHTS_FILE);
    match dir.join(WEIGHTS_FILE) {
        st if !st.exists() && torch.exists() => torch,
        st => st,
    }
}

/// One parameter tensor: its name in `retriever.safetensors` and its shape.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParamSpec {
    pub name: String,
    pub shape: Vec<usize>,
}

impl ParamSpec {
    fn new(name: String, shape: Vec<usize>) -> Self {
        Self { name, shape }
    }

    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The parameters a config needs, in order: `norm.weight`, `norm.bias` [input] (with
/// `layer_norm`), then `layers.{i}.weight` [out, in] and `layers.{i}.bias` [out].
/// (RAG-Driver's `best_model.pth` names them `layer_norm.*` and `layers.{2i}.*`.)
pub fn param_specs(config: &RetrieverConfig) -> Vec<ParamSpec> {
    let mut specs = Vec::new();
    if config.layer_norm {
        specs.push(ParamSpec::new("norm.weight".into(), vec![config.input_dim()]));
        specs.push(ParamSpec::new("norm.bias".into(), vec![config.input_dim()]));
    }
    for (i, &out) in config.dims.iter().enumerate() {
        specs.push(ParamSpec::new(format!("layers.{i}.weight"), vec![out, config.layer_input_dim(i)]));
        specs.push(ParamSpec::new(format!("layers.{i}.bias"), vec![out]));
    }
    specs
}

/// Fails unless every tensor of `store` is one that `config` needs (missing and mis-shaped
/// ones are found when they are read).
pub fn check_tensor_names(store: &WeightStore, config: &RetrieverConfig) -> Result<()> {
    let specs = param_specs(config);
    let expected: HashSet<&str> = specs.iter().map(|s| s.name.as_str()).collect();
    let mut unexpected: Vec<&str> = store.names().filter(|n| !expected.contains(n)).collect();
    unexpected.sort_unstable();
    if let Some(name) = unexpected.first() {
        bail!(
            "unexpected tensor `{name}`: the config has {} Linear layers and layer_norm = {} (expected tensors: {})",
            config.dims.len(),
            config.layer_norm,
            specs.iter().map(|s| s.name.as_str()).collect::<Vec<_>>().join(", ")
        );
    }
    Ok(())
}

/// A retriever's parameters (or gradients), in [`param_specs`] order.
#[derive(Debug, Clone, PartialEq)]
pub struct RetrieverParams {
    pub config: RetrieverConfig,
    pub values: Vec<Vec<f32>>,
}

impl RetrieverParams {
    /// Builds the parameters tensor by tensor from `get`, which receives each spec and
    /// returns its values; lengths are checked.
    pub fn from_fn(config: &RetrieverConfig, mut get: impl FnMut(&ParamSpec) -> Result<Vec<f32>>) -> Result<Self> {
        let values = param_specs(config)
            .iter()
            .map(|spec| {
                let v = get(spec)?;
                if v.len() != spec.len() {
                    bail!("tensor `{}` has {} values, expected {:?}", spec.name, v.len(), spec.shape);
                }
                Ok(v)
            })
            .collect::<Result<_>>()?;
        Ok(Self { config: config.clone(), values })
    }

    /// Reads every parameter from `store`, which must hold exactly the tensors `config`
    /// needs with their shapes (errors name the tensor).
    pub fn from_store(store: &WeightStore, config: &RetrieverConfig) -> Result<Self> {
        check_tensor_names(store, config)?;
        Self::from_fn(config, |spec| store.f32(&spec.name, &spec.shape))
    }

    /// Loads `DIR/retriever.json` and `DIR/retriever.safetensors` (or `retriever.bin`).
    pub fn load(dir: &Path) -> Result<Self> {
        let config = RetrieverConfig::load(dir)?;
        let path = weights_path(dir);
        let store = WeightStore::open_files(std::slice::from_ref(&path))?;
        Self::from_store(&store, &config).with_context(|| format!("loading {}", path.display()))
    }

    /// Writes `DIR/retriever.safetensors` then `DIR/retriever.json`, each atomically
    /// (the layout [`RetrieverParams::load`] reads), creating `DIR` if needed.
    pub fn save(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let specs = param_specs(&self.config);
        let tensors: Vec<(&str, Vec<usize>, &[f32])> =
            specs.iter().zip(&self.values).map(|(s, v)| (s.name.as_str(), s.shape.clone(), v.as_slice())).collect();
        write_f32_tensors(&dir.join(WEIGHTS_FILE), &tensors)?;
        self.config.save(dir)
    }

    /// The values of the tensor called `name`.
    pub fn get(&self, name: &str) -> Option<&[f32]> {
        param_specs(&self.config).iter().position(|s| s.name == name).map(|i| self.values[i].as_slice())
    }

    /// LayerNorm weight and bias, when the config has the LayerNorm.
    pub fn norm(&self) -> Option<(&[f32], &[f32])> {
        self.config.layer_norm.then(|| (self.values[0].as_slice(), self.values[1].as_slice()))
    }

    /// Weight [out, in] and bias [out] of Linear layer `i`.
    pub fn linear(&self, i: usize) -> (&[f32], &[f32]) {
        let base = if self.config.layer_norm { 2 } else { 0 } + 2 * i;
        (&self.values[base], &self.values[base + 1])
    }
}
