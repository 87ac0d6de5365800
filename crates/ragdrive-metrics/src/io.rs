//! Prediction and reference files: a JSON list of
//! `{"image_id": str|int, "caption": str}` (RAG-Driver's output format).
//! A reference file may hold several entries with the same id.

use std::collections::HashMap;
use std::path::Path;

use anyhow::{bail, Context, Result};
use serde::Deserialize;

#[derive(Deserialize)]
#[serde(untagged)]
enum RawId {
    Text(String),
    Number(serde_json::Number),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEntry {
    image_id: RawId,
    caption: String,
}

/// Captions grouped by id, ids in order of first appearance.
#[derive(Debug, Clone, Default)]
pub struct CaptionFile {
    pub ids: Vec<String>,
    pub captions: HashMap<String, Vec<String>>,
}

/// Reads a caption file; integer ids become their decimal text.
pub fn read_caption_file(path: &Path) -> Result<CaptionFile> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let entries: Vec<serde_json::Value> = serde_json::from_str(&text).with_context(|| {
        format!("{}: expected a JSON list of {{\"image_id\", \"caption\"}} objects", path.display())
    })?;
    let mut file = CaptionFile::default();
    for (index, value) in entries.into_iter().enumerate() {
        let entry: RawEntry = serde_json::from_value(value).with_context(|| {
            format!("{} entry {index}: needs \"image_id\" (string or integer) and \"caption\" (string)", path.display())
        })?;
        let id = match entry.image_id {
            RawId::Text(s) => s,
            RawId::Number(n) if n.is_i64() || n.is_u64() => n.to_string(),
            RawId::Number(n) => bail!("{} entry {index}: image_id {n} is not an integer", path.display()),
        };
        let slot = file.captions.entry(id.clone()).or_default();
        if slot.is_empty() {
            file.ids.push(id);
        }
        slot.push(entry.caption);
    }
    Ok(file)
}

/// Up to five ids, for error messages.
fn sample(ids: &[&String]) -> String {
    let shown: Vec<&str> = ids.iter().take(5).map(|s| s.as_str()).collect();
    let more = if ids.len() > 5 { format!(" and {} more", ids.len() - 5) } else { String::new() };
    format!("{}{more}", shown.join(", "))
}

/// One prediction and its references per id, in reference-file order.
/// Fails when an id lacks a prediction or a reference, or when a prediction
/// file gives an id twice.
pub fn pair_up(
    pred: &CaptionFile,
    reference: &CaptionFile,
    pred_path: &Path,
    ref_path: &Path,
) -> Result<Vec<(String, String, Vec<String>)>> {
    let missing_pred: Vec<&String> = reference.ids.iter().filter(|id| !pred.captions.contains_key(*id)).collect();
    let missing_ref: Vec<&String> = pred.ids.iter().filter(|id| !reference.captions.contains_key(*id)).collect();
    let doubled: Vec<&String> = pred.ids.iter().filter(|id| pred.captions[*id].len() > 1).collect();
    if !missing_pred.is_empty() {
        bail!(
            "{} has no prediction for {} id(s) of {}: {}",
            pred_path.display(),
            missing_pred.len(),
            ref_path.display(),
            sample(&missing_pred)
        );
    }
    if !missing_ref.is_empty() {
        bail!(
            "{} has no reference for {} predicted id(s): {}",
            ref_path.display(),
            missing_ref.len(),
            sample(&missing_ref)
        );
    }
    if !doubled.is_empty() {
        bail!("{} gives several predictions for {} id(s): {}", pred_path.display(), doubled.len(), sample(&doubled));
    }
    if reference.ids.is_empty() {
        bail!("{} holds no captions", ref_path.display());
    }
    Ok(reference
        .ids
        .iter()
        .map(|id| (id.clone(), pred.captions[id][0].clone(), reference.captions[id].clone()))
        .collect())
}
