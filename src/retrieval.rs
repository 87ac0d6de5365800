//! Retrieval for RA-ICL (issue 5, REFERENCE.md sections 1, 3 and 4): from a clip to its
//! retrieval key, and from a key to the most similar entries of a memory database, on
//! the GPU.
//!
//! The data path of one query:
//! 1. the tower's `VisionConfig::preprocess` -> `ragdrive_data::frames::load_clip`;
//! 2. [`pooled_embeddings`] (the tower's `pooled` output: `post_layernorm` of each frame's
//!    CLS after the last layer, averaged over the clip's frames; several clips per forward);
//! 3. [`retrieval_input`]: pooled video embedding ++ the 28 signal values (speed x7,
//!    curvature x7, acceleration x7, course x7) -- what a memory entry stores as its
//!    `retrieval_input`;
//! 4. [`MemoryIndex::query_keys`]: the key the index compares -- the retriever's unit
//!    embedding ([`RetrievalKey::Hybrid`]) or the L2-normalised video part alone
//!    ([`RetrievalKey::Video`], the paper's visual-only ablation);
//! 5. [`MemoryIndex::search`]: exact cosine top-k on the GPU, ties to the lower index,
//!    given entries excluded (a query's own entry).
//!
//! Choice (REFERENCE.md section 4 leaves it open): the video half of the key is the
//! tower's pooled output, computed from the clip's *unrounded* preprocessed frames (the
//! same values `probe vision --frames` feeds the tower), so a clip that is in the memory
//! and is encoded again from its source files gets its stored key back.
//!
//! Fingerprints ([`model_fingerprint`], [`retriever_fingerprint`]) are what a memory's
//! header records as `model_fingerprint` / `retriever_fingerprint`: a 64-bit FNV-1a hash
//! over the weight and config files' names, sizes and contents (whole files up to
//! 64 MiB; larger files by their first MiB, 64 windows of 64 KiB spread evenly and their
//! last 64 KiB), formatted `v1-<16 hex digits>`. Retraining or re-exporting weights
//! changes them; moving or copying a directory does not.

use std::fmt;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use ragdrive_data::frames::PreprocessedClip;
use ragdrive_data::signals::{Signals, KEY_LEN};
use ragdrive_memory::search::Hit;
use ragdrive_memory::Memory;

use crate::gpu::{GpuContext, WeightFormat};
use crate::kernels::topk::{topk, MAX_K};
use crate::kernels::Matrix;
use crate::models::retriever::Retriever;
use crate::models::vision::{Layout, VisionModel, VisionTower};

/// Values of the signal half of a retrieval input (4 series x 7 observed values).
pub const SIGNAL_KEY_LEN: usize = KEY_LEN;

/// Queries per top-k dispatch (the kernel's grid limit).
const QUERIES_PER_CALL: usize = 65535;

/// Most clips [`pooled_embeddings`] puts into one tower forward by default.
pub const DEFAULT_CLIPS_PER_FORWARD: usize = 8;

/// Errors unless the tower takes RGB frames (what the preprocessing produces).
pub fn check_rgb_tower(tower: &VisionTower) -> Result<()> {
    if tower.cfg.num_channels != 3 {
        bail!("frame preprocessing gives RGB, but the tower expects {} channels", tower.cfg.num_channels);
    }
    Ok(())
}

/// The retriever's input row for one clip: the pooled video embedding, then the 28 key
/// values of REFERENCE.md section 3 (speed x7, curvature x7, acceleration x7, course x7).
pub fn retrieval_input(pooled: &[f32], signals: &Signals) -> Vec<f32> {
    let mut row = Vec::with_capacity(pooled.len() + SIGNAL_KEY_LEN);
    row.extend_from_slice(pooled);
    row.extend_from_slice(&signals.key28());
    row
}

/// A manifest's signals in the memory's storage type (all 8 values of each series).
pub fn memory_signals(signals: &Signals) -> ragdrive_memory::Signals {
    ragdrive_memory::Signals {
        speed: signals.speed,
        curvature: signals.curvature,
        acceleration: signals.acceleration,
        course: signals.course,
    }
}

/// Clips one tower forward takes: `limit` (default [`DEFAULT_CLIPS_PER_FORWARD`]), fewer
/// when the largest activation buffer of that many clips (the MLP hidden
/// [frames x tokens, intermediate]) would exceed the adapter's binding limit.
pub fn clips_per_forward(ctx: &GpuContext, tower: &VisionTower, limit: Option<usize>) -> usize {
    let cfg = &tower.cfg;
    let frames = cfg.frames_per_video();
    let widest = cfg.intermediate_size.max(cfg.hidden_size).max(cfg.num_channels * cfg.patch_size * cfg.patch_size);
    let per_clip = (frames * cfg.tokens() * widest * 4) as u64;
    let fit = (ctx.max_binding_bytes() / per_clip.max(1)) as usize;
    limit.unwrap_or(DEFAULT_CLIPS_PER_FORWARD).clamp(1, fit.max(1))
}

/// Pooled video embeddings [clips.len(), width] of preprocessed clips (all with the
/// tower's frame count), `per_forward` clips per tower forward.
pub fn pooled_embeddings(
    ctx: &GpuContext,
    tower: &VisionTower,
    clips: &[&PreprocessedClip],
    per_forward: usize,
) -> Result<Vec<f32>> {
    check_rgb_tower(tower)?;
    let width = tower.cfg.hidden_size;
    let mut out = Vec::with_capacity(clips.len() * width);
    for batch in clips.chunks(per_forward.max(1)) {
        let frames = batch[0].num_frames();
        if let Some(bad) = batch.iter().find(|c| c.num_frames() != frames || c.size() != tower.cfg.image_size) {
            bail!(
                "clip of {} frames of {} px given to a tower batch of {frames} frames of {} px",
                bad.num_frames(),
                bad.size(),
                tower.cfg.image_size
            );
        }
        let mut pixels = Vec::with_capacity(batch.len() * frames * 3 * tower.cfg.image_size * tower.cfg.image_size);
        for clip in batch {
            pixels.extend(clip.normalised());
        }
        let output = tower.forward_clips(ctx, &pixels, batch.len(), frames)?;
        out.extend_from_slice(&output.pooled);
    }
    Ok(out)
}

/// Which key retrieval compares (`--key`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum, serde::Serialize)]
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
            bail!("{what}: row {r} has L2 norm {norm}; it cannot be compared by cosine");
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

fn video_dim_of(retrieval_input_dim: usize) -> Result<usize> {
    if retrieval_input_dim <= SIGNAL_KEY_LEN {
        bail!("retrieval inputs of {retrieval_input_dim} values have no video part (the last {SIGNAL_KEY_LEN} are signals)");
    }
    Ok(retrieval_input_dim - SIGNAL_KEY_LEN)
}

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
    /// The hybrid embeddings of `memory` (RAG-Driver's retrieval).
    pub fn hybrid(ctx: &GpuContext, memory: &Memory) -> Result<Self> {
        Self::new(ctx, memory, RetrievalKey::Hybrid)
    }

    /// Cosine over the raw pooled-video part of each entry's stored retrieval input.
    pub fn video_only(ctx: &GpuContext, memory: &Memory) -> Result<Self> {
        Self::new(ctx, memory, RetrievalKey::Video)
    }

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

    pub fn key(&self) -> RetrievalKey {
        self.key
    }

    /// Entries in the index.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Width of a key row.
    pub fn dim(&self) -> usize {
        self.dim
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
        let mut out = Vec::with_capacity(n_queries);
        for (c, chunk) in queries.chunks(QUERIES_PER_CALL * self.dim).enumerate() {
            let first = c * QUERIES_PER_CALL;
            let rows = chunk.len() / self.dim;
            let excl = if exclude.is_empty() { &[][..] } else { &exclude[first..first + rows] };
            for hits in topk(ctx, &self.matrix, chunk, k, excl)? {
                out.push(hits.into_iter().map(|h| Hit { index: h.index, score: h.score }).collect());
            }
        }
        Ok(out)
    }
}

/// Fingerprint of the video tower + projector of a model directory opened as `model`:
/// `config.json`, the safetensors files and their index, and for an original
/// Video-LLaVA directory the same files of its tower directory (see the module doc).
pub fn model_fingerprint(model: &VisionModel, dir: &Path) -> Result<String> {
    let mut files = weight_files(dir)?;
    if let Layout::OriginalVideoLlava { tower_dir } = &model.layout {
        files.extend(weight_files(tower_dir)?);
    }
    files_fingerprint(&files)
}

/// Fingerprint of a retriever directory (`retriever.json`, `retriever.safetensors`).
pub fn retriever_fingerprint(dir: &Path) -> Result<String> {
    use crate::models::retriever::{CONFIG_FILE, WEIGHTS_FILE};
    files_fingerprint(&[dir.join(CONFIG_FILE), dir.join(WEIGHTS_FILE)])
}

/// `config.json`, `*.safetensors` and `model.safetensors.index.json` of `dir`, by name.
fn weight_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading directory {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.is_file()
                && p.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                    n == "config.json" || n == "model.safetensors.index.json" || n.ends_with(".safetensors")
                })
        })
        .collect();
    files.sort();
    Ok(files)
}

const FULL_HASH_LIMIT: u64 = 64 << 20;
const HEAD_BYTES: u64 = 1 << 20;
const WINDOW_BYTES: u64 = 64 << 10;
const WINDOWS: u64 = 64;

/// The fingerprint of `files` (in the given order; see the module doc).
pub fn files_fingerprint(files: &[PathBuf]) -> Result<String> {
    use std::io::{Read, Seek, SeekFrom};
    let mut h = Fnv64::new();
    for path in files {
        let mut file = std::fs::File::open(path).with_context(|| format!("fingerprinting {}", path.display()))?;
        let len = file.metadata().with_context(|| format!("fingerprinting {}", path.display()))?.len();
        h.update(path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default().as_bytes());
        h.update(&len.to_le_bytes());
        let mut read_at = |offset: u64, count: u64, h: &mut Fnv64| -> Result<()> {
            let mut buf = vec![0u8; count as usize];
            file.seek(SeekFrom::Start(offset))?;
            file.read_exact(&mut buf).with_context(|| format!("reading {}", path.display()))?;
            h.update(&buf);
            Ok(())
        };
        if len <= FULL_HASH_LIMIT {
            read_at(0, len, &mut h)?;
        } else {
            read_at(0, HEAD_BYTES, &mut h)?;
            let span = len - WINDOW_BYTES;
            for w in 0..WINDOWS {
                read_at(HEAD_BYTES.max(span / WINDOWS * w), WINDOW_BYTES, &mut h)?;
            }
            read_at(span, WINDOW_BYTES, &mut h)?;
        }
    }
    Ok(format!("v1-{:016x}", h.0))
}

struct Fnv64(u64);

impl Fnv64 {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }

    fn update(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn retrieval_input_is_pooled_then_key28() {
        let signals = Signals {
            speed: [1., 2., 3., 4., 5., 6., 7., 8.],
            curvature: [0.1; 8],
            acceleration: [-1.; 8],
            course: [0., 1., 2., 3., 4., 5., 6., 99.],
        };
        let row = retrieval_input(&[0.5, -0.5], &signals);
        assert_eq!(row.len(), 2 + 28);
        assert_eq!(&row[..2], &[0.5, -0.5]);
        assert_eq!(&row[2..9], &[1., 2., 3., 4., 5., 6., 7.]);
        assert_eq!(row[9], 0.1);
        assert_eq!(row[16], -1.);
        assert_eq!(&row[23..], &[0., 1., 2., 3., 4., 5., 6.]);
    }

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
