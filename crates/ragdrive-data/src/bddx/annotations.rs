//! BDD-X annotation CSV (`BDD-X-Annotations_v1.csv`): one row per video with `Input.Video`
//! (the video's URL) and, for k = 1..15, `Answer.{k}start`, `Answer.{k}end` (seconds from
//! the video start), `Answer.{k}action`, `Answer.{k}justification`.
//!
//! As in ADAPT's `prep_cap.py`, a segment is used only when all four of its fields are
//! non-empty. (ADAPT loops `range(maxItems - 1)`, i.e. k = 1..14 only; all 15 are read
//! here.) Rows with an empty `Input.Video` are skipped.

use crate::textfile::strip_bom;
use anyhow::{bail, Context, Result};
use std::path::Path;

/// Annotated segments per row.
pub const MAX_SEGMENTS: usize = 15;

/// One annotated segment of a video.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// 1-based segment number k of `Answer.{k}...`.
    pub number: usize,
    pub start: f64,
    pub end: f64,
    pub action: String,
    pub justification: String,
}

/// One CSV row: a video and its annotated segments.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoAnnotation {
    /// 1-based line of the row in the CSV (the header is line 1).
    pub line: u64,
    pub url: String,
    /// The URL's file name without extension, e.g. `06d501fd-a9ffc960`.
    pub video_name: String,
    pub segments: Vec<Segment>,
}

/// What reading the CSV skipped, for the import summary.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CsvSkips {
    pub rows_without_video: usize,
    /// (line, k, reason) of segments that had some but not all fields, or bad times.
    pub bad_segments: Vec<(u64, usize, String)>,
}

/// Reads the annotation CSV. A missing `Input.Video` column or an unreadable row is an
/// error naming the line; incomplete segments are skipped and reported in [`CsvSkips`].
pub fn read_annotations(path: &Path) -> Result<(Vec<VideoAnnotation>, CsvSkips)> {
    let file = std::fs::read(path).with_context(|| format!("cannot read annotation CSV {}", path.display()))?;
    let bytes = strip_bom(&file);
    // 1-based line where a record starting at `byte` begins: the reader may stop between
    // `\r` and `\n` of the previous terminator, so line breaks at `byte` are skipped.
    let line_of = |byte: u64| {
        let mut start = byte as usize;
        while start < bytes.len() && matches!(bytes[start], b'\r' | b'\n') {
            start += 1;
        }
        1 + bytes[..start].iter().filter(|b| **b == b'\n').count() as u64
    };
    let mut reader = csv::ReaderBuilder::new().flexible(true).from_reader(bytes);
    let headers = reader.headers().with_context(|| format!("{}: cannot read the header line", path.display()))?.clone();
    let column = |name: &str| headers.iter().position(|h| h.trim() == name);
    let video_col =
        column("Input.Video").with_context(|| format!("{}: no `Input.Video` column in the header", path.display()))?;
    let segment_cols: Vec<[Option<usize>; 4]> = (1..=MAX_SEGMENTS)
        .map(|k| ["start", "end", "action", "justification"].map(|f| column(&format!("Answer.{k}{f}"))))
        .collect();

    let mut videos = Vec::new();
    let mut skips = CsvSkips::default();
    // Each record starts where the previous one (or the header) ended.
    let mut record_start = reader.position().byte();
    let mut record = csv::StringRecord::new();
    loop {
        let line = line_of(record_start);
        let more =
            reader.read_record(&mut record).with_context(|| format!("{}:{line}: malformed CSV row", path.display()))?;
        if !more {
            break;
        }
        record_start = reader.position().byte();
        let field = |col: Option<usize>| col.and_then(|c| record.get(c)).map(str::trim).unwrap_or("");
        let url = field(Some(video_col));
        if url.is_empty() {
            skips.rows_without_video += 1;
            continue;
        }
        let mut segments = Vec::new();
        for (index, cols) in segment_cols.iter().enumerate() {
            let k = index + 1;
            let [start, end, action, justification] = cols.map(field);
            let present = [start, end, action, justification].iter().filter(|v| !v.is_empty()).count();
            if present == 0 {
                continue;
            }
            if present < 4 {
                skips.bad_segments.push((line, k, "some of start/end/action/justification are empty".into()));
                continue;
            }
            match (parse_seconds(start), parse_seconds(end)) {
                (Ok(s), Ok(e)) if e > s => segments.push(Segment {
                    number: k,
                    start: s,
                    end: e,
                    action: action.to_string(),
                    justification: justification.to_string(),
                }),
                (Ok(s), Ok(e)) => skips.bad_segments.push((line, k, format!("end {e} is not after start {s}"))),
                (Err(e), _) | (_, Err(e)) => skips.bad_segments.push((line, k, format!("{e:#}"))),
            }
        }
        let video_name = video_name(url).with_context(|| format!("{}:{line}", path.display()))?;
        videos.push(VideoAnnotation { line, url: url.to_string(), video_name, segments });
    }
    Ok((videos, skips))
}

/// Seconds as a number (`12`, `3.5`) or `m:ss`.
fn parse_seconds(text: &str) -> Result<f64> {
    let value = match text.split_once(':') {
        Some((m, s)) => m.trim().parse::<f64>().ok().zip(s.trim().parse::<f64>().ok()).map(|(m, s)| m * 60.0 + s),
        None => text.parse::<f64>().ok(),
    };
    match value {
        Some(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => bail!("time {text:?} is not a number of seconds"),
    }
}

fn video_name(url: &str) -> Result<String> {
    let file = url.rsplit('/').next().unwrap_or(url);
    let stem = file.rsplit_once('.').map_or(file, |(stem, _)| stem);
    if stem.is_empty() {
        bail!("`Input.Video` {url:?} names no video file");
    }
    Ok(stem.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_and_names() {
        assert_eq!(parse_seconds("12").unwrap(), 12.0);
        assert_eq!(parse_seconds("1:05").unwrap(), 65.0);
        assert!(parse_seconds("soon").is_err());
        assert!(parse_seconds("-1").is_err());
        assert_eq!(video_name("https://host/bucket/06d501fd-a9ffc960.mov").unwrap(), "06d501fd-a9ffc960");
    }
}
