//! The memory database driven by the engine: build, add, search and re-embed
//! (`ragdrive memory build | add | search | reembed`).
//!
//! - [`build`]: every clip of a manifest of explained clips (each needs `action` and
//!   `justification`; a clip without is an error naming its line) is preprocessed for the
//!   model's tower, encoded (several clips per forward), turned into its retrieval input
//!   (pooled video ++ 28 signal values) and embedded by the retriever; the entries (with
//!   their preprocessed u8 frames) are streamed into one atomic commit. The header records
//!   the model's and the retriever's fingerprints, sources.json the directories and the
//!   tower's weight format.
//! - [`add`]: the same pipeline on an existing memory, with its model, tower format and
//!   retriever ([`MemorySources`]); ids already in the memory are refused (before anything
//!   is encoded) unless replacing.
//! - [`search`]: an entry's stored key (that entry excluded), or a clip encoded as the
//!   memory's entries were (nothing excluded, so a clip that is in the memory finds itself
//!   first with score ~1).
//! - [`reembed`]: every embedding recomputed from the stored retrieval inputs with a
//!   (retrained) retriever, atomically.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{bail, Context, Result};
use ragdrive_data::frames::PreprocessConfig;
use ragdrive_data::manifest::{read_clip_file, Clip, ClipSource};
use ragdrive_memory::search::Hit;
use ragdrive_memory::{AppendSummary, DuplicatePolicy, Frames, Memory, MemoryEntry, MemoryHeader};

use super::encoder::{forward_notes, ClipEncoder, EncoderOptions};
use super::manifest::ManifestClips;
use super::sources::{absolute, MemorySources, Sources};
use crate::gpu::{GpuContext, WeightFormat};
use crate::models::fingerprint::retriever_fingerprint;
use crate::models::retriever::Retriever;
use crate::progress::Progress;
use crate::retrieval::{MemoryIndex, RetrievalKey, SIGNAL_KEY_LEN};

/// What [`build`] makes.
#[derive(Debug, Clone)]
pub struct BuildOptions {
    pub model: PathBuf,
    pub retriever: PathBuf,
    /// Manifest of explained clips.
    pub data: PathBuf,
    /// The memory directory to create (missing or empty).
    pub out: PathBuf,
    pub encoder: EncoderOptions,
}

/// What [`build`] did.
#[derive(Debug, Clone)]
pub struct Built {
    pub entries: usize,
    pub per_forward: usize,
    pub preprocess: PreprocessConfig,
    pub embedding_dim: usize,
    pub weights: WeightFormat,
}

/// Builds a new memory; a directory this build created is removed again on failure.
pub fn build(ctx: &GpuContext, options: &BuildOptions, progress: &dyn Progress) -> Result<Built> {
    let m = ManifestClips::read_explained(&options.data)?;
    let encoder = ClipEncoder::open(ctx, &options.model, &options.encoder)?;
    let retriever = Retriever::load(ctx, &options.retriever)
        .with_context(|| format!("loading retriever {}", options.retriever.display()))?;
    check_widths(&encoder, &retriever, &options.retriever)?;
    let header = MemoryHeader {
        embedding_dim: retriever.config.output_dim() as u32,
        retrieval_input_dim: retriever.config.input_dim() as u32,
        retriever_fingerprint: retriever_fingerprint(&options.retriever)?,
        model_fingerprint: encoder.fingerprint()?,
        frames: encoder.geometry(),
    };
    let existed = options.out.exists();
    let result = (|| -> Result<AppendSummary> {
        let mut memory = Memory::create(&options.out, header)?;
        let summary =
            append_clips(ctx, &mut memory, &encoder, &retriever, &m, (DuplicatePolicy::Refuse, None), progress)?;
        Sources {
            model: absolute(&options.model),
            video_tower: encoder.video_tower.as_deref().map(absolute),
            retriever: absolute(&options.retriever),
            weights: encoder.weights,
        }
        .write(&options.out)?;
        Ok(summary)
    })();
    match result {
        Ok(summary) => Ok(Built {
            entries: summary.added,
            per_forward: encoder.per_forward,
            preprocess: encoder.preprocess.clone(),
            embedding_dim: retriever.config.output_dim(),
            weights: encoder.weights,
        }),
        Err(e) => {
            if !existed {
                // Nothing of value is lost: the directory did not exist before this build.
                let _ = std::fs::remove_dir_all(&options.out);
            }
            Err(e)
        }
    }
}

/// What [`add`] adds to a memory.
#[derive(Debug, Clone)]
pub struct AddOptions {
    /// Manifest of explained clips.
    pub data: PathBuf,
    /// Replace entries whose id is already in the memory (else refuse them).
    pub replace: bool,
    pub sources: MemorySources,
    pub clips_per_forward: Option<usize>,
    /// Wait up to this long for another writer's lock instead of failing at once.
    pub wait: Option<Duration>,
}

/// Adds the clips of a manifest to `memory`, encoded as its entries were; sources.json then
/// names the directories used.
pub fn add(
    ctx: &GpuContext,
    memory: &mut Memory,
    options: &AddOptions,
    progress: &dyn Progress,
) -> Result<AppendSummary> {
    let m = ManifestClips::read_explained(&options.data)?;
    let policy = if options.replace { DuplicatePolicy::Replace } else { DuplicatePolicy::Refuse };
    if policy == DuplicatePolicy::Refuse {
        for (i, clip) in m.clips.iter().enumerate() {
            if let Some(existing) = memory.find_id(&clip.id) {
                bail!(
                    "{}: field `id`: {:?} is already in memory {} (entry {existing}); pass --replace to replace it",
                    m.at(i),
                    clip.id,
                    memory.dir().display()
                );
            }
        }
    }
    let encoder = options.sources.encoder(ctx, memory, options.clips_per_forward)?;
    let retriever_dir = options.sources.retriever_dir(memory.dir())?;
    let retriever = options.sources.retriever(ctx, memory)?;
    let summary = append_clips(ctx, memory, &encoder, &retriever, &m, (policy, options.wait), progress)?;
    Sources {
        model: absolute(&encoder.model_dir),
        video_tower: encoder.video_tower.as_deref().map(absolute),
        retriever: absolute(&retriever_dir),
        weights: encoder.weights,
    }
    .write(memory.dir())?;
    Ok(summary)
}

/// What [`search`] looks for.
#[derive(Debug, Clone)]
pub enum SearchQuery {
    /// An entry's stored key; that entry is excluded from the hits.
    Id(String),
    /// A clip file (one manifest line), encoded as the memory's entries were.
    Clip(PathBuf),
}

#[derive(Debug, Clone)]
pub struct SearchOptions {
    pub query: SearchQuery,
    pub k: usize,
    pub key: RetrievalKey,
    /// For a clip query: the model and (hybrid key) the retriever.
    pub sources: MemorySources,
    pub clips_per_forward: Option<usize>,
}

/// The `k` entries of `memory` most similar to the query, best first.
pub fn search(ctx: &GpuContext, memory: &Memory, options: &SearchOptions) -> Result<Vec<Hit>> {
    let index = MemoryIndex::new(ctx, memory, options.key)?;
    match &options.query {
        SearchQuery::Id(id) => {
            let i =
                memory.find_id(id).with_context(|| format!("no entry with id {id:?} in {}", memory.dir().display()))?;
            let query = match options.key {
                RetrievalKey::Hybrid => memory.embedding(i).to_vec(),
                RetrievalKey::Video => {
                    let input = memory.retrieval_input(i);
                    input[..input.len() - SIGNAL_KEY_LEN].to_vec()
                }
            };
            index.search(ctx, &query, options.k, &[i])
        }
        SearchQuery::Clip(path) => {
            let clip = read_clip_file(path)?;
            let encoder = options.sources.encoder(ctx, memory, options.clips_per_forward)?;
            let retriever = match options.key {
                RetrievalKey::Hybrid => Some(options.sources.retriever(ctx, memory)?),
                RetrievalKey::Video => None,
            };
            let pre = encoder.preprocess(&[&clip], |_| path.display().to_string())?;
            let input = encoder.retrieval_inputs(ctx, &pre, &[&clip])?;
            let query = index.query_keys(ctx, retriever.as_ref(), &input)?;
            index.search(ctx, &query, options.k, &[])
        }
    }
}

/// What [`reembed`] did.
#[derive(Debug, Clone)]
pub struct Reembedded {
    pub entries: usize,
    pub embedding_dim: usize,
    /// Embedding files that were damaged or missing and are now rebuilt.
    pub rebuilt: usize,
}

/// Re-embeds every entry of the memory in `memory_dir` with the retriever in
/// `retriever_dir` (atomic; the memory's sources.json then names that retriever).
pub fn reembed(
    ctx: &GpuContext,
    memory_dir: &Path,
    retriever_dir: &Path,
    progress: &dyn Progress,
) -> Result<Reembedded> {
    // Embeddings are derived data: a damaged or missing embedding file is rebuilt here.
    let memory = Memory::open_for_reembed(memory_dir)?;
    let retriever = Retriever::load(ctx, retriever_dir)
        .with_context(|| format!("loading retriever {}", retriever_dir.display()))?;
    let width = memory.header().retrieval_input_dim as usize;
    if retriever.config.input_dim() != width {
        bail!(
            "retriever {} takes {} values, the memory's retrieval inputs have {width}",
            retriever_dir.display(),
            retriever.config.input_dim()
        );
    }
    let n = memory.len();
    let d = retriever.config.output_dim();
    /// Rows per retriever call.
    const ROWS: usize = 4096;
    progress.start("embedding", n as u64);
    let rows = (|| {
        let mut rows = Vec::with_capacity(n * d);
        for chunk in memory.retrieval_inputs().chunks(ROWS * width) {
            rows.extend(retriever.embed(ctx, chunk, chunk.len() / width)?);
            progress.advance((chunk.len() / width) as u64, "");
        }
        anyhow::Ok(rows)
    })();
    progress.finish();
    let rows = rows?;
    let fp = retriever_fingerprint(retriever_dir)?;
    let rebuilt = memory.damaged_embedding_files().len();
    memory.replace_embeddings(d as u32, &rows, &fp, &ragdrive_core::progress::Silent)?;
    if let Some(mut sources) = Sources::read(memory_dir)? {
        sources.retriever = absolute(retriever_dir);
        sources.write(memory_dir)?;
    }
    Ok(Reembedded { entries: n, embedding_dim: d, rebuilt })
}

fn check_widths(encoder: &ClipEncoder, retriever: &Retriever, retriever_dir: &Path) -> Result<()> {
    let c = &retriever.config;
    if c.video_dim != encoder.video_dim() || c.signal_dim != SIGNAL_KEY_LEN {
        bail!(
            "retriever {} takes video_dim {} + signal_dim {}, but the tower of {} gives {}-value pooled embeddings and the key has {SIGNAL_KEY_LEN} signal values",
            retriever_dir.display(),
            c.video_dim,
            c.signal_dim,
            encoder.model_dir.display(),
            encoder.video_dim()
        );
    }
    Ok(())
}

/// How a memory entry names where its clip came from.
fn source_text(source: &ClipSource) -> String {
    match source {
        ClipSource::Video { path, start, end } => match (start, end) {
            (None, None) => path.display().to_string(),
            _ => format!(
                "{} [{}-{}]",
                path.display(),
                start.map_or(String::new(), |s| s.to_string()),
                end.map_or(String::new(), |e| e.to_string())
            ),
        },
        ClipSource::FrameDir(dir) => dir.display().to_string(),
        ClipSource::FrameFiles(files) => match files.first() {
            Some(first) => format!("{} (+{} frames)", first.display(), files.len() - 1),
            None => String::new(),
        },
    }
}

/// Encodes and embeds every clip of `m` and appends them to `memory` in one commit.
fn append_clips(
    ctx: &GpuContext,
    memory: &mut Memory,
    encoder: &ClipEncoder,
    retriever: &Retriever,
    m: &ManifestClips,
    (policy, wait): (DuplicatePolicy, Option<Duration>),
    progress: &dyn Progress,
) -> Result<AppendSummary> {
    progress.start("encoding clips", m.clips.len() as u64);
    let result = (|| {
        let mut appender = match wait {
            Some(timeout) => memory.begin_append_waiting(policy, timeout)?,
            None => memory.begin_append(policy)?,
        };
        for (b, batch) in m.clips.chunks(encoder.per_forward).enumerate() {
            let first = b * encoder.per_forward;
            let refs: Vec<&Clip> = batch.iter().collect();
            let pre = encoder.preprocess(&refs, |i| m.at(first + i))?;
            forward_notes(&pre, progress);
            let inputs = encoder
                .retrieval_inputs(ctx, &pre, &refs)
                .with_context(|| format!("encoding the clips of {}..", m.at(first)))?;
            let width = inputs.len() / batch.len();
            let embeddings = retriever.embed(ctx, &inputs, batch.len())?;
            let d = retriever.config.output_dim();
            for (j, (clip, frames)) in batch.iter().zip(pre).enumerate() {
                let entry = MemoryEntry {
                    id: clip.id.clone(),
                    embedding: embeddings[j * d..(j + 1) * d].to_vec(),
                    retrieval_input: inputs[j * width..(j + 1) * width].to_vec(),
                    signals: clip.signals,
                    action: clip.action.clone().unwrap_or_default(),
                    justification: clip.justification.clone().unwrap_or_default(),
                    source: source_text(&clip.source),
                    frames: Frames {
                        t: frames.num_frames() as u32,
                        h: frames.size() as u32,
                        w: frames.size() as u32,
                        data: frames.frames_u8().to_vec(),
                    },
                };
                appender.push(&entry).with_context(|| format!("{}: clip {:?}", m.at(first + j), clip.id))?;
                progress.advance(1, &clip.id);
            }
        }
        Ok(appender.commit()?)
    })();
    progress.finish();
    result
}
