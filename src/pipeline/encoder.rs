//! Clips to retrieval inputs (pooled video embedding ++ 28 signal values, docs/retrieval.md):
//! the video tower of a model directory with the preprocessing it needs and the batching
//! that fits the adapter. What `memory build | add | search --clip` and
//! `retriever train --data` encode clips with.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use ragdrive_data::frames::{load_clip, PreprocessConfig, PreprocessedClip};
use ragdrive_data::manifest::Clip;
use ragdrive_memory::tfidf::sample_text;
use ragdrive_memory::FrameGeometry;

use super::manifest::ManifestClips;
use crate::gpu::{GpuContext, WeightFormat};
use crate::models::llama::choose_format;
use crate::models::retriever::train::data::TrainingSet;
use crate::models::vision::VisionModel;
use crate::progress::Progress;
use crate::retrieval::{clips_per_forward, pooled_embeddings, retrieval_input, SIGNAL_KEY_LEN};

/// How the tower is loaded and batched.
#[derive(Debug, Clone, Default)]
pub struct EncoderOptions {
    /// Tower directory of an original Video-LLaVA model (default: the config's `mm_video_tower`).
    pub video_tower: Option<PathBuf>,
    /// Storage of the tower's weight matrices (default: f16 where the adapter can unpack it).
    pub weights: Option<WeightFormat>,
    /// Clips per tower forward (default: up to 8, fewer where the binding limit requires).
    pub clips_per_forward: Option<usize>,
}

/// The video tower of a model directory with the preprocessing and batching it uses.
pub struct ClipEncoder {
    pub model: VisionModel,
    pub model_dir: PathBuf,
    /// The tower directory it was opened with (`None`: the one the model's config names).
    pub video_tower: Option<PathBuf>,
    /// The storage the tower was loaded with (what a memory records as its `weights`).
    pub weights: WeightFormat,
    pub preprocess: PreprocessConfig,
    pub per_forward: usize,
}

impl ClipEncoder {
    pub fn open(ctx: &GpuContext, model_dir: &Path, options: &EncoderOptions) -> Result<Self> {
        let weights = choose_format(ctx, options.weights);
        if weights.is_quantised() {
            bail!(
                "--weights {}: the video tower that encodes clips for a memory or for retriever training takes f32 or f16; \
                 its outputs become the memory's keys and cached videos, which quantisation would shift for good. \
                 Build with --weights f16 (queries can still run the decoder in {0} with infer/eval --weights {0})",
                weights.variant_name()
            );
        }
        let model = VisionModel::open(ctx, model_dir, options.video_tower.as_deref(), weights)
            .with_context(|| format!("opening model {}", model_dir.display()))?;
        let preprocess = model.tower.cfg.preprocess();
        let per_forward = clips_per_forward(ctx, &model.tower, options.clips_per_forward);
        Ok(Self {
            model,
            model_dir: model_dir.to_path_buf(),
            video_tower: options.video_tower.clone(),
            weights,
            preprocess,
            per_forward,
        })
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

    /// Preprocesses `clips` in parallel on the CPU (one scoped thread per core); `name(i)`
    /// names clip i in errors.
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

    /// Retrieval inputs of every clip of a manifest, `per_forward` clips at a time.
    pub fn manifest_inputs(&self, ctx: &GpuContext, m: &ManifestClips, progress: &dyn Progress) -> Result<Vec<f32>> {
        progress.start("encoding clips", m.clips.len() as u64);
        let result = (|| {
            let mut inputs = Vec::new();
            for (b, batch) in m.clips.chunks(self.per_forward).enumerate() {
                let first = b * self.per_forward;
                let refs: Vec<&Clip> = batch.iter().collect();
                let pre = self.preprocess(&refs, |i| m.at(first + i))?;
                forward_notes(&pre, progress);
                inputs.extend(
                    self.retrieval_inputs(ctx, &pre, &refs)
                        .with_context(|| format!("encoding the clips of {}..", m.at(first)))?,
                );
                progress.advance(batch.len() as u64, "");
            }
            Ok(inputs)
        })();
        progress.finish();
        result
    }
}

/// Passes the clips' decoding notes (a video decoded by ffmpeg) to `progress`.
pub fn forward_notes(clips: &[PreprocessedClip], progress: &dyn Progress) {
    for note in clips.iter().filter_map(|c| c.note()) {
        progress.note(note);
    }
}

/// The frames of one clip as a memory stores them after `preprocess`.
pub fn frame_geometry(preprocess: &PreprocessConfig) -> FrameGeometry {
    let s = preprocess.size as u32;
    FrameGeometry { t: preprocess.num_frames as u32, h: s, w: s }
}

/// Training samples from a manifest of explained clips: retriever inputs computed with
/// the tower of `model`, texts from each clip's action and justification.
pub fn training_set_from_manifest(
    ctx: &GpuContext,
    data: &Path,
    model: &Path,
    options: &EncoderOptions,
    progress: &dyn Progress,
) -> Result<TrainingSet> {
    let m = ManifestClips::read_explained(data)?;
    let encoder = ClipEncoder::open(ctx, model, options)?;
    let inputs = encoder.manifest_inputs(ctx, &m, progress)?;
    let texts = m
        .clips
        .iter()
        .map(|c| sample_text(c.action.as_deref().unwrap_or_default(), c.justification.as_deref().unwrap_or_default()))
        .collect();
    TrainingSet::new(inputs, encoder.video_dim() + SIGNAL_KEY_LEN, texts).with_context(|| format!("{}", data.display()))
}
