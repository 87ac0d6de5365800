//! What a memory was built with: `MEM/sources.json` (model, tower and retriever
//! directories, and the weight format its keys were computed with), and the checks that a
//! model or retriever about to encode queries for the memory is that one (the header's
//! fingerprints decide; the paths are where to look).

use std::path::{Component, Path, PathBuf};

use anyhow::{bail, Context, Result};
use ragdrive_data::paths::relative_to;
use ragdrive_memory::{FrameGeometry, Memory};
use serde::{Deserialize, Serialize};

use super::encoder::{ClipEncoder, EncoderOptions};
use crate::gpu::{GpuContext, WeightFormat};
use crate::models::fingerprint::retriever_fingerprint;
use crate::models::retriever::Retriever;

pub const SOURCES_FILE: &str = "sources.json";

/// The content of `MEM/sources.json`, written by `build`, `add` and `reembed`.
#[derive(Debug, Clone, PartialEq)]
pub struct Sources {
    pub model: PathBuf,
    pub video_tower: Option<PathBuf>,
    pub retriever: PathBuf,
    /// The storage of the video tower the memory's retrieval inputs were computed with:
    /// queries must load the tower the same way to get the same keys for the same clip.
    pub weights: WeightFormat,
}

/// The file's layout. A file without `weights` comes from before it was recorded, when
/// memories were built with an f32 tower.
#[derive(Serialize, Deserialize)]
struct SourcesFile {
    model: PathBuf,
    #[serde(default)]
    video_tower: Option<PathBuf>,
    retriever: PathBuf,
    #[serde(default = "WeightsName::before_recorded")]
    weights: WeightsName,
}

#[derive(Serialize, Deserialize, Clone, Copy)]
#[serde(rename_all = "lowercase")]
enum WeightsName {
    F32,
    F16,
    Q8_0,
    Q4_0,
}

impl WeightsName {
    fn before_recorded() -> Self {
        WeightsName::F32
    }
}

impl From<WeightsName> for WeightFormat {
    fn from(w: WeightsName) -> Self {
        match w {
            WeightsName::F32 => WeightFormat::F32,
            WeightsName::F16 => WeightFormat::F16,
            WeightsName::Q8_0 => WeightFormat::Q8_0,
            WeightsName::Q4_0 => WeightFormat::Q4_0,
        }
    }
}

impl From<WeightFormat> for WeightsName {
    fn from(w: WeightFormat) -> Self {
        match w {
            WeightFormat::F32 => WeightsName::F32,
            WeightFormat::F16 => WeightsName::F16,
            WeightFormat::Q8_0 => WeightsName::Q8_0,
            WeightFormat::Q4_0 => WeightsName::Q4_0,
        }
    }
}

impl Sources {
    /// Reads `MEM/sources.json` (`None` if there is none); relative paths are taken from
    /// the memory directory.
    pub fn read(memory: &Path) -> Result<Option<Sources>> {
        let path = memory.join(SOURCES_FILE);
        if !path.exists() {
            return Ok(None);
        }
        let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
        let stored: SourcesFile = serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
        let resolve = |p: PathBuf| if p.is_relative() { memory.join(p) } else { p };
        Ok(Some(Sources {
            model: resolve(stored.model),
            video_tower: stored.video_tower.map(resolve),
            retriever: resolve(stored.retriever),
            weights: stored.weights.into(),
        }))
    }

    /// Writes `MEM/sources.json` atomically. A path beside the memory (under the memory
    /// directory's parent) is stored relative to the memory, so that a memory moved or
    /// cloned together with its model (as the bundled demo assets are) still finds it;
    /// any other path is stored absolute.
    pub fn write(&self, memory: &Path) -> Result<()> {
        let relative = |p: &Path| match relative_to(p, memory) {
            Ok(rel)
                if rel.is_relative() && rel.components().filter(|c| matches!(c, Component::ParentDir)).count() <= 1 =>
            {
                rel
            }
            _ => absolute(p),
        };
        let stored = SourcesFile {
            model: relative(&self.model),
            video_tower: self.video_tower.as_deref().map(relative),
            retriever: relative(&self.retriever),
            weights: self.weights.into(),
        };
        let mut text = serde_json::to_string_pretty(&stored)?;
        text.push('\n');
        Ok(ragdrive_core::atomic::write_atomic(&memory.join(SOURCES_FILE), text.as_bytes())?)
    }
}

/// `path` made absolute (canonical where it exists).
pub fn absolute(path: &Path) -> PathBuf {
    std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf())
}

/// The weight format of the tower that computed the memory's retrieval inputs: its
/// sources.json's `weights`, else f32 (a memory without the record was built with f32).
pub fn memory_weights(memory_dir: &Path) -> Result<WeightFormat> {
    Ok(Sources::read(memory_dir)?.map_or(WeightFormat::F32, |s| s.weights))
}

/// The model, tower and retriever directories a command on an existing memory uses: each
/// one given here, else the memory's (sources.json). Whichever is used must be the one
/// the memory's header fingerprints.
#[derive(Debug, Clone, Default)]
pub struct MemorySources {
    pub model: Option<PathBuf>,
    pub video_tower: Option<PathBuf>,
    pub retriever: Option<PathBuf>,
}

impl MemorySources {
    /// The model directory and tower directory for the memory in `memory_dir`: `model`
    /// (with `video_tower` as given), else the memory's (its tower unless `video_tower`
    /// names one).
    pub fn model_dirs(&self, memory_dir: &Path) -> Result<(PathBuf, Option<PathBuf>)> {
        if let Some(dir) = &self.model {
            return Ok((dir.clone(), self.video_tower.clone()));
        }
        let sources = Sources::read(memory_dir)?.with_context(|| {
            format!("{} has no {SOURCES_FILE} naming its model; pass --model DIR", memory_dir.display())
        })?;
        let model = named_dir(memory_dir, sources.model, "model", "--model")?;
        let video_tower = match (&self.video_tower, sources.video_tower) {
            (Some(dir), _) => Some(dir.clone()),
            (None, Some(dir)) => Some(named_dir(memory_dir, dir, "video tower", "--video-tower")?),
            (None, None) => None,
        };
        Ok((model, video_tower))
    }

    /// The retriever directory for the memory in `memory_dir`.
    pub fn retriever_dir(&self, memory_dir: &Path) -> Result<PathBuf> {
        if let Some(dir) = &self.retriever {
            return Ok(dir.clone());
        }
        let sources = Sources::read(memory_dir)?.with_context(|| {
            format!("{} has no {SOURCES_FILE} naming its retriever; pass --retriever DIR", memory_dir.display())
        })?;
        named_dir(memory_dir, sources.retriever, "retriever", "--retriever")
    }

    /// The clip encoder of `memory`: its model's tower in the format the memory's keys were
    /// made with, checked to be the tower the memory was built with.
    pub fn encoder(&self, ctx: &GpuContext, memory: &Memory, clips_per_forward: Option<usize>) -> Result<ClipEncoder> {
        let (dir, video_tower) = self.model_dirs(memory.dir())?;
        let options = EncoderOptions { video_tower, weights: Some(memory_weights(memory.dir())?), clips_per_forward };
        let encoder = ClipEncoder::open(ctx, &dir, &options)?;
        check_built_with(memory, &dir, &encoder.fingerprint()?, encoder.geometry())?;
        Ok(encoder)
    }

    /// The memory's retriever, checked against the fingerprint its embeddings were made with.
    pub fn retriever(&self, ctx: &GpuContext, memory: &Memory) -> Result<Retriever> {
        let dir = self.retriever_dir(memory.dir())?;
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
}

/// `dir`, the `what` directory the sources.json of `memory_dir` names, if it exists;
/// else an error naming both and the flag that overrides it.
fn named_dir(memory_dir: &Path, dir: PathBuf, what: &str, flag: &str) -> Result<PathBuf> {
    if !dir.is_dir() {
        bail!(
            "{} names the {what} directory {}, which does not exist; pass {flag} DIR to use another",
            memory_dir.join(SOURCES_FILE).display(),
            dir.display()
        );
    }
    Ok(dir)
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

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("ragdrive-sources-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_file_without_weights_reads_as_f32_and_weights_round_trip() {
        let dir = temp("legacy");
        let mem = dir.join("mem");
        std::fs::create_dir_all(&mem).unwrap();
        std::fs::write(mem.join(SOURCES_FILE), r#"{"model": "../model", "video_tower": null, "retriever": "/r"}"#)
            .unwrap();
        let read = Sources::read(&mem).unwrap().unwrap();
        assert_eq!(read.weights, WeightFormat::F32);
        assert_eq!(read.model, mem.join("../model"));
        assert_eq!(memory_weights(&mem).unwrap(), WeightFormat::F32);
        Sources { weights: WeightFormat::F16, ..read }.write(&mem).unwrap();
        let text = std::fs::read_to_string(mem.join(SOURCES_FILE)).unwrap();
        assert!(text.contains(r#""weights": "f16""#) && text.contains(r#""model": "../model""#), "{text}");
        assert_eq!(memory_weights(&mem).unwrap(), WeightFormat::F16);
        assert_eq!(memory_weights(&dir).unwrap(), WeightFormat::F32, "no sources.json: built with f32");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
