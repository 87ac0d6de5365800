//! One memory entry: a human-explained driving clip with everything needed to retrieve
//! it and to use it as an in-context example without its source files.

use serde::{Deserialize, Serialize};

use crate::error::{MemoryError, Result};
use crate::manifest::MemoryHeader;
use ragdrive_core::prompt_markers::check_prompt_text;

/// How far an embedding's L2 norm may be from 1 before `append` refuses it.
pub const NORM_TOLERANCE: f64 = 1e-3;

/// The control signals of an entry, kept in f64 as the manifests' JSON numbers are: the
/// prompt prints them with Python's `round(x, 2)`, and an f32 copy would round some values
/// (e.g. 1.845) the other way.
pub use ragdrive_core::signals::Signals;

/// Frame geometry of every entry of one memory: `t` frames of `h` x `w` RGB pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameGeometry {
    pub t: u32,
    pub h: u32,
    pub w: u32,
}

impl FrameGeometry {
    /// Bytes of one clip: T*H*W*3.
    pub fn byte_len(&self) -> u64 {
        self.t as u64 * self.h as u64 * self.w as u64 * 3
    }
}

/// A clip's preprocessed frames: `data` is `[T, H, W, 3]` RGB u8, row-major, after the
/// resize and centre crop and before mean/std normalisation (docs/video-tower.md#preprocessing).
#[derive(Debug, Clone, PartialEq)]
pub struct Frames {
    pub t: u32,
    pub h: u32,
    pub w: u32,
    pub data: Vec<u8>,
}

impl Frames {
    pub fn geometry(&self) -> FrameGeometry {
        FrameGeometry { t: self.t, h: self.h, w: self.w }
    }
}

/// The text and signal part of an entry, kept in memory after `Memory::open` (frames
/// stay on disk until asked for).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EntryRecord {
    pub id: String,
    pub action: String,
    pub justification: String,
    pub source: String,
    pub signals: Signals,
}

/// One entry of the memory database.
#[derive(Debug, Clone, PartialEq)]
pub struct MemoryEntry {
    /// Unique key (typically the clip's video path or a dataset sample id).
    pub id: String,
    /// Hybrid embedding from the retriever MLP, L2-normalised, `embedding_dim` values.
    pub embedding: Vec<f32>,
    /// The retriever's raw input (video embedding then the 28 signal values), kept so a
    /// retrained retriever can re-embed without re-encoding the video.
    pub retrieval_input: Vec<f32>,
    pub signals: Signals,
    /// Human action description ("The car slows down").
    pub action: String,
    /// Human justification ("because the light is red").
    pub justification: String,
    /// Where the clip came from (video path or manifest line), informational.
    pub source: String,
    pub frames: Frames,
}

impl MemoryEntry {
    /// Checks that the entry fits `header`, holds only finite numbers, and that its
    /// action and justification, which go into the prompts of the queries that retrieve
    /// it, hold none of the prompt's reserved markers ([`ragdrive_core::prompt_markers`]).
    /// `Memory::verify` checks stored entries the same way.
    pub fn validate(&self, header: &MemoryHeader) -> Result<()> {
        let invalid =
            |field: &'static str, detail: String| MemoryError::InvalidEntry { id: self.id.clone(), field, detail };
        if self.id.is_empty() {
            return Err(invalid("id", "is empty".into()));
        }
        if self.id.chars().any(char::is_control) {
            return Err(invalid("id", "contains control characters".into()));
        }
        check_len("embedding", self.embedding.len(), header.embedding_dim).map_err(|d| invalid("embedding", d))?;
        check_finite(&self.embedding).map_err(|d| invalid("embedding", d))?;
        check_unit_norm(&self.embedding).map_err(|d| invalid("embedding", d))?;
        check_len("retrieval_input", self.retrieval_input.len(), header.retrieval_input_dim)
            .map_err(|d| invalid("retrieval_input", d))?;
        check_finite(&self.retrieval_input).map_err(|d| invalid("retrieval_input", d))?;
        check_finite(&self.signals.to_flat()).map_err(|d| invalid("signals", d))?;
        for (field, text) in [("action", &self.action), ("justification", &self.justification)] {
            if let Some(problem) = check_prompt_text(text) {
                return Err(invalid(field, problem));
            }
        }
        if self.frames.geometry() != header.frames {
            return Err(invalid(
                "frames",
                format!("geometry {:?} differs from the memory's {:?}", self.frames.geometry(), header.frames),
            ));
        }
        if self.frames.data.len() as u64 != header.frames.byte_len() {
            return Err(invalid(
                "frames",
                format!("holds {} bytes, T*H*W*3 = {}", self.frames.data.len(), header.frames.byte_len()),
            ));
        }
        Ok(())
    }
}

fn check_len(name: &str, found: usize, expected: u32) -> std::result::Result<(), String> {
    if found == expected as usize {
        Ok(())
    } else {
        Err(format!("has {found} values, the memory's {name} width is {expected}"))
    }
}

fn check_finite<T: Copy + Into<f64>>(values: &[T]) -> std::result::Result<(), String> {
    match values.iter().position(|v| !(*v).into().is_finite()) {
        None => Ok(()),
        Some(i) => Err(format!("value {i} is {}", values[i].into())),
    }
}

/// Checks that `values` has L2 norm 1 within [`NORM_TOLERANCE`] (summed in f64, so wide
/// embeddings are not misjudged by f32 rounding).
pub(crate) fn check_unit_norm(values: &[f32]) -> std::result::Result<(), String> {
    let norm = values.iter().map(|&v| v as f64 * v as f64).sum::<f64>().sqrt();
    if norm.is_finite() && (norm - 1.0).abs() <= NORM_TOLERANCE {
        Ok(())
    } else {
        Err(format!("must be L2-normalised, its norm is {norm}"))
    }
}
