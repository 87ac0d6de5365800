//! `ragdrive inspect`: what a model directory holds, read from its config and the checkpoint
//! headers ([`ModelDir::open`]) without a GPU: the layout, the parts found with their
//! tensors, dtypes and parameter counts, the decoder's config fields that took
//! transformers' defaults, the context, a clip's video rows under the default budget, the
//! weights' memory per weight format, and every warning in one place.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use anyhow::Result;
use serde::Serialize;

use crate::gpu::WeightFormat;
use crate::models::llama::model::decoder_tensor_names;
use crate::models::model_dir::{Layout, ModelDir};
use crate::models::tokenizer::TokenizerFile;
use crate::models::video_features::VideoTokenBudget;
use crate::weights::WeightStore;

/// Tensors of one part of the model.
#[derive(Debug, Default, Serialize, PartialEq)]
pub struct PartSummary {
    pub tensors: usize,
    pub parameters: u64,
    /// Stored element types (`F32`, `BF16`, ...).
    pub dtypes: BTreeSet<String>,
    /// Bytes on the GPU with the weight matrices in each format (vectors stay f32).
    pub bytes_f32: u64,
    pub bytes_f16: u64,
    pub bytes_q8_0: u64,
    pub bytes_q4_0: u64,
}

/// The parts a directory has; `None` where it has none.
#[derive(Debug, Default, Serialize, PartialEq)]
pub struct Parts {
    pub decoder: Option<PartSummary>,
    pub tower: Option<PartSummary>,
    pub projector: Option<PartSummary>,
    /// `tokenizer.json`, `tokenizer.model`, or `none`.
    pub tokenizer: &'static str,
}

/// A clip's video rows: `frames` frames, `budget_rows` rows under the default budget
/// (`video_features`), `upstream_rows` in Video-LLaVA's own frames x (patches + 1) layout.
#[derive(Debug, Serialize, PartialEq)]
pub struct VideoRows {
    pub frames: usize,
    pub budget_rows: usize,
    pub upstream_rows: usize,
}

/// Weight memory of the parts found, per `--weights` format: the decoder's matrices in it,
/// the tower's and projector's in its `for_tower()` (q4_0 runs the tower in q8_0).
#[derive(Debug, Serialize, PartialEq)]
pub struct Memory {
    pub f32: u64,
    pub f16: u64,
    pub q8_0: u64,
    pub q4_0: u64,
}

/// A decoder config field that was absent and took transformers' `LlamaConfig` default.
#[derive(Debug, Serialize, PartialEq)]
pub struct DefaultedField {
    pub field: &'static str,
    pub value: String,
    /// Whether the checkpoint's tensor shapes confirm it (some fields do not show in them).
    pub checked: bool,
}

#[derive(Debug, Serialize, PartialEq)]
pub struct Inspection {
    pub model: PathBuf,
    /// `hf_video_llava`, `original_video_llava`, `llama` or `tower`.
    pub layout: &'static str,
    pub parts: Parts,
    /// The decoder's config fields that took defaults (empty: none, or no decoder).
    pub defaulted: Vec<DefaultedField>,
    /// The decoder's `max_position_embeddings`.
    pub context: Option<usize>,
    pub video_rows_per_clip: Option<VideoRows>,
    pub memory_bytes: Memory,
    pub warnings: Vec<String>,
}

fn layout_name(layout: Layout) -> &'static str {
    match layout {
        Layout::HfVideoLlava => "hf_video_llava",
        Layout::OriginalVideoLlava => "original_video_llava",
        Layout::Llama => "llama",
        Layout::Tower => "tower",
    }
}

/// Whether a tensor is uploaded as a weight matrix (in the weight format): 2-D and up,
/// except the tower's position and temporal tables, which are added to activations in f32.
fn is_matrix(name: &str, shape: &[usize]) -> bool {
    shape.len() >= 2 && !name.ends_with("position_embedding.weight") && !name.ends_with("temporal_embedding")
}

impl PartSummary {
    fn add(&mut self, store: &WeightStore, name: &str) {
        let shape = store.shape(name).unwrap_or_default();
        let n: u64 = shape.iter().map(|&d| d as u64).product();
        self.tensors += 1;
        self.parameters += n;
        if let Some(dtype) = store.dtype(name) {
            self.dtypes.insert(format!("{dtype:?}"));
        }
        let bytes = |format: WeightFormat| match shape.split_first() {
            // Rows of the flattened remaining dimensions, as `VarBuilder::matrix` uploads them.
            Some((&rows, rest)) if is_matrix(name, &shape) => {
                4 * rows as u64 * format.row_words(rest.iter().product()) as u64
            }
            _ => 4 * n,
        };
        self.bytes_f32 += bytes(WeightFormat::F32);
        self.bytes_f16 += bytes(WeightFormat::F16);
        self.bytes_q8_0 += bytes(WeightFormat::Q8_0);
        self.bytes_q4_0 += bytes(WeightFormat::Q4_0);
    }

    /// [`PartSummary::bytes_f32`] and its siblings by format.
    fn bytes(&self, format: WeightFormat) -> u64 {
        match format {
            WeightFormat::F32 => self.bytes_f32,
            WeightFormat::F16 => self.bytes_f16,
            WeightFormat::Q8_0 => self.bytes_q8_0,
            WeightFormat::Q4_0 => self.bytes_q4_0,
        }
    }
}

/// Which part reads each tensor of a checkpoint: by name prefix, the first that matches.
struct Classifier {
    /// (prefix, part index: 0 decoder, 1 tower, 2 projector).
    prefixes: Vec<(String, usize)>,
    exact: Vec<(String, usize)>,
}

impl Classifier {
    fn part(&self, name: &str) -> Option<usize> {
        let exact = self.exact.iter().find(|(n, _)| n == name);
        let prefix = || self.prefixes.iter().find(|(p, _)| name.starts_with(p.as_str()));
        exact.or_else(prefix).map(|&(_, part)| part)
    }
}

/// Tensors no part reads, grouped by their first two name components, as one warning.
fn unused_warning(dir: &Path, unused: &[&str]) -> Option<String> {
    if unused.is_empty() {
        return None;
    }
    let mut groups = BTreeMap::<String, usize>::new();
    for name in unused {
        // The tensor's scope, at most two components deep: `image_tower.encoder.*`.
        let parts: Vec<&str> = name.split('.').collect();
        let depth = parts.len().saturating_sub(1).clamp(1, 2);
        *groups.entry(parts[..depth].join(".")).or_default() += 1;
    }
    let listed: Vec<String> = groups.iter().map(|(g, n)| format!("`{g}.*` ({n})")).collect();
    Some(format!("{}: {} unused tensors: {}", dir.display(), unused.len(), listed.join(", ")))
}

/// Inspects `dir` (`video_tower`: an original layout's tower directory, as for the other
/// commands).
pub fn inspect(dir: &Path, video_tower: Option<&Path>) -> Result<Inspection> {
    let md = ModelDir::open(dir, video_tower)?;
    let mut warnings: Vec<String> = md.notes().to_vec();
    let mut summaries: [Option<PartSummary>; 3] = Default::default();

    // The directory's own checkpoint.
    let mut own = Classifier { prefixes: Vec::new(), exact: Vec::new() };
    let text = md.text();
    if text.is_ok() {
        match decoder_tensor_names(md.weights()) {
            Some((body, lm_head)) => {
                own.prefixes.push((format!("{body}."), 0));
                own.exact.push((lm_head.to_string(), 0));
                summaries[0] = Some(PartSummary::default());
            }
            None => {
                warnings.push(format!("{}: the config describes a decoder but the checkpoint has none", dir.display()))
            }
        }
    }
    let projector_prefix = match md.layout {
        Layout::HfVideoLlava => Some("multi_modal_projector."),
        Layout::OriginalVideoLlava => Some("model.mm_projector."),
        _ => None,
    };
    if let Some(p) = projector_prefix.filter(|_| md.projector().is_some()) {
        // Before the decoder's `model.` in the original layout.
        own.prefixes.insert(0, (p.to_string(), 2));
        summaries[2] = Some(PartSummary::default());
    }
    let mut tower_store = None;
    match md.tower_tensors() {
        Ok(t) => {
            summaries[1] = Some(PartSummary::default());
            if t.own {
                own.prefixes.insert(0, (format!("{}.", t.scope), 1));
            } else {
                tower_store = Some(t);
            }
        }
        Err(e) if md.layout != Layout::Llama => warnings.push(format!("no video tower: {e:#}")),
        Err(_) => {}
    }
    let mut unused = Vec::new();
    let mut names: Vec<&str> = md.weights().names().collect();
    names.sort();
    for name in names {
        match own.part(name) {
            Some(part) => summaries[part].as_mut().expect("a part with prefixes").add(md.weights(), name),
            None => unused.push(name),
        }
    }
    warnings.extend(unused_warning(dir, &unused));
    if let Some(t) = tower_store {
        let prefix = format!("{}.", t.scope);
        let mut unused = Vec::new();
        let mut names: Vec<&str> = t.store.names().collect();
        names.sort();
        for name in names {
            if name.starts_with(&prefix) {
                summaries[1].as_mut().expect("the tower found").add(t.store, name);
            } else {
                unused.push(name);
            }
        }
        warnings.extend(unused_warning(t.dir, &unused));
    }

    let tokenizer_file = TokenizerFile::find(dir);
    if let Some(file) = &tokenizer_file {
        warnings.extend(file.note()?);
    }
    let tokenizer = match tokenizer_file {
        Some(TokenizerFile::Json(_)) => "tokenizer.json",
        Some(TokenizerFile::SentencePiece(_)) => "tokenizer.model",
        None => {
            if text.is_ok() {
                warnings.push(format!(
                    "{}: no tokenizer.json or tokenizer.model; prompts must be given as token ids (--ids)",
                    dir.display()
                ));
            }
            "none"
        }
    };
    let video_rows_per_clip = match md.vision() {
        Ok(cfg) => {
            let frames = cfg.frames_per_video();
            Some(VideoRows {
                frames,
                budget_rows: VideoTokenBudget::default().layout(cfg, frames)?.rows_per_video(),
                upstream_rows: VideoTokenBudget::upstream().layout(cfg, frames)?.rows_per_video(),
            })
        }
        Err(_) => None,
    };
    let [decoder, tower, projector] = summaries;
    let parts = Parts { decoder, tower, projector, tokenizer };
    let total = |format: WeightFormat| {
        let decoder = parts.decoder.as_ref().map_or(0, |p| p.bytes(format));
        let rest = [&parts.tower, &parts.projector];
        decoder + rest.iter().filter_map(|p| p.as_ref()).map(|p| p.bytes(format.for_tower())).sum::<u64>()
    };
    let memory_bytes = Memory {
        f32: total(WeightFormat::F32),
        f16: total(WeightFormat::F16),
        q8_0: total(WeightFormat::Q8_0),
        q4_0: total(WeightFormat::Q4_0),
    };
    Ok(Inspection {
        model: dir.to_path_buf(),
        layout: layout_name(md.layout),
        parts,
        defaulted: text
            .iter()
            .flat_map(|t| &t.defaulted)
            .map(|d| DefaultedField { field: d.name, value: d.value.clone(), checked: d.checked })
            .collect(),
        context: text.ok().map(|t| t.max_position_embeddings),
        video_rows_per_clip,
        memory_bytes,
        warnings,
    })
}

/// Bytes in MiB, for the text report.
fn mib(bytes: u64) -> String {
    format!("{:.1} MiB", bytes as f64 / (1024.0 * 1024.0))
}

impl Inspection {
    /// The report as text lines.
    pub fn lines(&self) -> Vec<String> {
        let mut lines = vec![format!("{}: {}", self.model.display(), self.layout)];
        let parts =
            [("decoder", &self.parts.decoder), ("tower", &self.parts.tower), ("projector", &self.parts.projector)];
        for (name, part) in parts {
            lines.push(match part {
                Some(p) => format!(
                    "  {name}: {} tensors, {} parameters, {}",
                    p.tensors,
                    p.parameters,
                    p.dtypes.iter().cloned().collect::<Vec<_>>().join("/")
                ),
                None => format!("  {name}: none"),
            });
        }
        lines.push(format!("  tokenizer: {}", self.parts.tokenizer));
        if !self.defaulted.is_empty() {
            let fields: Vec<String> = self
                .defaulted
                .iter()
                .map(|d| {
                    let how = if d.checked { "matches the weights" } else { "not shown by the weights" };
                    format!("{} = {} ({how})", d.field, d.value)
                })
                .collect();
            lines.push(format!("  defaulted (transformers' LlamaConfig): {}", fields.join(", ")));
        }
        if let Some(context) = self.context {
            lines.push(format!("  context: {context} positions"));
        }
        if let Some(v) = &self.video_rows_per_clip {
            lines.push(format!(
                "  video rows per clip: {} under the default budget, {} upstream ({} frames)",
                v.budget_rows, v.upstream_rows, v.frames
            ));
        }
        lines.push(format!(
            "  weight memory: {} in f32, {} in f16, {} in q8_0, {} in q4_0 (tower in q8_0)",
            mib(self.memory_bytes.f32),
            mib(self.memory_bytes.f16),
            mib(self.memory_bytes.q8_0),
            mib(self.memory_bytes.q4_0)
        ));
        lines.extend(self.warnings.iter().map(|w| format!("warning: {w}")));
        lines
    }
}
