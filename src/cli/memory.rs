//! `ragdrive memory build | add | search | reembed | neighbours` (`info` is
//! `ragdrive_memory::cli::run_info`): the memory database driven by the engine.
//!
//! - `build --model DIR --retriever DIR --data MANIFEST.jsonl --out MEM`: every clip of the
//!   manifest (each needs `action` and `justification`; a clip without is an error naming
//!   its line) is preprocessed for the model's tower (`VisionConfig::preprocess`),
//!   encoded by the tower (several clips per forward, `--clips-per-forward`), turned into
//!   its retrieval input (pooled video ++ 28 signal values) and embedded by the retriever;
//!   the entries (with their preprocessed u8 frames) are streamed into one atomic commit.
//!   The header records the model's and the retriever's fingerprints
//!   ([`crate::models::model_dir::ModelDir::fingerprint`], [`crate::models::fingerprint::retriever_fingerprint`]).
//! - `add --memory MEM --data MORE.jsonl [--replace]`: the same pipeline; ids already in the
//!   memory are refused (before anything is encoded) unless `--replace`. The model and
//!   retriever are the ones the memory was built with (`MEM/sources.json`, written by
//!   `build` and `reembed`) unless `--model` / `--retriever` name others; their
//!   fingerprints must match the header.
//! - `search --memory MEM (--id ID | --clip CLIP.json) [-k 2] [--key hybrid|video] [--json]`:
//!   `--id` queries with the entry's stored key and excludes that entry; `--clip` encodes
//!   the clip (model and retriever as for `add`) and excludes nothing, so a clip that is in
//!   the memory finds itself first with score ~1.
//! - `reembed --memory MEM --retriever DIR`: recomputes every embedding from the stored
//!   retrieval inputs with a (retrained) retriever, atomically (`Memory::replace_embeddings`).
//! - `neighbours --memory MEM [--key hybrid|video] [-k 2] [--data MANIFEST.jsonl]`: the
//!   fraction of each entry's top-k neighbours (leave-one-out) whose kind equals its own,
//!   overall and per kind; kinds come from the manifest's `kind` field (by id) with
//!   `--data`, else from the coarse action classifier of `memory info`.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args;
use ragdrive_data::frames::{load_clip, PreprocessConfig, PreprocessedClip};
use ragdrive_data::manifest::{read_clip_file, read_manifest, Clip, ClipSource};
use ragdrive_data::paths::relative_to;
use ragdrive_memory::cli::{print_search_hits, progress_bar, AddArgs, BuildArgs, SearchArgs};
use ragdrive_memory::{AppendSummary, DuplicatePolicy, FrameGeometry, Frames, Memory, MemoryEntry, MemoryHeader};
use serde::{Deserialize, Serialize};

use super::WeightsArg;
use crate::gpu::GpuContext;
use crate::models::fingerprint::retriever_fingerprint;
use crate::models::retriever::Retriever;
use crate::models::vision::VisionModel;
use crate::retrieval::{
    clips_per_forward, key_rows, memory_signals, pooled_embeddings, retrieval_input, MemoryIndex, RetrievalKey,
    SIGNAL_KEY_LEN,
};

/// How clips are encoded: tower loading and batching.
#[derive(Args, Debug, Clone)]
pub struct EncoderArgs {
    /// Tower directory of an original Video-LLaVA model (default: the config's `mm_video_tower`).
    #[arg(long)]
    pub video_tower: Option<PathBuf>,
    /// Storage of the tower's weight matrices on the GPU.
    #[arg(long, value_enum, default_value_t = WeightsArg::F32)]
    pub weights: WeightsArg,
    /// Clips per video-tower forward (default: up to 8, fewer where the adapter's binding
    /// limit requires).
    #[arg(long)]
    pub clips_per_forward: Option<usize>,
}

impl Default for EncoderArgs {
    fn default() -> Self {
        Self { video_tower: None, weights: WeightsArg::F32, clips_per_forward: None }
    }
}

/// `ragdrive memory build`.
#[derive(Args, Debug)]
pub struct BuildCmd {
    #[command(flatten)]
    pub args: BuildArgs,
    #[command(flatten)]
    pub encoder: EncoderArgs,
}

/// `ragdrive memory add`.
#[derive(Args, Debug)]
pub struct AddCmd {
    #[command(flatten)]
    pub args: AddArgs,
    /// Model directory (default: the one the memory was built with, from MEM/sources.json).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Retriever directory (default: the memory's, from MEM/sources.json).
    #[arg(long)]
    pub retriever: Option<PathBuf>,
    #[command(flatten)]
    pub encoder: EncoderArgs,
}

/// `ragdrive memory search`.
#[derive(Args, Debug)]
pub struct SearchCmd {
    #[command(flatten)]
    pub args: SearchArgs,
    /// Retrieval key: the hybrid embedding, or the pooled video embedding alone.
    #[arg(long, value_enum, default_value_t = RetrievalKey::Hybrid)]
    pub key: RetrievalKey,
    /// Model directory for --clip (default: the memory's, from MEM/sources.json).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Retriever directory for --clip with the hybrid key (default: the memory's).
    #[arg(long)]
    pub retriever: Option<PathBuf>,
    #[command(flatten)]
    pub encoder: EncoderArgs,
}

/// `ragdrive memory reembed`.
#[derive(Args, Debug)]
pub struct ReembedArgs {
    #[arg(long)]
    pub memory: PathBuf,
    /// The (retrained) retriever directory; its input width must be the memory's.
    #[arg(long)]
    pub retriever: PathBuf,
}

/// `ragdrive memory neighbours`.
#[derive(Args, Debug)]
pub struct NeighboursArgs {
    #[arg(long)]
    pub memory: PathBuf,
    #[arg(long, value_enum, default_value_t = RetrievalKey::Hybrid)]
    pub key: RetrievalKey,
    /// Neighbours per entry.
    #[arg(short, long, default_value_t = 2)]
    pub k: usize,
    /// Manifest whose `kind` fields (matched by id) give the entries' kinds (default: the
    /// coarse action classes of `memory info`).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Where a memory's model and retriever live: `MEM/sources.json`, written by `build` and
/// `reembed`, read by `add` and `search --clip` when no flag names them. Informational:
/// the header's fingerprints decide whether they still match.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Sources {
    pub model: PathBuf,
    #[serde(default)]
    pub video_tower: Option<PathBuf>,
    pub retriever: PathBuf,
}

pub const SOURCES_FILE: &str = "sources.json";

impl Sources {
    /// Reads `MEM/sources.json`; relative paths are taken from the memory directory.
    pub fn read(memory: &Path) -> Result<Option<Sources>> {
        let path = memory.join(SOURCES_FILE);
        if !path.exists() {
            return Ok(None);
        }
        let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
        let stored: Sources = serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
        let resolve = |p: PathBuf| if p.is_relative() { memory.join(p) } else { p };
        Ok(Some(Sources {
            model: resolve(stored.model),
            video_tower: stored.video_tower.map(resolve),
            retriever: resolve(stored.retriever),
        }))
    }

    /// Writes `MEM/sources.json` atomically. A path beside the memory (under the memory
    /// directory's parent) is stored relative to the memory, so that a memory moved or
    /// cloned together with its model (as the bundled demo assets are) still finds it;
    /// any other path is stored absolute.
    pub fn write(&self, memory: &Path) -> Result<()> {
        let relative = |p: &Path| match relative_to(p, memory) {
            Ok(rel)
                if rel.is_relative()
                    && rel.components().filter(|c| matches!(c, std::path::Component::ParentDir)).count() <= 1 =>
            {
                rel
            }
            _ => absolute(p),
        };
        let stored = Sources {
            model: relative(&self.model),
            video_tower: self.video_tower.as_deref().map(relative),
            retriever: relative(&self.retriever),
        };
        let mut text = serde_json::to_string_pretty(&stored)?;
        text.push('\n');
        crate::io::write_atomic(&memory.join(SOURCES_FILE), text.as_bytes())
    }
}

fn absolute(path: &Path) -> PathBuf {
    std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf())
}

/// A manifest's clips with the line number of each (errors name lines).
pub struct ManifestClips {
    pub path: PathBuf,
    pub clips: Vec<Clip>,
    pub lines: Vec<usize>,
}

impl ManifestClips {
    pub fn read(path: &Path) -> Result<Self> {
        let clips = read_manifest(path)?;
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read manifest {}", path.display()))?;
        // read_manifest skips exactly the blank lines.
        let lines: Vec<usize> =
            text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()).map(|(i, _)| i + 1).collect();
        if lines.len() != clips.len() {
            bail!("{}: {} clips on {} non-blank lines", path.display(), clips.len(), lines.len());
        }
        if clips.is_empty() {
            bail!("{}: the manifest has no clips", path.display());
        }
        Ok(Self { path: path.to_path_buf(), clips, lines })
    }

    /// Reads a manifest whose every clip has a non-empty action and justification.
    pub fn read_explained(path: &Path) -> Result<Self> {
        let m = Self::read(path)?;
        for (clip, line) in m.clips.iter().zip(&m.lines) {
            for (field, value) in [("action", &clip.action), ("justification", &clip.justification)] {
                if value.as_deref().is_none_or(|v| v.trim().is_empty()) {
                    bail!(
                        "{}:{line}: field `{field}`: clip {:?} has none; memory entries and training samples need a human action and justification",
                        path.display(),
                        clip.id
                    );
                }
            }
        }
        Ok(m)
    }

    pub fn at(&self, i: usize) -> String {
        format!("{}:{}", self.path.display(), self.lines[i])
    }
}

/// The video tower of a model directory with the preprocessing and batching it uses.
pub struct ClipEncoder {
    pub model: VisionModel,
    pub model_dir: PathBuf,
    pub preprocess: PreprocessConfig,
    pub per_forward: usize,
}

impl ClipEncoder {
    pub fn open(ctx: &GpuContext, model_dir: &Path, args: &EncoderArgs) -> Result<Self> {
        let model = VisionModel::open(ctx, model_dir, args.video_tower.as_deref(), args.weights.into())
            .with_context(|| format!("opening model {}", model_dir.display()))?;
        let preprocess = model.tower.cfg.preprocess();
        let per_forward = clips_per_forward(ctx, &model.tower, args.clips_per_forward);
        Ok(Self { model, model_dir: model_dir.to_path_buf(), preprocess, per_forward })
    }

    pub fn fingerprint(&self) -> Result<String> {
        Ok(self.model.fingerprint.clone())
    }

    /// Width of the pooled video embedding.
    pub fn video_dim(&self) -> usize {
        self.model.tower.cfg.hidden_size
    }

    pub fn geometry(&self) -> FrameGeometry {
        frame_geometry(&self.preprocess)
    }

    /// Preprocesses `clips` (in parallel on the CPU; `name(i)` names clip i in errors).
    pub fn preprocess(&self, clips: &[&Clip], name: impl Fn(usize) -> String + Sync) -> Result<Vec<PreprocessedClip>> {
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(clips.len()).max(1);
        let per_thread = clips.len().div_ceil(threads);
        std::thread::scope(|scope| {
            let handles: Vec<_> = clips
                .chunks(per_thread)
                .enumerate()
                .map(|(t, part)| {
                    let name = &name;
                    scope.spawn(move || {
                        part.iter()
                            .enumerate()
                            .map(|(j, clip)| {
                                load_clip(&clip.source, &self.preprocess)
                                    .with_context(|| format!("{}: clip {:?}", name(t * per_thread + j), clip.id))
                            })
                            .collect::<Result<Vec<_>>>()
                    })
                })
                .collect();
            let mut out = Vec::with_capacity(clips.len());
            for h in handles {
                out.extend(h.join().expect("preprocessing thread panicked")?);
            }
            Ok(out)
        })
    }

    /// Retrieval inputs [n, video_dim + 28] of preprocessed clips with their signals.
    pub fn retrieval_inputs(&self, ctx: &GpuContext, pre: &[PreprocessedClip], clips: &[&Clip]) -> Result<Vec<f32>> {
        let refs: Vec<&PreprocessedClip> = pre.iter().collect();
        let pooled = pooled_embeddings(ctx, &self.model.tower, &refs, self.per_forward)?;
        let d = self.video_dim();
        let mut inputs = Vec::with_capacity(clips.len() * (d + SIGNAL_KEY_LEN));
        for (row, clip) in pooled.chunks_exact(d).zip(clips) {
            inputs.extend(retrieval_input(row, &clip.signals));
        }
        Ok(inputs)
    }

    /// Retrieval inputs of every clip of a manifest, `per_forward` clips at a time, with a
    /// progress bar.
    pub fn manifest_inputs(&self, ctx: &GpuContext, m: &ManifestClips, show_progress: bool) -> Result<Vec<f32>> {
        let bar = bar(m.clips.len(), "encoding clips", show_progress);
        let mut inputs = Vec::new();
        for (b, batch) in m.clips.chunks(self.per_forward).enumerate() {
            let first = b * self.per_forward;
            let refs: Vec<&Clip> = batch.iter().collect();
            let pre = self.preprocess(&refs, |i| m.at(first + i))?;
            inputs.extend(
                self.retrieval_inputs(ctx, &pre, &refs)
                    .with_context(|| format!("encoding the clips of {}..", m.at(first)))?,
            );
            bar.inc(batch.len() as u64);
        }
        bar.finish_and_clear();
        Ok(inputs)
    }
}

fn bar(len: usize, message: &'static str, show: bool) -> indicatif::ProgressBar {
    if show {
        progress_bar(len as u64, message)
    } else {
        indicatif::ProgressBar::hidden()
    }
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
    policy: DuplicatePolicy,
) -> Result<AppendSummary> {
    let bar = progress_bar(m.clips.len() as u64, "encoding clips");
    let mut appender = memory.begin_append(policy)?;
    for (b, batch) in m.clips.chunks(encoder.per_forward).enumerate() {
        let first = b * encoder.per_forward;
        let refs: Vec<&Clip> = batch.iter().collect();
        let pre = encoder.preprocess(&refs, |i| m.at(first + i))?;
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
                signals: memory_signals(&clip.signals),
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
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    Ok(appender.commit()?)
}

pub fn run_build(cmd: &BuildCmd, adapter: Option<&str>) -> Result<()> {
    let args = &cmd.args;
    let m = ManifestClips::read_explained(&args.data)?;
    let ctx = GpuContext::new(adapter)?;
    let encoder = ClipEncoder::open(&ctx, &args.model, &cmd.encoder)?;
    let retriever = Retriever::load(&ctx, &args.retriever)
        .with_context(|| format!("loading retriever {}", args.retriever.display()))?;
    check_widths(&encoder, &retriever, &args.retriever)?;
    let header = MemoryHeader {
        embedding_dim: retriever.config.output_dim() as u32,
        retrieval_input_dim: retriever.config.input_dim() as u32,
        retriever_fingerprint: retriever_fingerprint(&args.retriever)?,
        model_fingerprint: encoder.fingerprint()?,
        frames: encoder.geometry(),
    };
    let existed = args.out.exists();
    let result = (|| -> Result<AppendSummary> {
        let mut memory = Memory::create(&args.out, header)?;
        let summary = append_clips(&ctx, &mut memory, &encoder, &retriever, &m, DuplicatePolicy::Refuse)?;
        Sources {
            model: absolute(&args.model),
            video_tower: cmd.encoder.video_tower.as_deref().map(absolute),
            retriever: absolute(&args.retriever),
        }
        .write(&args.out)?;
        Ok(summary)
    })();
    let summary = match result {
        Ok(s) => s,
        Err(e) => {
            if !existed {
                // Nothing of value is lost: the directory did not exist before this build.
                let _ = std::fs::remove_dir_all(&args.out);
            }
            return Err(e);
        }
    };
    eprintln!(
        "built {} with {} entries ({} clips per tower forward, {} x {}x{} frames, embeddings {}) on {}",
        args.out.display(),
        summary.added,
        encoder.per_forward,
        encoder.preprocess.num_frames,
        encoder.preprocess.size,
        encoder.preprocess.size,
        retriever.config.output_dim(),
        ctx.describe()
    );
    Ok(())
}

/// The model directory and tower directory a command on the memory in `memory_dir` uses:
/// `model` (with `video_tower` as given), else the memory's sources.json (its tower unless
/// `video_tower` names one).
pub fn resolve_model_dirs(
    memory_dir: &Path,
    model: Option<&Path>,
    video_tower: Option<&Path>,
) -> Result<(PathBuf, Option<PathBuf>)> {
    if let Some(dir) = model {
        return Ok((dir.to_path_buf(), video_tower.map(Path::to_path_buf)));
    }
    let sources = Sources::read(memory_dir)?.with_context(|| {
        format!("{} has no {SOURCES_FILE} naming its model; pass --model DIR", memory_dir.display())
    })?;
    Ok((sources.model, video_tower.map(Path::to_path_buf).or(sources.video_tower)))
}

/// Fails unless a model with `fingerprint` that preprocesses clips to `frames` is the one
/// `memory` was built with: entries of another tower are not comparable with its queries.
pub fn check_built_with(memory: &Memory, model_dir: &Path, fingerprint: &str, frames: FrameGeometry) -> Result<()> {
    let header = memory.header();
    if fingerprint != header.model_fingerprint {
        bail!(
            "model {} has fingerprint {fingerprint}, but memory {} was built with model {}; its entries are not comparable (build a new memory)",
            model_dir.display(),
            memory.dir().display(),
            header.model_fingerprint
        );
    }
    if frames != header.frames {
        bail!("model {} preprocesses to {frames:?}, the memory stores {:?}", model_dir.display(), header.frames);
    }
    Ok(())
}

/// The frames of one clip as a memory stores them after `preprocess`.
pub fn frame_geometry(preprocess: &PreprocessConfig) -> FrameGeometry {
    let s = preprocess.size as u32;
    FrameGeometry { t: preprocess.num_frames as u32, h: s, w: s }
}

fn resolve_retriever(memory: &Memory, flag: Option<&Path>) -> Result<PathBuf> {
    if let Some(dir) = flag {
        return Ok(dir.to_path_buf());
    }
    Ok(Sources::read(memory.dir())?
        .with_context(|| {
            format!("{} has no {SOURCES_FILE} naming its retriever; pass --retriever DIR", memory.dir().display())
        })?
        .retriever)
}

/// Opens the encoder for `memory`, checking it is the model the memory was built with.
fn memory_encoder(
    ctx: &GpuContext,
    memory: &Memory,
    flag: Option<&Path>,
    encoder: &EncoderArgs,
) -> Result<ClipEncoder> {
    let (dir, video_tower) = resolve_model_dirs(memory.dir(), flag, encoder.video_tower.as_deref())?;
    let encoder = ClipEncoder::open(ctx, &dir, &EncoderArgs { video_tower, ..encoder.clone() })?;
    check_built_with(memory, &dir, &encoder.fingerprint()?, encoder.geometry())?;
    Ok(encoder)
}

/// The memory's retriever (the flag, else sources.json), checked against the fingerprint
/// its embeddings were made with.
pub fn memory_retriever(ctx: &GpuContext, memory: &Memory, flag: Option<&Path>) -> Result<Retriever> {
    let dir = resolve_retriever(memory, flag)?;
    let header = memory.header();
    let fp = retriever_fingerprint(&dir)?;
    if fp != header.retriever_fingerprint {
        bail!(
            "retriever {} has fingerprint {fp}, but the embeddings of memory {} come from retriever {}; re-embed first (`ragdrive memory reembed --memory {} --retriever {}`)",
            dir.display(),
            memory.dir().display(),
            header.retriever_fingerprint,
            memory.dir().display(),
            dir.display()
        );
    }
    Retriever::load(ctx, &dir).with_context(|| format!("loading retriever {}", dir.display()))
}

pub fn run_add(cmd: &AddCmd, adapter: Option<&str>) -> Result<()> {
    let args = &cmd.args;
    let mut memory = Memory::open(&args.memory)?;
    let m = ManifestClips::read_explained(&args.data)?;
    let policy = if args.replace { DuplicatePolicy::Replace } else { DuplicatePolicy::Refuse };
    if policy == DuplicatePolicy::Refuse {
        for (i, clip) in m.clips.iter().enumerate() {
            if let Some(existing) = memory.find_id(&clip.id) {
                bail!(
                    "{}: field `id`: {:?} is already in memory {} (entry {existing}); pass --replace to replace it",
                    m.at(i),
                    clip.id,
                    args.memory.display()
                );
            }
        }
    }
    let ctx = GpuContext::new(adapter)?;
    let encoder = memory_encoder(&ctx, &memory, cmd.model.as_deref(), &cmd.encoder)?;
    let retriever = memory_retriever(&ctx, &memory, cmd.retriever.as_deref())?;
    let before = memory.len();
    let summary = append_clips(&ctx, &mut memory, &encoder, &retriever, &m, policy)?;
    eprintln!(
        "{}: {} added, {} replaced ({} -> {} entries)",
        args.memory.display(),
        summary.added,
        summary.replaced,
        before,
        memory.len()
    );
    Ok(())
}

pub fn run_search(cmd: &SearchCmd, adapter: Option<&str>) -> Result<()> {
    let args = &cmd.args;
    let memory = Memory::open(&args.memory)?;
    let ctx = GpuContext::new(adapter)?;
    let index = MemoryIndex::new(&ctx, &memory, cmd.key)?;
    let hits = match (&args.id, &args.clip) {
        (Some(id), _) => {
            let i =
                memory.find_id(id).with_context(|| format!("no entry with id {id:?} in {}", args.memory.display()))?;
            let query = match cmd.key {
                RetrievalKey::Hybrid => memory.embedding(i).to_vec(),
                RetrievalKey::Video => {
                    let input = memory.retrieval_input(i);
                    input[..input.len() - SIGNAL_KEY_LEN].to_vec()
                }
            };
            index.search(&ctx, &query, args.k, &[i])?
        }
        (None, Some(path)) => {
            let clip = read_clip_file(path)?;
            let encoder = memory_encoder(&ctx, &memory, cmd.model.as_deref(), &cmd.encoder)?;
            let retriever = match cmd.key {
                RetrievalKey::Hybrid => Some(memory_retriever(&ctx, &memory, cmd.retriever.as_deref())?),
                RetrievalKey::Video => None,
            };
            let pre = encoder.preprocess(&[&clip], |_| path.display().to_string())?;
            let input = encoder.retrieval_inputs(&ctx, &pre, &[&clip])?;
            let query = index.query_keys(&ctx, retriever.as_ref(), &input)?;
            index.search(&ctx, &query, args.k, &[])?
        }
        (None, None) => bail!("give --id or --clip"),
    };
    print_search_hits(&memory, &hits, args.json)
}

/// Re-embeds every entry of the memory in `memory_dir` with the retriever in
/// `retriever_dir` (atomic; the memory's sources.json then names that retriever).
pub fn reembed(ctx: &GpuContext, memory_dir: &Path, retriever_dir: &Path) -> Result<()> {
    let mut memory = Memory::open(memory_dir)?;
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
    let bar = progress_bar(n as u64, "embedding");
    let mut rows = Vec::with_capacity(n * d);
    const ROWS: usize = 4096;
    for chunk in memory.retrieval_inputs().chunks(ROWS * width) {
        rows.extend(retriever.embed(ctx, chunk, chunk.len() / width)?);
        bar.inc((chunk.len() / width) as u64);
    }
    bar.finish_and_clear();
    let fp = retriever_fingerprint(retriever_dir)?;
    memory.replace_embeddings(d as u32, &rows, &fp, None)?;
    if let Some(mut sources) = Sources::read(memory_dir)? {
        sources.retriever = absolute(retriever_dir);
        sources.write(memory_dir)?;
    }
    eprintln!(
        "re-embedded {n} entries of {} with {} ({d}-value embeddings)",
        memory_dir.display(),
        retriever_dir.display()
    );
    Ok(())
}

pub fn run_reembed(args: &ReembedArgs, adapter: Option<&str>) -> Result<()> {
    let ctx = GpuContext::new(adapter)?;
    reembed(&ctx, &args.memory, &args.retriever)
}

/// Same-kind statistics of one kind's queries.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct KindStats {
    pub queries: usize,
    pub neighbours: usize,
    pub same_kind: usize,
    pub fraction: f64,
}

/// What `memory neighbours` reports.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct NeighbourReport {
    pub key: RetrievalKey,
    pub k: usize,
    pub entries: usize,
    /// `manifest` (the `kind` fields of --data) or `action classes`.
    pub kinds_from: String,
    pub neighbours: usize,
    pub same_kind: usize,
    pub fraction: f64,
    pub per_kind: BTreeMap<String, KindStats>,
}

/// Leave-one-out top-k over the memory: the fraction of neighbours of the query's kind.
pub fn neighbours(
    ctx: &GpuContext,
    memory: &Memory,
    key: RetrievalKey,
    k: usize,
    kinds: &[String],
    kinds_from: &str,
) -> Result<NeighbourReport> {
    if kinds.len() != memory.len() {
        bail!("{} kinds for {} entries", kinds.len(), memory.len());
    }
    if memory.len() < 2 {
        bail!("leave-one-out needs at least 2 entries, {} holds {}", memory.dir().display(), memory.len());
    }
    let (rows, dim) = key_rows(memory, key)?;
    let index = MemoryIndex::from_rows(ctx, key, &rows, dim, memory.header().retrieval_input_dim as usize)?;
    let exclude: Vec<Vec<usize>> = (0..memory.len()).map(|i| vec![i]).collect();
    let hits = index.search_batch(ctx, &rows, k, &exclude)?;
    let mut per_kind: BTreeMap<String, KindStats> = BTreeMap::new();
    let (mut total, mut same) = (0, 0);
    for (i, list) in hits.iter().enumerate() {
        let stats = per_kind.entry(kinds[i].clone()).or_default();
        stats.queries += 1;
        for hit in list {
            let s = (kinds[hit.index] == kinds[i]) as usize;
            stats.neighbours += 1;
            stats.same_kind += s;
            total += 1;
            same += s;
        }
    }
    for stats in per_kind.values_mut() {
        stats.fraction = stats.same_kind as f64 / stats.neighbours.max(1) as f64;
    }
    Ok(NeighbourReport {
        key,
        k,
        entries: memory.len(),
        kinds_from: kinds_from.into(),
        neighbours: total,
        same_kind: same,
        fraction: same as f64 / total.max(1) as f64,
        per_kind,
    })
}

pub fn run_neighbours(args: &NeighboursArgs, adapter: Option<&str>) -> Result<()> {
    let memory = Memory::open(&args.memory)?;
    let (kinds, from) = match &args.data {
        Some(path) => {
            let m = ManifestClips::read(path)?;
            let by_id: HashMap<&str, Option<&str>> =
                m.clips.iter().map(|c| (c.id.as_str(), c.kind.as_deref())).collect();
            let kinds = memory
                .records()
                .iter()
                .map(|r| match by_id.get(r.id.as_str()) {
                    Some(Some(kind)) => Ok(kind.to_string()),
                    Some(None) => bail!("{}: clip {:?} has no `kind`", path.display(), r.id),
                    None => bail!("memory entry {:?} is not in {}", r.id, path.display()),
                })
                .collect::<Result<Vec<_>>>()?;
            (kinds, format!("manifest {}", path.display()))
        }
        None => (
            memory.records().iter().map(|r| ragdrive_memory::action_kind(&r.action).to_string()).collect(),
            "action classes".to_string(),
        ),
    };
    let ctx = GpuContext::new(adapter)?;
    let report = neighbours(&ctx, &memory, args.key, args.k, &kinds, &from)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "{} key, top-{} neighbours (leave-one-out) of {} entries, kinds from {}",
            report.key, report.k, report.entries, report.kinds_from
        );
        println!("same-kind fraction  {:.4} ({}/{})", report.fraction, report.same_kind, report.neighbours);
        println!("  {:<14} {:>7} {:>9}", "kind", "queries", "same-kind");
        for (kind, s) in &report.per_kind {
            println!("  {kind:<14} {:>7} {:>9.4}", s.queries, s.fraction);
        }
    }
    Ok(())
}
