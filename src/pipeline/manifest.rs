//! A clip manifest read for the memory and training commands: its clips with the line
//! each came from, so that errors name `manifest.jsonl:LINE`.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use ragdrive_data::manifest::{read_manifest, Clip};

/// A manifest's clips with the line number of each.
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

    /// `path:line` of clip `i`.
    pub fn at(&self, i: usize) -> String {
        format!("{}:{}", self.path.display(), self.lines[i])
    }
}
