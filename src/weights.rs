//! Reading checkpoints: safetensors files (single or sharded with
//! `model.safetensors.index.json`) and PyTorch `.bin` files (torch.save state dicts, single or
//! sharded with `pytorch_model.bin.index.json`; `torch_bin`), memory-mapped so that peak host
//! memory stays near one tensor, with every header validated (`header`, `torch_bin`) and every
//! tensor shape checked by name.

mod header;
pub mod random;
mod stored;
mod torch_bin;

use std::borrow::Cow;
use std::collections::HashMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use half::{bf16, f16};
use memmap2::Mmap;
use safetensors::Dtype;

use header::Header;
use stored::{Place, StoredTensor};

struct Shard {
    path: PathBuf,
    map: Mmap,
    tensors: HashMap<String, StoredTensor>,
}

/// One tensor as stored ([`WeightStore::bytes`]).
#[derive(Debug, PartialEq)]
pub struct TensorBytes<'a> {
    pub dtype: Dtype,
    pub shape: &'a [usize],
    /// Row-major, borrowed from the mapped file unless the tensor is a strided view.
    pub bytes: Cow<'a, [u8]>,
}

/// All tensors of one checkpoint, by name.
pub struct WeightStore {
    shards: Vec<Shard>,
    /// Tensor name -> shard index.
    index: HashMap<String, usize>,
    /// The files read: the shard index (if any), then the shards.
    files: Vec<PathBuf>,
}

/// `model.safetensors.index.json` (or `pytorch_model.bin.index.json`): which shard holds
/// each tensor.
#[derive(serde::Deserialize)]
struct ShardIndex {
    weight_map: HashMap<String, String>,
}

impl ShardIndex {
    /// The shard file names, sorted, each once: plain file names in the index's directory.
    fn shard_files(&self, path: &Path) -> Result<Vec<&str>> {
        let mut files: Vec<&str> = self.weight_map.values().map(String::as_str).collect();
        files.sort();
        files.dedup();
        if files.is_empty() {
            bail!("{}: weight_map is empty: no shard to read", path.display());
        }
        if let Some(bad) = files.iter().find(|f| Path::new(f).file_name() != Some(std::ffi::OsStr::new(f))) {
            bail!("{}: weight_map names the shard `{bad}`, which is not a file name in this directory", path.display());
        }
        Ok(files)
    }

    /// Every tensor the index lists is in the shard it names.
    fn check(&self, path: &Path, store: &WeightStore) -> Result<()> {
        let mut entries: Vec<(&String, &String)> = self.weight_map.iter().collect();
        entries.sort();
        for (name, file) in entries {
            let found = store.index.get(name.as_str()).map(|&i| &store.shards[i].path);
            if found.and_then(|p| p.file_name()) != Some(std::ffi::OsStr::new(file)) {
                bail!(
                    "{}: weight_map puts `{name}` in {file}, but {}: the index does not match the shards",
                    path.display(),
                    match found {
                        Some(p) => format!("it is in {}", p.display()),
                        None => "no shard holds it".to_string(),
                    }
                );
            }
        }
        Ok(())
    }
}

fn open_shard(path: &Path) -> Result<Shard> {
    let file = File::open(path).with_context(|| format!("opening {}", path.display()))?;
    // SAFETY: the map is read-only; a checkpoint modified while loaded is the user's error
    // and at worst yields wrong values, which the shape and header checks cannot prevent.
    let map = unsafe { Mmap::map(&file) }.with_context(|| format!("mapping {}", path.display()))?;
    let tensors = if map.starts_with(torch_bin::ZIP_MAGIC) || path.extension().is_some_and(|e| e == "bin") {
        torch_bin::read(&map).map_err(|e| anyhow!("{}: {e:#}", path.display()))?
    } else {
        let header = Header::read(path, &map)?;
        let data = header.data_start;
        (header.tensors.into_iter())
            .map(|(name, t)| {
                let place = Place::Bytes(data + t.start..data + t.end);
                (name, StoredTensor { dtype: t.dtype, shape: t.shape, place })
            })
            .collect()
    };
    Ok(Shard { path: path.to_path_buf(), map, tensors })
}

/// A directory's (shard index, single file) names, in the order they are looked for:
/// safetensors first, so that a directory holding both formats is read from its safetensors.
const INDEXES: [(&str, &str); 2] =
    [("model.safetensors.index.json", "model.safetensors"), ("pytorch_model.bin.index.json", "pytorch_model.bin")];

impl WeightStore {
    /// Opens the weights of a model directory, the first found of: `model.safetensors.index.json`
    /// (shards), `model.safetensors`, `pytorch_model.bin.index.json` (shards),
    /// `pytorch_model.bin`, every `*.safetensors` file in the directory.
    pub fn open_dir(dir: &Path) -> Result<Self> {
        for (index, single) in INDEXES {
            let index_path = dir.join(index);
            if index_path.exists() {
                let index: ShardIndex = crate::models::config_file::read(&index_path)?;
                let files = index.shard_files(&index_path)?;
                let mut store = Self::open_files(&files.iter().map(|f| dir.join(f)).collect::<Vec<_>>())?;
                index.check(&index_path, &store)?;
                store.files.insert(0, index_path);
                return Ok(store);
            }
            if dir.join(single).exists() {
                return Self::open_files(&[dir.join(single)]);
            }
        }
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .with_context(|| format!("reading directory {}", dir.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == "safetensors"))
            .collect();
        files.sort();
        if files.is_empty() {
            bail!(
                "{}: no weights found (expected model.safetensors, pytorch_model.bin or the index of their shards)",
                dir.display()
            );
        }
        Self::open_files(&files)
    }

    pub fn open_files(files: &[PathBuf]) -> Result<Self> {
        let mut shards = Vec::new();
        let mut index = HashMap::new();
        for path in files {
            let shard = open_shard(path)?;
            for name in shard.tensors.keys() {
                if index.insert(name.clone(), shards.len()).is_some() {
                    bail!("tensor `{name}` appears in more than one shard ({})", path.display());
                }
            }
            shards.push(shard);
        }
        Ok(Self { shards, index, files: files.to_vec() })
    }

    /// The files this store was read from: the shard index (if any), then the shards.
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    pub fn contains(&self, name: &str) -> bool {
        self.index.contains_key(name)
    }

    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.index.keys().map(String::as_str)
    }

    pub fn shape(&self, name: &str) -> Option<Vec<usize>> {
        self.stored(name).map(|t| t.shape.clone())
    }

    /// The stored element type of `name` (`F32`, `BF16`, ...).
    pub fn dtype(&self, name: &str) -> Option<Dtype> {
        self.stored(name).map(|t| t.dtype)
    }

    /// The bytes `name` takes in row-major order (as a safetensors file stores it).
    pub fn byte_len(&self, name: &str) -> Option<usize> {
        self.stored(name).map(StoredTensor::byte_len)
    }

    fn stored(&self, name: &str) -> Option<&StoredTensor> {
        self.shards[*self.index.get(name)?].tensors.get(name)
    }

    /// The stored metadata and row-major bytes of a tensor, with the file it lives in; the
    /// bytes are borrowed from the mapped file unless the tensor is a strided view.
    fn raw(&self, name: &str) -> Result<(&StoredTensor, Cow<'_, [u8]>, &Path)> {
        let shard_index =
            *self.index.get(name).ok_or_else(|| anyhow!("tensor `{name}` is missing from the checkpoint"))?;
        let shard = &self.shards[shard_index];
        let info = &shard.tensors[name];
        Ok((info, info.bytes(&shard.map), &shard.path))
    }

    /// A tensor as stored: its dtype, shape and row-major bytes.
    pub fn bytes(&self, name: &str) -> Result<TensorBytes<'_>> {
        let (info, bytes, _) = self.raw(name)?;
        Ok(TensorBytes { dtype: info.dtype, shape: &info.shape, bytes })
    }

    /// Reads a tensor as f32 (from F32, F16 or BF16), checking its shape.
    pub fn f32(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>> {
        let (info, bytes, path) = self.raw(name)?;
        if info.shape != shape {
            bail!("tensor `{name}` has shape {:?}, expected {shape:?} ({})", info.shape, path.display());
        }
        Ok(match info.dtype {
            Dtype::F32 => bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect(),
            Dtype::F16 => bytes.chunks_exact(2).map(|b| f16::from_le_bytes([b[0], b[1]]).to_f32()).collect(),
            Dtype::BF16 => bytes.chunks_exact(2).map(|b| bf16::from_le_bytes([b[0], b[1]]).to_f32()).collect(),
            other => bail!("tensor `{name}` has dtype {other:?}; supported: F32, F16, BF16"),
        })
    }

    /// Reads an integer tensor (I64 or I32) of any shape as i64 values, with its shape.
    pub fn ints(&self, name: &str) -> Result<(Vec<i64>, Vec<usize>)> {
        let (info, bytes, _) = self.raw(name)?;
        let values = match info.dtype {
            Dtype::I64 => bytes.chunks_exact(8).map(|b| i64::from_le_bytes(b.try_into().expect("8 bytes"))).collect(),
            Dtype::I32 => {
                bytes.chunks_exact(4).map(|b| i32::from_le_bytes(b.try_into().expect("4 bytes")) as i64).collect()
            }
            other => bail!("tensor `{name}` has dtype {other:?}; expected I64 or I32"),
        };
        Ok((values, info.shape.clone()))
    }
}

/// Writes f32 tensors to a safetensors file atomically (temp file, fsync, rename).
pub fn write_f32_tensors(path: &Path, tensors: &[(&str, Vec<usize>, &[f32])]) -> Result<()> {
    let views: Vec<(String, safetensors::tensor::TensorView)> = tensors
        .iter()
        .map(|(name, shape, data)| {
            let view = safetensors::tensor::TensorView::new(Dtype::F32, shape.clone(), bytemuck::cast_slice(data))
                .map_err(|e| anyhow!("tensor `{name}`: {e:?}"))?;
            Ok((name.to_string(), view))
        })
        .collect::<Result<_>>()?;
    let bytes = safetensors::serialize(views, None).map_err(|e| anyhow!("serialising {}: {e:?}", path.display()))?;
    Ok(ragdrive_core::atomic::write_atomic(path, &bytes)?)
}
