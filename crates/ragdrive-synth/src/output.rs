//! Writing a dataset: PNG frames and the JSON Lines manifest, each file written to a
//! temporary name in its directory and renamed into place, so that a reader never sees
//! a half-written file.

use crate::signals::Signals;
use anyhow::{Context, Result};
use serde::Serialize;
use std::io::Write;
use std::path::Path;

/// One manifest line (the clip manifest format of the pipeline issue, plus `kind`).
#[derive(Debug, Clone, Serialize)]
pub struct ClipRecord {
    pub id: String,
    /// Frame paths relative to the manifest's directory.
    pub frames: Vec<String>,
    pub signals: SignalRecord,
    pub action: String,
    pub justification: String,
    pub kind: &'static str,
}

/// The four series, rounded to 3 decimals.
#[derive(Debug, Clone, Serialize)]
pub struct SignalRecord {
    pub speed: Vec<f64>,
    pub curvature: Vec<f64>,
    pub acceleration: Vec<f64>,
    pub course: Vec<f64>,
}

impl From<&Signals> for SignalRecord {
    fn from(s: &Signals) -> Self {
        let round = |v: &[f32]| v.iter().map(|&x| round3(x)).collect();
        // Curvature is small (1/m): keep more digits.
        let round_fine = |v: &[f32]| v.iter().map(|&x| round_to(x, 1e5)).collect();
        SignalRecord {
            speed: round(&s.speed),
            curvature: round_fine(&s.curvature),
            acceleration: round(&s.acceleration),
            course: round(&s.course),
        }
    }
}

fn round3(x: f32) -> f64 {
    round_to(x, 1e3)
}

/// Rounds to a multiple of 1/scale, without negative zero.
fn round_to(x: f32, scale: f64) -> f64 {
    let r = (x as f64 * scale).round() / scale;
    if r == 0.0 {
        0.0
    } else {
        r
    }
}

/// Encodes RGB8 bytes as a PNG.
pub fn encode_png(rgb: &[u8], size: u32) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, size, size);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(png::Compression::Fast);
    let mut writer = encoder.write_header().context("cannot write PNG header")?;
    writer.write_image_data(rgb).context("cannot encode PNG data")?;
    writer.finish().context("cannot finish PNG")?;
    Ok(out)
}

/// Writes `data` to `path` through a temporary file in the same directory, flushed to
/// disk before it is renamed into place.
pub fn write_atomic(path: &Path, data: &[u8]) -> Result<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().with_context(|| format!("{}: not a file path", path.display()))?;
    let tmp = dir.join(format!(".{}.tmp{}", name.to_string_lossy(), std::process::id()));
    let result = (|| -> Result<()> {
        let mut file = std::fs::File::create(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
        file.write_all(data).with_context(|| format!("cannot write {}", tmp.display()))?;
        file.sync_all().with_context(|| format!("cannot sync {}", tmp.display()))?;
        std::fs::rename(&tmp, path).with_context(|| format!("cannot rename {} to {}", tmp.display(), path.display()))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// The manifest text: one JSON object per line.
pub fn manifest_text(records: &[ClipRecord]) -> Result<String> {
    let mut text = String::new();
    for r in records {
        text.push_str(&serde_json::to_string(r).with_context(|| format!("cannot serialise clip {}", r.id))?);
        text.push('\n');
    }
    Ok(text)
}
