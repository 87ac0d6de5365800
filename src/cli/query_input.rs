//! The query of `ragdrive infer` / `prompt`: `--clip CLIP.json`, or `--video` / `--frames`
//! with `--signals S.json`.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;
use ragdrive_data::manifest::{parse_clip_json, read_clip_file, Clip};
use serde_json::{json, Map, Value};

#[derive(Args, Debug, Clone, Default)]
pub struct QueryArgs {
    /// The query clip: one manifest line as a JSON file (paths relative to it).
    #[arg(long, conflicts_with_all = ["video", "frames"])]
    pub clip: Option<PathBuf>,
    /// The query as a video file (with --signals).
    #[arg(long, requires = "signals")]
    pub video: Option<PathBuf>,
    /// Start time in seconds within --video.
    #[arg(long, requires = "video")]
    pub start: Option<f64>,
    /// End time in seconds within --video.
    #[arg(long, requires = "video")]
    pub end: Option<f64>,
    /// The query as a directory of frames or the frame files in order (with --signals).
    #[arg(long, num_args = 1.., requires = "signals", conflicts_with = "video")]
    pub frames: Vec<PathBuf>,
    /// JSON object {"speed", "curvature", "acceleration", "course"}, 8 values each (the 8th
    /// is the ground truth for the control answer) or 7 (the observed values only).
    #[arg(long)]
    pub signals: Option<PathBuf>,
}

/// A query clip, and whether its signals include the 8th (target) values.
pub struct QueryClip {
    pub clip: Clip,
    pub target_known: bool,
}

impl QueryArgs {
    pub fn load(&self) -> Result<QueryClip> {
        if let Some(path) = &self.clip {
            return Ok(QueryClip { clip: read_clip_file(path)?, target_known: true });
        }
        let signals_path = self
            .signals
            .as_ref()
            .context("give the query as --clip CLIP.json, or --video / --frames with --signals S.json")?;
        let text =
            std::fs::read_to_string(signals_path).with_context(|| format!("reading {}", signals_path.display()))?;
        let Value::Object(mut signals) =
            serde_json::from_str(&text).with_context(|| format!("{}: invalid JSON", signals_path.display()))?
        else {
            bail!("{}: expected a JSON object of four series", signals_path.display());
        };
        let target_known = !pad_observed(&mut signals);
        let cwd = std::env::current_dir().context("reading the current directory")?;
        let abs = |p: &PathBuf| cwd.join(p).display().to_string();
        let mut obj = json!({ "id": "query", "signals": signals });
        if let Some(video) = &self.video {
            obj["video"] = json!(abs(video));
            if let Some(s) = self.start {
                obj["start"] = json!(s);
            }
            if let Some(e) = self.end {
                obj["end"] = json!(e);
            }
        } else if self.frames.len() == 1 && self.frames[0].is_dir() {
            obj["frames"] = json!(abs(&self.frames[0]));
        } else if !self.frames.is_empty() {
            obj["frames"] = json!(self.frames.iter().map(abs).collect::<Vec<_>>());
        } else {
            bail!("--signals needs the query's --video or --frames");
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
