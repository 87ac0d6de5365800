//! Clip manifests: JSON Lines, one clip object per line (docs/manifest.md).
//!
//! One clip object:
//! ```json
//! {"id": "a1", "video": "clip.mp4", "start": 3.0, "end": 8.0,
//!  "signals": {"speed": [8 numbers], "curvature": [8], "acceleration": [8], "course": [8]},
//!  "action": "The car slows down", "justification": "because the light is red"}
//! ```
//! - `id`: string or integer (stored as a string).
//! - Exactly one of `video` (a file; `start`/`end` in seconds, both optional) or `frames`
//!   (a list of image files in order, or one string naming a directory of frames).
//! - Paths are relative to the directory of the manifest (or of the clip file); absolute
//!   paths are kept as they are.
//! - `signals`: each series exactly 8 numbers (see [`Signals`]), each within its physical
//!   bound ([`SERIES_BOUNDS`]: |speed| <= 100 m/s, |curvature| <= 10 1/m,
//!   |acceleration| <= 100 m/s^2, |course| <= 360 deg).
//! - `action`, `justification`: optional strings (queries have none; `null` = absent),
//!   free of the prompt's reserved markers ([`ragdrive_core::prompt_markers`]), since
//!   they go into the prompts of the queries that retrieve the clip.
//! - `kind`: optional string, the behaviour class of a clip where it is known (the synthetic
//!   world writes it; retrieval evaluation uses it to count same-kind neighbours).
//! - Any other field is an error (it is most likely a misspelling).
//!
//! A UTF-8 byte order mark at the start of the file is skipped. Errors name the file, the
//! line (for manifests) and the field, and the clip for values out of bounds or texts with
//! markers.

use crate::paths::{parent_dir, relative_to};
use crate::textfile::read_text;
use anyhow::{bail, Context, Result};
use ragdrive_core::atomic::write_atomic;
use ragdrive_core::prompt_markers::check_prompt_text;
use ragdrive_core::signals::{BadSignal, Signals, SERIES_BOUNDS, SERIES_LEN, SERIES_NAMES};
use serde::Serialize;
use serde_json::{Map, Value};
use std::fmt;
use std::path::{Path, PathBuf};

/// Where a clip's frames come from. Paths are resolved (joined onto the manifest's
/// directory) when read.
#[derive(Debug, Clone, PartialEq)]
pub enum ClipSource {
    /// A video file, optionally cut to `[start, end]` seconds.
    Video { path: PathBuf, start: Option<f64>, end: Option<f64> },
    /// A directory of frame images (PNG/JPEG), taken in natural name order.
    FrameDir(PathBuf),
    /// Frame images in the given order.
    FrameFiles(Vec<PathBuf>),
}

/// One clip of a manifest.
#[derive(Debug, Clone, PartialEq)]
pub struct Clip {
    pub id: String,
    pub source: ClipSource,
    pub signals: Signals,
    /// Human action description (absent for queries).
    pub action: Option<String>,
    /// Human justification (absent for queries).
    pub justification: Option<String>,
    /// Behaviour class, where the data source knows it (synthetic clips).
    pub kind: Option<String>,
}

/// Why a [`Clip`] built in code could not be written to a manifest (the parser refuses
/// the same in a manifest's text).
#[derive(Debug, Clone, PartialEq)]
pub enum ClipProblem {
    /// A signal value is not finite or beyond its physical bound.
    Signal(BadSignal),
    /// An action or justification holds a reserved prompt marker.
    Text { field: &'static str, problem: String },
}

impl fmt::Display for ClipProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ClipProblem::Signal(bad) => write!(f, "field `signals.{}[{}]`: {}", bad.series, bad.index, bad.detail),
            ClipProblem::Text { field, problem } => write!(f, "field `{field}`: {problem}"),
        }
    }
}

impl std::error::Error for ClipProblem {}

impl Clip {
    /// Checks what the manifest parser checks of values rather than syntax: signals
    /// within [`SERIES_BOUNDS`], texts without reserved prompt markers.
    pub fn check(&self) -> std::result::Result<(), ClipProblem> {
        self.signals.check_bounds().map_err(ClipProblem::Signal)?;
        for (field, text) in [("action", &self.action), ("justification", &self.justification)] {
            if let Some(problem) = text.as_deref().and_then(check_prompt_text) {
                return Err(ClipProblem::Text { field, problem });
            }
        }
        Ok(())
    }
}

/// One clip of a manifest and the line it is on.
#[derive(Debug, Clone, PartialEq)]
pub struct ManifestLine {
    /// 1-based line number in the manifest file.
    pub line: usize,
    pub clip: Clip,
}

/// Reads a JSON Lines manifest. Blank lines are skipped; any invalid line is an error
/// naming `path:line` and the field.
pub fn read_manifest(path: &Path) -> Result<Vec<Clip>> {
    Ok(read_manifest_lines(path)?.into_iter().map(|l| l.clip).collect())
}

/// [`read_manifest`], keeping each clip's line number (for messages about the clip).
pub fn read_manifest_lines(path: &Path) -> Result<Vec<ManifestLine>> {
    let text = read_text(path, "manifest")?;
    let base = parent_dir(path);
    let mut clips = Vec::new();
    let mut seen_ids = std::collections::HashMap::new();
    for (index, line) in text.lines().enumerate() {
        let line_no = index + 1;
        if line.trim().is_empty() {
            continue;
        }
        let clip = parse_clip_json(line, base).with_context(|| format!("{}:{line_no}", path.display()))?;
        if let Some(first) = seen_ids.insert(clip.id.clone(), line_no) {
            bail!("{}:{line_no}: field `id`: duplicate id {:?} (first on line {first})", path.display(), clip.id);
        }
        clips.push(ManifestLine { line: line_no, clip });
    }
    Ok(clips)
}

/// Reads a single clip file (`--clip CLIP.json`): the same object as one manifest line,
/// possibly spread over several lines.
pub fn read_clip_file(path: &Path) -> Result<Clip> {
    let text = read_text(path, "clip file")?;
    parse_clip_json(&text, parent_dir(path)).with_context(|| format!("{}", path.display()))
}

/// Writes `clips` as a JSON Lines manifest at `path`, atomically. Paths are written
/// relative to the manifest's directory.
pub fn write_manifest_atomic(path: &Path, clips: &[Clip]) -> Result<()> {
    let base = parent_dir(path);
    let mut out = String::new();
    for clip in clips {
        let record = ClipRecord::new(clip, base)?;
        out.push_str(&serde_json::to_string(&record).context("cannot serialise clip")?);
        out.push('\n');
    }
    Ok(write_atomic(path, out.as_bytes())?)
}

/// Parses one clip object from JSON text; relative paths are joined onto `base`.
pub fn parse_clip_json(text: &str, base: &Path) -> Result<Clip> {
    let value: Value = serde_json::from_str(text).context("invalid JSON")?;
    let Value::Object(obj) = value else {
        bail!("expected a JSON object, got {}", type_name(&value));
    };
    parse_clip_object(&obj, base)
}

const KNOWN_FIELDS: [&str; 9] = ["id", "video", "start", "end", "frames", "signals", "action", "justification", "kind"];

fn parse_clip_object(obj: &Map<String, Value>, base: &Path) -> Result<Clip> {
    if let Some(unknown) = obj.keys().find(|k| !KNOWN_FIELDS.contains(&k.as_str())) {
        bail!("field `{unknown}`: unknown field (expected one of {KNOWN_FIELDS:?})");
    }
    let id = match obj.get("id") {
        Some(Value::String(s)) if !s.is_empty() => s.clone(),
        Some(Value::Number(n)) if n.is_i64() || n.is_u64() => n.to_string(),
        Some(other) => bail!("field `id`: expected a non-empty string or an integer, got {}", type_name(other)),
        None => bail!("field `id`: missing"),
    };
    let source = parse_source(obj, base)?;
    let signals = match obj.get("signals") {
        Some(Value::Object(s)) => parse_signals(s, &id)?,
        Some(other) => bail!("field `signals`: expected an object, got {}", type_name(other)),
        None => bail!("field `signals`: missing"),
    };
    Ok(Clip {
        source,
        signals,
        action: prompt_text(obj, "action", &id)?,
        justification: prompt_text(obj, "justification", &id)?,
        kind: optional_string(obj, "kind")?,
        id,
    })
}

/// An optional string that goes into prompts: it may not hold a reserved marker.
fn prompt_text(obj: &Map<String, Value>, field: &str, id: &str) -> Result<Option<String>> {
    let text = optional_string(obj, field)?;
    if let Some(problem) = text.as_deref().and_then(check_prompt_text) {
        bail!("field `{field}`: clip {id:?}: {problem}");
    }
    Ok(text)
}

fn parse_source(obj: &Map<String, Value>, base: &Path) -> Result<ClipSource> {
    let start = optional_time(obj, "start")?;
    let end = optional_time(obj, "end")?;
    match (obj.get("video"), obj.get("frames")) {
        (Some(_), Some(_)) => bail!("fields `video` and `frames`: give only one of them"),
        (None, None) => bail!("fields `video`/`frames`: one of them is required"),
        (Some(video), None) => {
            let Value::String(p) = video else {
                bail!("field `video`: expected a path string, got {}", type_name(video));
            };
            if let (Some(s), Some(e)) = (start, end) {
                if e <= s {
                    bail!("field `end`: {e} is not after `start` {s}");
                }
            }
            Ok(ClipSource::Video { path: resolve(base, p, "video")?, start, end })
        }
        (None, Some(frames)) => {
            if start.is_some() || end.is_some() {
                bail!("fields `start`/`end`: only a `video` clip has times; frames have none");
            }
            match frames {
                Value::String(dir) => Ok(ClipSource::FrameDir(resolve(base, dir, "frames")?)),
                Value::Array(items) if items.is_empty() => {
                    bail!("field `frames`: the list is empty")
                }
                Value::Array(items) => items
                    .iter()
                    .enumerate()
                    .map(|(i, item)| match item {
                        Value::String(p) => resolve(base, p, &format!("frames[{i}]")),
                        other => bail!("field `frames[{i}]`: expected a path string, got {}", type_name(other)),
                    })
                    .collect::<Result<Vec<_>>>()
                    .map(ClipSource::FrameFiles),
                other => {
                    bail!("field `frames`: expected a list of paths or a directory path, got {}", type_name(other))
                }
            }
        }
    }
}

fn resolve(base: &Path, path: &str, field: &str) -> Result<PathBuf> {
    if path.is_empty() {
        bail!("field `{field}`: empty path");
    }
    Ok(base.join(path))
}

fn optional_time(obj: &Map<String, Value>, field: &str) -> Result<Option<f64>> {
    match obj.get(field) {
        None | Some(Value::Null) => Ok(None),
        Some(Value::Number(n)) => {
            let t = n.as_f64().unwrap_or(f64::NAN);
            if !t.is_finite() || t < 0.0 {
                bail!("field `{field}`: expected seconds >= 0, got {n}");
            }
            Ok(Some(t))
        }
        Some(other) => bail!("field `{field}`: expected seconds (a number), got {}", type_name(other)),
    }
}

fn optional_string(obj: &Map<String, Value>, field: &str) -> Result<Option<String>> {
    match obj.get(field) {
        None | Some(Value::Null) => Ok(None),
        Some(Value::String(s)) => Ok(Some(s.clone())),
        Some(other) => bail!("field `{field}`: expected a string, got {}", type_name(other)),
    }
}

fn parse_signals(obj: &Map<String, Value>, id: &str) -> Result<Signals> {
    if let Some(unknown) = obj.keys().find(|k| !SERIES_NAMES.contains(&k.as_str())) {
        bail!("field `signals.{unknown}`: unknown series (expected {SERIES_NAMES:?})");
    }
    let series = |k: usize| -> Result<[f64; SERIES_LEN]> {
        let name = SERIES_NAMES[k];
        let field = format!("signals.{name}");
        let Some(value) = obj.get(name) else {
            bail!("field `{field}`: missing");
        };
        let Value::Array(items) = value else {
            bail!("field `{field}`: expected a list of {SERIES_LEN} numbers, got {}", type_name(value));
        };
        if items.len() != SERIES_LEN {
            bail!("field `{field}`: expected {SERIES_LEN} values, got {}", items.len());
        }
        let mut out = [0f64; SERIES_LEN];
        for (i, item) in items.iter().enumerate() {
            out[i] = match item.as_f64() {
                Some(v) if v.is_finite() => v,
                _ => bail!("field `{field}[{i}]`: expected a finite number, got {item}"),
            };
            if let Some(problem) = SERIES_BOUNDS[k].check(out[i]) {
                bail!("field `{field}[{i}]`: clip {id:?}: {problem}");
            }
        }
        Ok(out)
    };
    Ok(Signals { speed: series(0)?, curvature: series(1)?, acceleration: series(2)?, course: series(3)? })
}

fn type_name(value: &Value) -> &'static str {
    match value {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "a list",
        Value::Object(_) => "an object",
    }
}

/// The on-disk shape of one clip, fields in a fixed order.
#[derive(Serialize)]
struct ClipRecord<'a> {
    id: &'a str,
    #[serde(skip_serializing_if = "Option::is_none")]
    video: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    start: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    end: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    frames: Option<Value>,
    signals: SignalsRecord<'a>,
    #[serde(skip_serializing_if = "Option::is_none")]
    action: Option<&'a str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    justification: Option<&'a str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    kind: Option<&'a str>,
}

#[derive(Serialize)]
struct SignalsRecord<'a> {
    speed: &'a [f64; SERIES_LEN],
    curvature: &'a [f64; SERIES_LEN],
    acceleration: &'a [f64; SERIES_LEN],
    course: &'a [f64; SERIES_LEN],
}

impl<'a> ClipRecord<'a> {
    /// The record of `clip`, which must pass [`Clip::check`], so that what is written
    /// reads back.
    fn new(clip: &'a Clip, base: &Path) -> Result<Self> {
        clip.check().with_context(|| format!("clip {:?}", clip.id))?;
        let rel = |p: &Path| -> Result<String> {
            relative_to(p, base)?
                .to_str()
                .map(str::to_owned)
                .with_context(|| format!("clip {}: path {} is not valid UTF-8", clip.id, p.display()))
        };
        let (mut video, mut start, mut end, mut frames) = (None, None, None, None);
        match &clip.source {
            ClipSource::Video { path, start: s, end: e } => {
                video = Some(rel(path)?);
                start = *s;
                end = *e;
            }
            ClipSource::FrameDir(dir) => frames = Some(Value::String(rel(dir)?)),
            ClipSource::FrameFiles(files) => {
                frames = Some(Value::Array(files.iter().map(|f| rel(f).map(Value::String)).collect::<Result<_>>()?))
            }
        }
        Ok(ClipRecord {
            id: &clip.id,
            video,
            start,
            end,
            frames,
            signals: SignalsRecord {
                speed: &clip.signals.speed,
                curvature: &clip.signals.curvature,
                acceleration: &clip.signals.acceleration,
                course: &clip.signals.course,
            },
            action: clip.action.as_deref(),
            justification: clip.justification.as_deref(),
            kind: clip.kind.as_deref(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SIGNALS: &str = r#""signals": {"speed": [1,2,3,4,5,6,7,8], "curvature": [0,0,0,0,0,0,0,0.5],
        "acceleration": [0.1,0.2,0.3,0.4,0.5,0.6,0.7,0.8], "course": [0,1,2,3,4,5,6,-7.5]}"#;

    fn line(rest: &str) -> String {
        format!("{{{rest}, {}}}", SIGNALS.replace('\n', " "))
    }

    fn err_of(manifest: &str) -> String {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.jsonl");
        std::fs::write(&path, manifest).unwrap();
        format!("{:#}", read_manifest(&path).unwrap_err())
    }

    #[test]
    fn reads_video_and_frames_clips_relative_to_the_manifest() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.jsonl");
        let text = format!(
            "{}\n\n{}\n",
            line(r#""id": 7, "video": "v/clip.mp4", "start": 1.5, "end": 4, "action": "a", "justification": "j""#),
            line(r#""id": "q", "frames": ["f/0.png", "f/1.png"]"#),
        );
        std::fs::write(&path, text).unwrap();
        let clips = read_manifest(&path).unwrap();
        assert_eq!(clips.len(), 2);
        assert_eq!(clips[0].id, "7");
        assert_eq!(
            clips[0].source,
            ClipSource::Video { path: dir.path().join("v/clip.mp4"), start: Some(1.5), end: Some(4.0) }
        );
        assert_eq!(clips[0].action.as_deref(), Some("a"));
        assert_eq!(clips[0].signals.target_speed(), 8.0);
        assert_eq!(clips[0].signals.target_course(), -7.5);
        assert_eq!(
            clips[1].source,
            ClipSource::FrameFiles(vec![dir.path().join("f/0.png"), dir.path().join("f/1.png")])
        );
        assert_eq!(clips[1].action, None);
    }

    #[test]
    fn round_trips_through_an_atomic_write_in_another_directory() {
        let dir = tempfile::tempdir().unwrap();
        let src = dir.path().join("m.jsonl");
        std::fs::write(&src, line(r#""id": "x", "video": "clips/a.mp4", "end": 2.5"#)).unwrap();
        let clips = read_manifest(&src).unwrap();
        std::fs::create_dir(dir.path().join("out")).unwrap();
        let dst = dir.path().join("out/m2.jsonl");
        write_manifest_atomic(&dst, &clips).unwrap();
        let written = std::fs::read_to_string(&dst).unwrap();
        assert!(written.contains(r#""video":"../clips/a.mp4""#), "{written}");
        assert!(written.starts_with(r#"{"id":"x","video""#), "{written}");
        let again = read_manifest(&dst).unwrap();
        assert_eq!(again[0].signals, clips[0].signals);
        assert_eq!(
            crate::paths::absolute_normalised(match &again[0].source {
                ClipSource::Video { path, .. } => path,
                _ => unreachable!(),
            })
            .unwrap(),
            dir.path().join("clips/a.mp4")
        );
    }

    #[test]
    fn errors_name_line_and_field() {
        let good = line(r#""id": "a", "video": "a.mp4""#);
        let cases = [
            (line(r#""id": 1.5, "video": "a.mp4""#), "m.jsonl:2: field `id`"),
            (line(r#""id": "b""#), "m.jsonl:2: fields `video`/`frames`"),
            (line(r#""id": "b", "video": "a.mp4", "frames": []"#), "only one"),
            (line(r#""id": "b", "frames": []"#), "field `frames`: the list is empty"),
            (line(r#""id": "b", "frames": ["a.png", 3]"#), "field `frames[1]`"),
            (line(r#""id": "b", "video": "a.mp4", "start": 5, "end": 2"#), "field `end`"),
            (line(r#""id": "b", "video": "a.mp4", "start": -1"#), "field `start`"),
            (line(r#""id": "b", "frames": "d", "start": 1"#), "only a `video` clip has times"),
            (line(r#""id": "b", "video": "a.mp4", "vidoe": 1"#), "field `vidoe`: unknown"),
            (line(r#""id": "b", "video": "a.mp4", "action": 3"#), "field `action`"),
            (line(r#""id": "a", "video": "b.mp4""#), "field `id`: duplicate id \"a\" (first on line 1)"),
            (r#"{"id": "b", "video": "a.mp4"}"#.to_string(), "field `signals`: missing"),
            ("[1, 2]".to_string(), "m.jsonl:2: expected a JSON object"),
            ("{\"id\": ".to_string(), "m.jsonl:2: invalid JSON"),
        ];
        for (bad, expected) in cases {
            let err = err_of(&format!("{good}\n{bad}\n"));
            assert!(err.contains(expected), "expected {expected:?} in {err:?}");
        }
    }

    #[test]
    fn signal_errors_name_the_series_and_index() {
        let base = r#"{"id": "b", "video": "a.mp4", "signals": {SIG}}"#;
        let full = r#""curvature": [0,0,0,0,0,0,0,0], "acceleration": [0,0,0,0,0,0,0,0], "course": [0,0,0,0,0,0,0,0]"#;
        let cases = [
            (format!(r#""speed": [1,2,3], {full}"#), "field `signals.speed`: expected 8 values, got 3"),
            (format!(r#""speed": [1,2,3,4,5,6,7,"x"], {full}"#), "field `signals.speed[7]`"),
            (full.to_string(), "field `signals.speed`: missing"),
            (format!(r#""speed": [0,0,0,0,0,0,0,0], "sped": [], {full}"#), "field `signals.sped`"),
        ];
        for (sig, expected) in cases {
            let err = err_of(&base.replace("SIG", &sig));
            assert!(err.contains(expected), "expected {expected:?} in {err:?}");
        }
    }

    #[test]
    fn clip_file_may_span_several_lines() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("clip.json");
        std::fs::write(&path, line("\"id\": \"q\",\n \"frames\": \"frames_dir\"").replace(", ", ",\n")).unwrap();
        let clip = read_clip_file(&path).unwrap();
        assert_eq!(clip.source, ClipSource::FrameDir(dir.path().join("frames_dir")));
        std::fs::write(&path, "{\"id\": \"q\"}").unwrap();
        let err = format!("{:#}", read_clip_file(&path).unwrap_err());
        assert!(err.contains("clip.json") && err.contains("`video`/`frames`"), "{err}");
    }
}
