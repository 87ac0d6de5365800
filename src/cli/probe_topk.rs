//! `ragdrive probe topk`: exact cosine top-k of query rows against a matrix of rows, on
//! the GPU (`ragdrive::kernels::topk`).

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use serde::Serialize;

use crate::gpu::{GpuContext, WeightFormat};
use crate::kernels::topk::{topk, MAX_K};
use crate::kernels::Matrix;
use crate::weights::WeightStore;

/// Queries per top-k call (the kernel's grid limit).
const QUERIES_PER_CALL: usize = 65535;

/// How the database rows are stored on the GPU.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Storage {
    F32,
    F16,
}

/// `ragdrive probe topk --db DB.safetensors --queries Q.safetensors -k K [--out OUT.json]`.
#[derive(Args, Debug)]
pub struct ProbeTopkArgs {
    /// safetensors file with tensor `db` [N, D] (f32, f16 or bf16).
    #[arg(long)]
    pub db: PathBuf,
    /// safetensors file with tensor `queries` [Q, D].
    #[arg(long)]
    pub queries: PathBuf,
    /// Hits per query (1..=32).
    #[arg(short = 'k', long = "k")]
    pub k: usize,
    /// Storage of the database rows on the GPU.
    #[arg(long, value_enum, default_value_t = Storage::F32)]
    pub storage: Storage,
    /// Write the JSON here (atomically) instead of printing it.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Per query, best first: row indices and cosine similarities.
#[derive(Debug, Serialize, PartialEq)]
pub struct TopkResult {
    pub index: Vec<Vec<usize>>,
    pub score: Vec<Vec<f32>>,
}

/// Reads the 2-D tensor `name` and scales every row to unit L2 norm (in f64); a zero or
/// non-finite row is an error naming it.
pub fn read_unit_rows(path: &std::path::Path, name: &str) -> Result<(Vec<f32>, usize, usize)> {
    let store = WeightStore::open_files(&[path.to_path_buf()])?;
    let shape = store.shape(name).with_context(|| format!("{}: no tensor `{name}`", path.display()))?;
    let [rows, cols] = shape[..] else {
        bail!("{}: tensor `{name}` has shape {shape:?}, expected [rows, dim]", path.display());
    };
    if rows == 0 || cols == 0 {
        bail!("{}: tensor `{name}` is empty ({rows} x {cols})", path.display());
    }
    let mut data = store.f32(name, &shape)?;
    for (r, row) in data.chunks_exact_mut(cols).enumerate() {
        let norm = row.iter().map(|&v| v as f64 * v as f64).sum::<f64>().sqrt();
        if !(norm.is_finite() && norm > 0.0) {
            bail!("{}: row {r} of `{name}` has norm {norm}; rows must be non-zero and finite", path.display());
        }
        row.iter_mut().for_each(|v| *v = (*v as f64 / norm) as f32);
    }
    Ok((data, rows, cols))
}

/// Top-k of every query row against the database rows.
pub fn probe(ctx: &GpuContext, args: &ProbeTopkArgs) -> Result<TopkResult> {
    let (db, n, dim) = read_unit_rows(&args.db, "db")?;
    let (queries, _, q_dim) = read_unit_rows(&args.queries, "queries")?;
    if q_dim != dim {
        bail!("queries have {q_dim} columns, db rows have {dim}");
    }
    if args.k == 0 || args.k > MAX_K.min(n) {
        bail!("-k must be in 1..={} (at most {MAX_K} and the {n} db rows), got {}", MAX_K.min(n), args.k);
    }
    let format = match args.storage {
        Storage::F32 => WeightFormat::F32,
        Storage::F16 => WeightFormat::F16,
    };
    let matrix = Matrix::upload(ctx, &db, n, dim, format)?;
    drop(db);
    let mut result = TopkResult { index: Vec::new(), score: Vec::new() };
    for chunk in queries.chunks(QUERIES_PER_CALL * dim) {
        for hits in topk(ctx, &matrix, chunk, args.k, &[])? {
            result.index.push(hits.iter().map(|h| h.index).collect());
            result.score.push(hits.iter().map(|h| h.score).collect());
        }
    }
    Ok(result)
}

pub fn run(args: &ProbeTopkArgs, adapter: Option<&str>) -> Result<()> {
    let ctx = GpuContext::new(adapter)?;
    let result = probe(&ctx, args)?;
    let json = serde_json::to_string(&result).context("serialising the top-k result")?;
    match &args.out {
        Some(path) => crate::io::write_atomic(path, format!("{json}\n").as_bytes()),
        None => {
            println!("{json}");
            Ok(())
        }
    }
}
