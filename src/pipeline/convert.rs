//! `ragdrive convert`: a model directory rewritten with safetensors weights (docs/checkpoints.md,
//! "Converting to safetensors"). The weights are read through [`WeightStore::open_dir`] (any
//! format it reads, PyTorch `.bin` included) and written as `model.safetensors`, or as
//! `model-0000i-of-0000n.safetensors` shards of at most the shard size with
//! `model.safetensors.index.json` (transformers' names and index format); the directory's
//! other regular files (configs, tokenizer) are copied. The new directory is built beside the
//! destination under a temporary name and renamed into place once every file is synced, so
//! the destination is complete or absent; an existing non-empty destination is replaced only
//! when asked (`force`).

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::{self, File};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use ragdrive_core::atomic::{parent_dir, sync_dir, TMP_PREFIX};
use safetensors::{Dtype, View};

use crate::progress::Progress;
use crate::weights::WeightStore;

/// transformers' default `max_shard_size` for `save_pretrained`.
pub const DEFAULT_SHARD_BYTES: u64 = 5_000_000_000;

pub const INDEX_FILE: &str = "model.safetensors.index.json";

/// A size such as `5GB`, `500MB`, `2GiB` or `1000000` (bytes): decimal units as transformers'
/// `max_shard_size` (KB, MB, GB = 10^3, 10^6, 10^9), binary ones with `i` (KiB, MiB, GiB).
pub fn parse_size(text: &str) -> Result<u64> {
    let t = text.trim();
    let split = t.find(|c: char| !c.is_ascii_digit()).unwrap_or(t.len());
    let (digits, unit) = t.split_at(split);
    let scale: u64 = match unit.trim().to_ascii_uppercase().as_str() {
        "" | "B" => 1,
        "KB" => 1_000,
        "MB" => 1_000_000,
        "GB" => 1_000_000_000,
        "KIB" => 1 << 10,
        "MIB" => 1 << 20,
        "GIB" => 1 << 30,
        other => bail!("size `{text}`: unknown unit `{other}` (B, KB, MB, GB, KiB, MiB, GiB)"),
    };
    let n: u64 =
        digits.parse().with_context(|| format!("size `{text}`: expected a whole number and a unit, e.g. 5GB"))?;
    match n.checked_mul(scale) {
        Some(0) | None => bail!("size `{text}`: must be at least one byte and fit in 64 bits"),
        Some(bytes) => Ok(bytes),
    }
}

#[derive(Debug, Clone)]
pub struct ConvertOptions {
    /// The largest shard, in bytes (a tensor larger than this gets a shard of its own).
    pub shard_bytes: u64,
    /// Replace a destination that exists and is not empty.
    pub force: bool,
}

/// What was written.
#[derive(Debug)]
pub struct Converted {
    /// The weight files written (shards, then the index if any), relative to the destination.
    pub weight_files: Vec<String>,
    /// The other files copied.
    pub copied: Vec<String>,
    /// Subdirectories of the source that were not copied (e.g. an original layout's tower:
    /// convert it on its own).
    pub skipped_dirs: Vec<PathBuf>,
    pub tensors: usize,
    pub bytes: u64,
}

/// One tensor as the safetensors writer sees it, read from the store when written.
struct Tensor<'a> {
    store: &'a WeightStore,
    name: &'a str,
    dtype: Dtype,
    shape: Vec<usize>,
    len: usize,
    progress: &'a dyn Progress,
}

impl View for &Tensor<'_> {
    fn dtype(&self) -> Dtype {
        self.dtype
    }
    fn shape(&self) -> &[usize] {
        &self.shape
    }
    /// Called once per tensor as its file is written: the one step of progress it is.
    fn data(&self) -> Cow<'_, [u8]> {
        let tensor = self.store.bytes(self.name).expect("a listed tensor of an opened store");
        self.progress.advance(1, self.name);
        tensor.bytes
    }
    fn data_len(&self) -> usize {
        self.len
    }
}

/// The shards of `tensors` (in order): each at most `max` bytes unless one tensor alone is more.
fn shards<'a, 'b>(tensors: &'b [Tensor<'a>], max: u64) -> Vec<&'b [Tensor<'a>]> {
    let mut out = Vec::new();
    let (mut start, mut size) = (0, 0u64);
    for (i, t) in tensors.iter().enumerate() {
        if i > start && size + t.len as u64 > max {
            out.push(&tensors[start..i]);
            (start, size) = (i, 0);
        }
        size += t.len as u64;
    }
    out.push(&tensors[start..]);
    out
}

/// Whether `name` is a weight file or index, by transformers' names, that the converted
/// directory replaces.
fn is_weights(name: &str) -> bool {
    name == "model.safetensors"
        || (name.starts_with("model-") && name.ends_with(".safetensors"))
        || name == INDEX_FILE
        || (name.starts_with("pytorch_model") && (name.ends_with(".bin") || name.ends_with(".bin.index.json")))
}

fn sync_file(path: &Path) -> Result<()> {
    File::open(path).and_then(|f| f.sync_all()).with_context(|| format!("syncing {}", path.display()))
}

/// Writes the weights and copies of the other files of `src` into the empty directory `tmp`.
fn write_dir(src: &Path, tmp: &Path, options: &ConvertOptions, progress: &dyn Progress) -> Result<Converted> {
    let store = WeightStore::open_dir(src)?;
    let mut names: Vec<&str> = store.names().collect();
    names.sort_unstable();
    let tensors: Vec<Tensor> = names
        .iter()
        .map(|&name| Tensor {
            store: &store,
            name,
            dtype: store.dtype(name).expect("a listed tensor"),
            shape: store.shape(name).expect("a listed tensor"),
            len: store.byte_len(name).expect("a listed tensor"),
            progress,
        })
        .collect();
    let total: u64 = tensors.iter().map(|t| t.len as u64).sum();
    let parts = shards(&tensors, options.shard_bytes);
    let metadata = Some([("format".to_string(), "pt".to_string())].into());
    let mut weight_files = Vec::new();
    let mut weight_map = BTreeMap::new();
    progress.start("converting", tensors.len() as u64);
    for (i, part) in parts.iter().enumerate() {
        let file = match parts.len() {
            1 => "model.safetensors".to_string(),
            n => format!("model-{:05}-of-{n:05}.safetensors", i + 1),
        };
        let path = tmp.join(&file);
        let written = safetensors::serialize_to_file(part.iter().map(|t| (t.name, t)), metadata.clone(), &path);
        if let Err(e) = written {
            progress.finish();
            bail!("writing {}: {e}", path.display());
        }
        sync_file(&path)?;
        weight_map.extend(part.iter().map(|t| (t.name.to_string(), file.clone())));
        weight_files.push(file);
    }
    progress.finish();
    if parts.len() > 1 {
        let index = serde_json::json!({ "metadata": { "total_size": total }, "weight_map": weight_map });
        let path = tmp.join(INDEX_FILE);
        fs::write(&path, serde_json::to_string_pretty(&index)? + "\n")
            .with_context(|| format!("writing {}", path.display()))?;
        sync_file(&path)?;
        weight_files.push(INDEX_FILE.to_string());
    }
    let (mut copied, mut skipped_dirs) = (Vec::new(), Vec::new());
    let mut entries: Vec<_> = fs::read_dir(src)
        .with_context(|| format!("reading directory {}", src.display()))?
        .collect::<std::io::Result<_>>()
        .with_context(|| format!("reading directory {}", src.display()))?;
    entries.sort_by_key(|e| e.file_name());
    for entry in entries {
        let name = entry.file_name().to_string_lossy().into_owned();
        let path = entry.path();
        if path.is_dir() {
            skipped_dirs.push(path);
        } else if !is_weights(&name) && !store.files().contains(&path) {
            fs::copy(&path, tmp.join(&name)).with_context(|| format!("copying {}", path.display()))?;
            sync_file(&tmp.join(&name))?;
            copied.push(name);
        }
    }
    sync_dir(tmp)?;
    Ok(Converted { weight_files, copied, skipped_dirs, tensors: tensors.len(), bytes: total })
}

/// Converts the model directory `src` into `dst` (see the module doc).
pub fn convert(src: &Path, dst: &Path, options: &ConvertOptions, progress: &dyn Progress) -> Result<Converted> {
    let same = fs::canonicalize(src).ok().zip(fs::canonicalize(dst).ok()).is_some_and(|(a, b)| a == b);
    if same {
        bail!("--out {} is the model directory itself; choose another directory", dst.display());
    }
    let occupied = fs::read_dir(dst).map(|mut d| d.next().is_some()).unwrap_or(false);
    if occupied && !options.force {
        bail!("{} exists and is not empty; pass --force to replace it, or choose another --out", dst.display());
    }
    if dst.exists() && !dst.is_dir() {
        bail!("{} exists and is not a directory", dst.display());
    }
    let name = dst.file_name().with_context(|| format!("--out {}: names no directory", dst.display()))?;
    let parent = parent_dir(dst);
    fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    let tmp = parent.join(format!("{TMP_PREFIX}{}.{}", name.to_string_lossy(), std::process::id()));
    let _ = fs::remove_dir_all(&tmp);
    fs::create_dir(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    let converted = match write_dir(src, &tmp, options, progress) {
        Ok(c) => c,
        Err(e) => {
            let _ = fs::remove_dir_all(&tmp);
            return Err(e);
        }
    };
    if dst.exists() {
        let old = parent.join(format!("{TMP_PREFIX}{}.{}.old", name.to_string_lossy(), std::process::id()));
        fs::rename(dst, &old).with_context(|| format!("moving the old {} aside", dst.display()))?;
        fs::rename(&tmp, dst).with_context(|| format!("renaming {} to {}", tmp.display(), dst.display()))?;
        fs::remove_dir_all(&old)
            .with_context(|| format!("removing the old {} (now {})", dst.display(), old.display()))?;
    } else {
        fs::rename(&tmp, dst).with_context(|| format!("renaming {} to {}", tmp.display(), dst.display()))?;
    }
    sync_dir(parent)?;
    Ok(converted)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_like_transformers() {
        assert_eq!(parse_size("5GB").unwrap(), 5_000_000_000);
        assert_eq!(parse_size("200MB").unwrap(), 200_000_000);
        assert_eq!(parse_size("64kb").unwrap(), 64_000);
        assert_eq!(parse_size("2GiB").unwrap(), 2 << 30);
        assert_eq!(parse_size("4096").unwrap(), 4096);
        for bad in ["", "GB", "5XB", "0MB", "-1GB", "99999999999GB", "1.5GB"] {
            assert!(parse_size(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn weight_files_are_recognised() {
        for w in ["model.safetensors", "model-00001-of-00002.safetensors", INDEX_FILE, "pytorch_model.bin"] {
            assert!(is_weights(w), "{w}");
        }
        for other in ["pytorch_model.bin.index.json", "pytorch_model-00001-of-00002.bin"] {
            assert!(is_weights(other), "{other}");
        }
        for kept in ["config.json", "tokenizer.json", "training_args.bin", "adapter_model.safetensors"] {
            assert!(!is_weights(kept), "{kept}");
        }
    }
}
