//! A memory's keys resident on the GPU, searched by exact cosine top-k.

use anyhow::{bail, Context, Result};
use ragdrive_memory::search::Hit;
use ragdrive_memory::Memory;

use super::key::{key_rows, normalise_rows, video_dim_of, RetrievalKey};
use crate::gpu::{GpuContext, WeightFormat};
use crate::kernels::topk::{topk, MAX_K};
use crate::kernels::Matrix;
use crate::models::retriever::Retriever;

/// Queries per top-k dispatch (the kernel's grid limit).
const QUERIES_PER_CALL: usize = 65535;

/// A memory's keys resident on the GPU (uploaded once), searched by exact cosine top-k.
pub struct MemoryIndex {
    key: RetrievalKey,
    matrix: Matrix,
    len: usize,
    dim: usize,
    /// Width of a retrieval input (video + 28).
    input_dim: usize,
}

impl MemoryIndex {
    pub fn new(ctx: &GpuContext, memory: &Memory, key: RetrievalKey) -> Result<Self> {
        if memory.is_empty() {
            bail!("memory {} has no entries to search", memory.dir().display());
        }
        let (rows, dim) = key_rows(memory, key)?;
        Self::from_rows(ctx, key, &rows, dim, memory.header().retrieval_input_dim as usize)
    }

    /// An index over given unit rows [n, dim] (e.g. from [`key_rows`]); `input_dim` is the
    /// width of the retrieval inputs [`MemoryIndex::query_keys`] accepts.
    pub fn from_rows(ctx: &GpuContext, key: RetrievalKey, rows: &[f32], dim: usize, input_dim: usize) -> Result<Self> {
        if dim == 0 || rows.is_empty() || !rows.len().is_multiple_of(dim) {
            bail!("memory index: {} values are not whole rows of {dim}", rows.len());
        }
        let len = rows.len() / dim;
        let matrix = Matrix::upload(ctx, rows, len, dim, WeightFormat::F32)?;
        Ok(Self { key, matrix, len, dim, input_dim })
    }

    /// Query keys for retrieval inputs [n, video_dim + 28] (from [`retrieval_input`]):
    /// the retriever's embeddings for a hybrid index (`retriever` required, with the
    /// memory's widths), the normalised video parts for a video index (`retriever`
    /// unused).
    pub fn query_keys(&self, ctx: &GpuContext, retriever: Option<&Retriever>, inputs: &[f32]) -> Result<Vec<f32>> {
        if inputs.is_empty() || !inputs.len().is_multiple_of(self.input_dim) {
            bail!("retrieval inputs of {} values are not whole rows of the memory's {}", inputs.len(), self.input_dim);
        }
        let n = inputs.len() / self.input_dim;
        match self.key {
            RetrievalKey::Hybrid => {
                let retriever = retriever.context("hybrid retrieval needs the retriever to embed the query")?;
                if retriever.config.input_dim() != self.input_dim || retriever.config.output_dim() != self.dim {
                    bail!(
                        "the retriever maps {} -> {} values, the memory holds {}-value inputs and {}-value embeddings",
                        retriever.config.input_dim(),
                        retriever.config.output_dim(),
                        self.input_dim,
                        self.dim
                    );
                }
                retriever.embed(ctx, inputs, n)
            }
            RetrievalKey::Video => {
                let video = video_dim_of(self.input_dim)?;
                let mut rows = Vec::with_capacity(n * video);
                for row in inputs.chunks_exact(self.input_dim) {
                    rows.extend_from_slice(&row[..video]);
                }
                normalise_rows(&mut rows, video, "query video embedding")?;
                Ok(rows)
            }
        }
    }

    /// The `k` entries most similar to one query key (`dim` values, normalised here),
    /// best first, ties to the lower index, never an entry of `exclude`. Fewer than `k`
    /// hits when the index has fewer entries left.
    pub fn search(&self, ctx: &GpuContext, queries: &[f32], k: usize, exclude: &[usize]) -> Result<Vec<Hit>> {
        if queries.len() != self.dim {
            bail!(
                "search takes one query of {} values, got {} (use search_batch for several)",
                self.dim,
                queries.len()
            );
        }
        let excl = if exclude.is_empty() { Vec::new() } else { vec![exclude.to_vec()] };
        Ok(self.search_batch(ctx, queries, k, &excl)?.pop().expect("one query, one list"))
    }

    /// [`MemoryIndex::search`] for several queries ([q, dim]); `exclude` is empty or one
    /// list per query.
    pub fn search_batch(
        &self,
        ctx: &GpuContext,
        queries: &[f32],
        k: usize,
        exclude: &[Vec<usize>],
    ) -> Result<Vec<Vec<Hit>>> {
        if k == 0 || k > MAX_K {
            bail!("k must be in 1..={MAX_K}, got {k}");
        }
        let mut queries = queries.to_vec();
        normalise_rows(&mut queries, self.dim, "query")?;
        let n_queries = queries.len() / self.dim;
        if !exclude.is_empty() && exclude.len() != n_queries {
            bail!("{} exclusion lists for {n_queries} queries", exclude.len());
        }
        if let Some(&bad) = exclude.iter().flatten().find(|&&i| i >= self.len) {
            bail!("excluded entry {bad} is out of range (the index holds {})", self.len);
        }
        exact_topk(ctx, &self.matrix, &queries, k, exclude)
    }
}

/// Exact cosine top-k of unit query rows ([q, matrix.cols]) against the unit rows of
/// `matrix`, as many top-k dispatches as the kernel's grid limit needs; `exclude` is empty
/// or one list of excluded rows per query.
pub fn exact_topk(
    ctx: &GpuContext,
    matrix: &Matrix,
    queries: &[f32],
    k: usize,
    exclude: &[Vec<usize>],
) -> Result<Vec<Vec<Hit>>> {
    let dim = matrix.cols;
    let mut out = Vec::with_capacity(queries.len() / dim.max(1));
    for (c, chunk) in queries.chunks(QUERIES_PER_CALL * dim).enumerate() {
        let first = c * QUERIES_PER_CALL;
        let rows = chunk.len() / dim;
        let excl = if exclude.is_empty() { &[][..] } else { &exclude[first..first + rows] };
        for hits in topk(ctx, matrix, chunk, k, excl)? {
            out.push(hits.into_iter().map(|h| Hit { index: h.index, score: h.score }).collect());
        }
    }
    Ok(out)
}
