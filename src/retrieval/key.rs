//! What retrieval compares: the hybrid embedding or the video part alone, as unit rows.

use std::fmt;

use anyhow::{bail, Result};
use ragdrive_memory::Memory;

use super::input::SIGNAL_KEY_LEN;

/// Which key retrieval compares (`--key`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RetrievalKey {
    /// The retriever's hybrid embedding of video and signals (RAG-Driver).
    #[default]
    Hybrid,
    /// Cosine over the pooled video embedding alone (the paper's visual-only ablation).
    Video,
}

impl fmt::Display for RetrievalKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            RetrievalKey::Hybrid => "hybrid",
            RetrievalKey::Video => "video",
        })
    }
}

/// Scales each row of `rows` ([n, dim]) to unit L2 norm (in f64); a zero or non-finite
/// row is an error naming `what` and the row.
pub fn normalise_rows(rows: &mut [f32], dim: usize, what: &str) -> Result<()> {
    if dim == 0 || !rows.len().is_multiple_of(dim) {
        bail!("{what}: {} values are not whole rows of {dim}", rows.len());
    }
    for (r, row) in rows.chunks_exact_mut(dim).enumerate() {
        let norm = row.iter().map(|&v| v as f64 * v as f64).sum::<f64>().sqrt();
        if !(norm.is_finite() && norm > 0.0) {
            bail!("row {r} of {what} has L2 norm {norm}; it cannot be compared by cosine");
        }
        row.iter_mut().for_each(|v| *v = (*v as f64 / norm) as f32);
    }
    Ok(())
}

/// The memory's key rows for `key`, [len, dim], unit norm: the stored hybrid embeddings,
/// or the normalised video part (the first `retrieval_input_dim - 28` values) of each
/// stored retrieval input.
pub fn key_rows(memory: &Memory, key: RetrievalKey) -> Result<(Vec<f32>, usize)> {
    let header = memory.header();
    match key {
        RetrievalKey::Hybrid => {
            let dim = header.embedding_dim as usize;
            let mut rows = memory.embeddings().to_vec();
            normalise_rows(&mut rows, dim, "memory embeddings")?;
            Ok((rows, dim))
        }
        RetrievalKey::Video => {
            let width = header.retrieval_input_dim as usize;
            let video = video_dim_of(width)?;
            let mut rows = Vec::with_capacity(memory.len() * video);
            for input in memory.retrieval_inputs().chunks_exact(width) {
                rows.extend_from_slice(&input[..video]);
            }
            normalise_rows(&mut rows, video, "video parts of the memory's retrieval inputs")?;
            Ok((rows, video))
        }
    }
}

pub(super) fn video_dim_of(retrieval_input_dim: usize) -> Result<usize> {
    if retrieval_input_dim <= SIGNAL_KEY_LEN {
        bail!("retrieval inputs of {retrieval_input_dim} values have no video part (the last {SIGNAL_KEY_LEN} are signals)");
    }
    Ok(retrieval_input_dim - SIGNAL_KEY_LEN)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalise_rows_rejects_zero_rows() {
        let mut rows = vec![3.0, 4.0, 0.0, 0.0];
        let err = normalise_rows(&mut rows, 2, "x").unwrap_err();
        assert!(err.to_string().contains("row 1"), "{err}");
        let mut rows = vec![3.0, 4.0];
        normalise_rows(&mut rows, 2, "x").unwrap();
        assert!((rows[0] - 0.6).abs() < 1e-7 && (rows[1] - 0.8).abs() < 1e-7);
    }
}
