//! Exact cosine top-k over a matrix of unit-norm embeddings (stored in any weight format; the
//! memory uses f32), chunked over the binding limit, for a batch of queries, with optional
//! excluded ids.

use anyhow::{bail, Result};

use super::matrix::Matrix;
use super::views::u32_of;
use crate::gpu::kernel::{kernel_params, Binding, Entry, Kernel, KernelParams};
use crate::gpu::shaders::{wgsl, WEIGHT_VARIANTS};
use crate::gpu::{GpuContext, Recorder};

kernel_params! {
    struct Params {
        rows: u32,
        dim: u32,
        w_stride: u32,
        k: u32,
        row_base: u32,
        rows_per_thread: u32,
        cand_offset: u32,
        cand_stride: u32,
        n_candidates: u32,
        n_exclude: u32,
        threads: u32,
        _pad0: u32,
    }
}

/// The two phases, one variant per storage format of the rows (`w`).
pub const TOPK: Kernel = Kernel {
    name: "topk",
    sources: &[wgsl!("topk.wgsl")],
    params: Params::LAYOUT,
    bindings: &[
        Binding::read("w", 1),
        Binding::read("queries", 2),
        Binding::read("exclude", 3),
        Binding::read_write("cand_score", 4),
        Binding::read_write("cand_index", 5),
    ],
    entries: &[
        // Extent [threads, queries]: 64 scanning invocations per workgroup, one query per row.
        Entry::planar("topk_candidates", [64, 1, 1], [64, 1], &["w", "queries", "exclude", "cand_score", "cand_index"]),
        // Extent [queries]: one workgroup per query.
        Entry::planar("topk_merge", [64, 1, 1], [1, 1], &["cand_score", "cand_index"]),
    ],
    variants: WEIGHT_VARIANTS,
};

/// Largest k the kernels support (their private lists hold 32 entries).
pub const MAX_K: usize = 32;
/// Rows one invocation scans in phase 1.
const ROWS_PER_THREAD: usize = 64;
/// Phase 2 has 64 invocations per query, each merging a strided share of the candidates.
const MERGE_THREADS: usize = 64;

/// One hit: row index in the matrix and cosine similarity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub index: usize,
    pub score: f32,
}

/// Returns, per query, the k rows of `db` with the highest dot product with the query
/// (rows and queries are expected unit-norm), best first, ties to the lower index.
/// `exclude[q]` lists row indices that query q must not return (e.g. its own entry).
pub fn topk(ctx: &GpuContext, db: &Matrix, queries: &[f32], k: usize, exclude: &[Vec<usize>]) -> Result<Vec<Vec<Hit>>> {
    let dim = db.cols;
    if !queries.len().is_multiple_of(dim) || queries.is_empty() {
        bail!("top-k: queries of {} values are not whole rows of {dim}", queries.len());
    }
    let n_queries = queries.len() / dim;
    if k == 0 || k > MAX_K {
        bail!("top-k: k must be 1..={MAX_K}, got {k}");
    }
    if n_queries > 65535 {
        bail!("top-k: at most 65535 queries per call");
    }
    if !exclude.is_empty() && exclude.len() != n_queries {
        bail!("top-k: {} exclusion lists for {n_queries} queries", exclude.len());
    }
    let n_exclude = exclude.iter().map(Vec::len).max().unwrap_or(0);
    let mut excl = vec![u32::MAX; (n_queries * n_exclude).max(1)];
    for (q, list) in exclude.iter().enumerate() {
        for (e, &id) in list.iter().enumerate() {
            excl[q * n_exclude + e] = u32_of(id, "excluded id")?;
        }
    }
    // Candidate layout per query: each chunk's threads * k lists, then k final slots.
    let threads: Vec<usize> = db.chunks.iter().map(|c| c.rows.div_ceil(ROWS_PER_THREAD)).collect();
    let n_candidates: usize = threads.iter().map(|t| t * k).sum::<usize>().max(MERGE_THREADS);
    let cand_stride = n_candidates + k;
    // Slots no list fills (fewer lists than merge threads) start as "no entry".
    let cand_score = ctx.upload(&vec![-3.4e38f32; n_queries * cand_stride])?;
    let cand_index = ctx.upload(&vec![u32::MAX; n_queries * cand_stride])?;
    let q_buf = ctx.upload(queries)?;
    let excl_buf = ctx.upload(&excl)?;
    let module = TOPK.variant(db.format.loader_name(db.storage()));
    let mut rec = Recorder::new(ctx);
    let mut cand_offset = 0;
    for (chunk, &t) in db.chunks.iter().zip(&threads) {
        let params = Params {
            rows: u32_of(chunk.rows, "rows")?,
            dim: u32_of(dim, "dim")?,
            w_stride: u32_of(db.stride, "stride")?,
            k: k as u32,
            row_base: u32_of(chunk.row0, "row base")?,
            rows_per_thread: ROWS_PER_THREAD as u32,
            cand_offset: u32_of(cand_offset, "offset")?,
            cand_stride: u32_of(cand_stride, "stride")?,
            n_candidates: u32_of(n_candidates, "candidates")?,
            n_exclude: n_exclude as u32,
            threads: u32_of(t, "threads")?,
            ..Default::default()
        };
        rec.dispatch_operands(
            module,
            "topk_candidates",
            &params,
            &[
                ("w", chunk.operand()),
                ("queries", (&q_buf).into()),
                ("exclude", (&excl_buf).into()),
                ("cand_score", (&cand_score).into()),
                ("cand_index", (&cand_index).into()),
            ],
            [t, n_queries],
        )?;
        cand_offset += t * k;
    }
    let params = Params {
        rows: 0,
        dim: dim as u32,
        w_stride: 0,
        k: k as u32,
        row_base: 0,
        rows_per_thread: 0,
        cand_offset: 0,
        cand_stride: cand_stride as u32,
        n_candidates: n_candidates as u32,
        n_exclude: 0,
        threads: 0,
        ..Default::default()
    };
    rec.dispatch(
        module,
        "topk_merge",
        &params,
        &[("cand_score", &cand_score), ("cand_index", &cand_index)],
        n_queries,
    )?;
    rec.submit()?;
    let mut out = Vec::with_capacity(n_queries);
    for q in 0..n_queries {
        let scores: Vec<f32> = ctx.read(&cand_score, q * cand_stride + n_candidates, k)?;
        let idx: Vec<u32> = ctx.read(&cand_index, q * cand_stride + n_candidates, k)?;
        out.push(
            idx.iter()
                .zip(&scores)
                .filter(|(i, _)| **i != u32::MAX)
                .map(|(i, s)| Hit { index: *i as usize, score: *s })
                .collect(),
        );
    }
    Ok(out)
}
