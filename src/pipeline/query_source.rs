//! The query clip of `ragdrive infer` / `prompt`: a clip file (one manifest line), or a
//! video or frames with a signals file.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use ragdrive_data::manifest::{parse_clip_json, read_clip_file, Clip};
use serde_json::{json, Map, Value};

/// Where a query's frames and signals come from.
#[derive(Debug, Clone)]
pub enum QuerySource {
    /// One manifest line as a JSON file (paths relative to it).
    Clip(PathBuf),
    /// Frames with a signals file: a JSON object {"speed", "curvature", "acceleration",
    /// "course"}, 8 values each (the 8th is the ground truth for the control answer) or 7
    /// (the observed values only).
    Frames { frames: QueryFrames, signals: PathBuf },
}

/// The frames of a query given as files.
#[derive(Debug, Clone)]
pub enum QueryFrames {
    /// A video file, optionally cut to [start, end] seconds.
    Video { path: PathBuf, start: Option<f64>, end: Option<f64> },
    /// A directory of frames (natural name order), or the frame files in order.
    Files(Vec<PathBuf>),
}

/// A query clip, and whether its signals include the 8th (target) values.
pub struct QueryClip {
    pub clip: Clip,
    pub target_known: bool,
}

impl QueryClip {
    /// Reads the query; relative paths of a frames query are taken from the current directory.
    pub fn load(source: &QuerySource) -> Result<Self> {
        let (frames, signals_path) = match source {
            QuerySource::Clip(path) => return Ok(QueryClip { clip: read_clip_file(path)?, target_known: true }),
            QuerySource::Frames { frames, signals } => (frames, signals),
        };
        let text =
            std::fs::read_to_string(signals_path).with_context(|| format!("reading {}", signals_path.display()))?;
        let Value::Object(mut signals) =
            serde_json::from_str(&text).with_context(|| format!("{}: invalid JSON", signals_path.display()))?
        else {
            bail!("{}: expected a JSON object of four series", signals_path.display());
        };
        let target_known = !pad_observed(&mut signals);
        let cwd = std::env::current_dir().context("reading the current directory")?;
        let abs = |p: &Path| cwd.join(p).display().to_string();
        let mut obj = json!({ "id": "query", "signals": signals });
        match frames {
            QueryFrames::Video { path, start, end } => {
                obj["video"] = json!(abs(path));
                if let Some(s) = start {
                    obj["start"] = json!(s);
                }
                if let Some(e) = end {
                    obj["end"] = json!(e);
                }
            }
            QueryFrames::Files(files) => match files.as_slice() {
                [] => bail!("a query from {} needs its video or frames", signals_path.display()),
                [dir] if dir.is_dir() => obj["frames"] = json!(abs(dir)),
                files => obj["frames"] = json!(files.iter().map(|f| abs(f)).collect::<Vec<_>>()),
            },
        }
        let clip = parse_clip_json(&obj.to_string(), &cwd)
            .with_context(|| format!("query from {}", signals_path.display()))?;
        Ok(QueryClip { clip, target_known })
    }
}

/// Series of 7 values (observed only) get their last value repeated as a placeholder 8th;
/// returns whether any was padded.
fn pad_observed(signals: &mut Map<String, Value>) -> bool {
    let mut padded = false;
    for series in signals.values_mut() {
        if let Value::Array(values) = series {
            if values.len() == 7 {
                let last = values[6].clone();
                values.push(last);
                padded = true;
            }
        }
    }
    padded
}
