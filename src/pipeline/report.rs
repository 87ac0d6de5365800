//! A self-contained HTML page of RA-ICL results (`--report`, `ragdrive demo`): per query its
//! frames, the retrieved examples' frames and texts with their similarities, and the
//! answers beside the ground truth. Frames are embedded as PNG data URIs, so the page is
//! one file that opens anywhere.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use base64::Engine as _;

use ragdrive_data::frames::PreprocessConfig;
use ragdrive_data::manifest::Clip;
use ragdrive_data::prompt::control_answer;
use ragdrive_memory::Memory;

use super::open::Pipeline;
use super::scheduler::{Inference, Query};
use ragdrive_core::atomic::write_atomic;

/// `[T, S, S, 3]` RGB frames of one clip.
pub struct Filmstrip<'a> {
    pub frames: &'a [u8],
    pub count: usize,
    pub size: usize,
}

/// The human answers of a query, when known.
#[derive(Clone, Debug, Default)]
pub struct GroundTruth {
    pub action: Option<String>,
    pub justification: Option<String>,
    pub control: Option<String>,
}

impl GroundTruth {
    /// A clip's own answers; the control answer only if its signals hold the 8th (target)
    /// values.
    pub fn of_clip(clip: &Clip, target_known: bool) -> Self {
        GroundTruth {
            action: clip.action.clone(),
            justification: clip.justification.clone(),
            control: target_known.then(|| control_answer(&clip.signals)),
        }
    }
}

pub struct ReportItem<'a> {
    pub title: String,
    pub query: Filmstrip<'a>,
    /// The examples' frames, in the order of `inference.examples`.
    pub examples: Vec<Filmstrip<'a>>,
    pub inference: &'a Inference,
    pub truth: GroundTruth,
}

impl<'a> ReportItem<'a> {
    /// The item of one query; `examples` are its examples' frames ([`example_frames`]),
    /// which have the query's geometry.
    pub fn new(
        title: String,
        query: &'a Query,
        examples: &'a [Vec<u8>],
        inference: &'a Inference,
        truth: GroundTruth,
    ) -> Self {
        let (count, size) = (query.frames.num_frames(), query.frames.size());
        ReportItem {
            title,
            query: Filmstrip { frames: query.frames.frames_u8(), count, size },
            examples: examples.iter().map(|f| Filmstrip { frames: f, count, size }).collect(),
            inference,
            truth,
        }
    }
}

/// The stored frames of an inference's examples (none without a memory).
pub fn example_frames(memory: Option<&Memory>, inference: &Inference) -> Result<Vec<Vec<u8>>> {
    let Some(memory) = memory else {
        return Ok(Vec::new());
    };
    inference.examples.iter().map(|e| Ok(memory.frames(e.index)?.data)).collect()
}

/// Where a report's frames come from: each clip's own files, prepared as the model's tower
/// prepares them, and its examples' frames as the memory stores them.
pub struct ReportFrames<'a> {
    pub preprocess: PreprocessConfig,
    /// `None` without retrieval (no examples).
    pub memory: Option<&'a Memory>,
}

impl<'a> ReportFrames<'a> {
    /// The frames of the queries and examples `pipeline` runs.
    pub fn of(pipeline: &'a Pipeline) -> Self {
        Self { preprocess: pipeline.model.preprocess(), memory: pipeline.memory.as_ref() }
    }
}

/// The page of every clip of a test set with its result in `results` (frames reloaded
/// from the clips' sources and the memory).
pub fn write_clips_report(
    path: &Path,
    title: &str,
    summary: &str,
    frames: &ReportFrames,
    clips: &[&Clip],
    results: &HashMap<&str, &Inference>,
) -> Result<()> {
    let result = |clip: &Clip| {
        results.get(clip.id.as_str()).copied().with_context(|| format!("clip {:?} has no result", clip.id))
    };
    let mut loaded = Vec::new();
    for clip in clips {
        let query = Query::load(clip, &frames.preprocess)?;
        let examples = example_frames(frames.memory, result(clip)?)?;
        loaded.push((query, examples));
    }
    let items = clips
        .iter()
        .zip(&loaded)
        .map(|(clip, (query, examples))| {
            Ok(ReportItem::new(clip.id.clone(), query, examples, result(clip)?, GroundTruth::of_clip(clip, true)))
        })
        .collect::<Result<Vec<_>>>()?;
    write_report(path, title, summary, &items)
}

/// Frames side by side as one PNG data URI, each at most 128 px (nearest-neighbour).
fn filmstrip_uri(strip: &Filmstrip) -> Result<String> {
    let step = strip.size.div_ceil(128).max(1);
    let side = strip.size / step;
    let (w, h) = ((side * strip.count) as u32, side as u32);
    let mut img = image::RgbImage::new(w, h);
    for f in 0..strip.count {
        let frame = &strip.frames[f * strip.size * strip.size * 3..(f + 1) * strip.size * strip.size * 3];
        for y in 0..side {
            for x in 0..side {
                let p = ((y * step) * strip.size + x * step) * 3;
                img.put_pixel((f * side + x) as u32, y as u32, image::Rgb([frame[p], frame[p + 1], frame[p + 2]]));
            }
        }
    }
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).context("encoding a filmstrip PNG")?;
    Ok(format!("data:image/png;base64,{}", base64::engine::general_purpose::STANDARD.encode(png)))
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

const STYLE: &str = "body{font-family:system-ui,sans-serif;margin:2em;max-width:1100px;color:#222}\
h2{margin-top:2em;border-bottom:1px solid #ccc}img{image-rendering:pixelated;height:96px;display:block;margin:.3em 0}\
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ddd;padding:.3em .6em;vertical-align:top;text-align:left}\
.ex{background:#f6f6f6;padding:.5em;margin:.4em 0}.small{color:#666;font-size:.85em}";

/// Writes the page atomically.
pub fn write_report(path: &Path, title: &str, summary: &str, items: &[ReportItem]) -> Result<()> {
    let mut html = String::new();
    write!(html, "<!doctype html><html><head><meta charset=\"utf-8\"><title>{}</title><style>{STYLE}</style></head><body><h1>{}</h1><p>{}</p>", esc(title), esc(title), esc(summary))?;
    for item in items {
        let inf = item.inference;
        write!(
            html,
            "<h2>{}</h2><img src=\"{}\" alt=\"query frames\">",
            esc(&item.title),
            filmstrip_uri(&item.query)?
        )?;
        if inf.examples.is_empty() {
            html.push_str("<p class=\"small\">no retrieval (the base model without examples)</p>");
        }
        for (n, (ex, strip)) in inf.examples.iter().zip(&item.examples).enumerate() {
            write!(
                html,
                "<div class=\"ex\"><b>Example {n}</b>: {} (similarity {:.4}{})<img src=\"{}\" alt=\"example frames\"><div>action: {}</div><div>justification: {}</div></div>",
                esc(&ex.id),
                ex.similarity,
                if ex.cached { ", video from cache" } else { "" },
                filmstrip_uri(strip)?,
                esc(&ex.action),
                esc(&ex.justification)
            )?;
        }
        let truth =
            |t: &Option<String>| t.as_deref().map(esc).unwrap_or_else(|| "<span class=\"small\">unknown</span>".into());
        write!(
            html,
            "<table><tr><th></th><th>ragdrive</th><th>ground truth</th></tr><tr><th>action</th><td>{}</td><td>{}</td></tr>\
             <tr><th>justification</th><td>{}</td><td>{}</td></tr><tr><th>control</th><td>{}</td><td>{}</td></tr></table>",
            esc(&inf.action),
            truth(&item.truth.action),
            esc(&inf.justification),
            truth(&item.truth.justification),
            esc(&inf.control),
            truth(&item.truth.control)
        )?;
        let t = &inf.timings;
        write!(
            html,
            "<p class=\"small\">prompt {} positions ({} text tokens + {} videos x {} rows) of {}; video {:.3} s, retrieval {:.3} s, example videos {:.3} s, prefill {:.3} s, decode {:.3} s ({} tokens, {:.1} tokens/s), total {:.3} s</p>",
            inf.prompt.positions,
            inf.prompt.text_tokens,
            inf.prompt.videos,
            inf.prompt.rows_per_video,
            inf.prompt.context,
            t.query_video_s,
            t.retrieval_s,
            t.example_videos_s,
            t.prefill_s,
            t.decode_s,
            t.generated_tokens,
            t.decode_tokens_per_s,
            t.total_s
        )?;
        if let Some(g) = &t.gpu {
            write!(
                html,
                "<p class=\"small\">GPU time (timestamp queries): video {:.3} s, retrieval {:.3} s, example videos {:.3} s, prefill {:.3} s, decode {:.3} s</p>",
                g.query_video_s, g.retrieval_s, g.example_videos_s, g.prefill_s, g.decode_s
            )?;
        }
    }
    html.push_str("</body></html>\n");
    Ok(write_atomic(path, html.as_bytes())?)
}
