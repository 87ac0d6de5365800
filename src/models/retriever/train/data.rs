//! Training samples: retriever input rows with the text whose TF-IDF similarity defines
//! positives and negatives, from a memory database or from an inputs file plus a texts
//! file.

use std::path::Path;

use anyhow::{bail, Context, Result};
use serde::Deserialize;

use super::super::embed::check_rows;
use super::super::io::read_matrix;

/// `n` samples: `inputs` [n, input_dim] and, per sample, `action + " " + justification`.
pub struct TrainingSet {
    pub inputs: Vec<f32>,
    pub input_dim: usize,
    pub texts: Vec<String>,
}

/// One element of a texts file (`[{"action": ..., "justification": ...}, ...]`, one per
/// input row, in row order).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SampleText {
    action: String,
    justification: String,
}

impl TrainingSet {
    pub fn new(inputs: Vec<f32>, input_dim: usize, texts: Vec<String>) -> Result<Self> {
        check_rows(&inputs, texts.len(), input_dim, "training inputs")?;
        Ok(Self { inputs, input_dim, texts })
    }

    pub fn len(&self) -> usize {
        self.texts.len()
    }

    pub fn is_empty(&self) -> bool {
        self.texts.is_empty()
    }

    pub fn row(&self, i: usize) -> &[f32] {
        &self.inputs[i * self.input_dim..(i + 1) * self.input_dim]
    }

    /// Every entry of a memory database: its stored retriever input and its human
    /// action and justification.
    pub fn from_memory(dir: &Path) -> Result<Self> {
        let memory = ragdrive_memory::Memory::open(dir).with_context(|| format!("opening memory {}", dir.display()))?;
        let input_dim = memory.header().retrieval_input_dim as usize;
        let texts =
            memory.records().iter().map(|r| ragdrive_memory::tfidf::sample_text(&r.action, &r.justification)).collect();
        Self::new(memory.retrieval_inputs().to_vec(), input_dim, texts)
            .with_context(|| format!("memory {}", dir.display()))
    }

    /// `inputs`: a safetensors file with an f32/f16/bf16 tensor `input` [N, W]; `texts`: a
    /// JSON array of N `{"action", "justification"}` objects in the same order.
    pub fn from_files(inputs: &Path, texts: &Path) -> Result<Self> {
        let (values, n, width) = read_matrix(inputs, "input")?;
        let text = std::fs::read_to_string(texts).with_context(|| format!("reading {}", texts.display()))?;
        let samples: Vec<SampleText> =
            serde_json::from_str(&text).with_context(|| format!("parsing {}", texts.display()))?;
        if samples.len() != n {
            bail!("{} holds {} samples but {} has {n} input rows", texts.display(), samples.len(), inputs.display());
        }
        let texts_of =
            samples.iter().map(|s| ragdrive_memory::tfidf::sample_text(&s.action, &s.justification)).collect();
        Self::new(values, width, texts_of).with_context(|| format!("{}", inputs.display()))
    }
}
