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
use std::ops::Range;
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

    /// The stored metadata of a tensor and the shard it lives in.
    fn located(&self, name: &str) -> Result<(&StoredTensor, &Shard)> {
        let shard_index =
            *self.index.get(name).ok_or_else(|| anyhow!("tensor `{name}` is missing from the checkpoint"))?;
        let shard = &self.shards[shard_index];
        Ok((&shard.tensors[name], shard))
    }

    /// The stored metadata and row-major bytes of a tensor; the bytes are borrowed from the
    /// mapped file unless the tensor is a strided view.
    fn raw(&self, name: &str) -> Result<(&StoredTensor, Cow<'_, [u8]>)> {
        let (info, shard) = self.located(name)?;
        Ok((info, info.bytes(&shard.map)))
    }

    /// The stored metadata of `name`, failing unless its shape is `shape`.
    fn checked(&self, name: &str, shape: &[usize]) -> Result<(&StoredTensor, &Shard)> {
        let (info, shard) = self.located(name)?;
        if info.shape != shape {
            bail!("tensor `{name}` has shape {:?}, expected {shape:?} ({})", info.shape, shard.path.display());
        }
        Ok((info, shard))
    }

    /// A tensor as stored: its dtype, shape and row-major bytes.
    pub fn bytes(&self, name: &str) -> Result<TensorBytes<'_>> {
        let (info, bytes) = self.raw(name)?;
        Ok(TensorBytes { dtype: info.dtype, shape: &info.shape, bytes })
    }

    /// Reads a tensor as f32 (from F32, F16 or BF16), checking its shape.
    pub fn f32(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>> {
        let (info, shard) = self.checked(name, shape)?;
        let mut out = vec![0.0f32; shape.iter().product()];
        decode_f32(name, info.dtype, &info.bytes(&shard.map), &mut out)?;
        Ok(out)
    }

    /// Reads rows `row0..` of `name` (rows along its first dimension) as f32 into `out`,
    /// whose length is a whole number of rows, checking the shape: a piece of a large matrix
    /// without the whole of it in memory.
    pub fn rows(&self, name: &str, shape: &[usize], row0: usize, out: &mut [f32]) -> Result<()> {
        let (info, shard) = self.checked(name, shape)?;
        let n = whole_rows(&format!("tensor `{name}`"), shape, row0, out.len())?;
        decode_f32(name, info.dtype, &info.row_bytes(&shard.map, row0, n), out)
    }

    /// Lets the OS take the mapped file pages of rows `rows` of `name` out of this process's
    /// memory, once their values are on the GPU: touched pages of a file mapping count in the
    /// resident set (and its peak, VmHWM) until unmapped, so without this a load keeps the
    /// whole file resident besides its GPU copy. Pages touched again are read back from the
    /// file. Advisory: where the OS refuses, the pages merely stay.
    pub fn release(&self, name: &str, rows: Range<usize>) {
        let Ok((info, shard)) = self.located(name) else { return };
        let Some(range) = info.file_range_done(rows) else { return };
        // SAFETY: MADV_DONTNEED on a read-only file mapping only unmaps its pages; any later
        // read, through slices borrowed before or after, faults the same bytes back in from
        // the file (the map is never written, so no private copy is lost).
        #[cfg(unix)]
        let _ =
            unsafe { shard.map.unchecked_advise_range(memmap2::UncheckedAdvice::DontNeed, range.start, range.len()) };
        #[cfg(not(unix))]
        let _ = (shard, range);
    }

    /// Reads an integer tensor (I64 or I32) of any shape as i64 values, with its shape.
    pub fn ints(&self, name: &str) -> Result<(Vec<i64>, Vec<usize>)> {
        let (info, bytes) = self.raw(name)?;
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

/// The number of rows (along the first dimension of `shape`) that `len` values from row
/// `row0` cover, failing unless they are whole rows inside the tensor; `what` names it.
pub(crate) fn whole_rows(what: &str, shape: &[usize], row0: usize, len: usize) -> Result<usize> {
    let row: usize = shape.get(1..).map_or(0, |rest| rest.iter().product());
    let n = len / row.max(1);
    if row == 0 || n * row != len || row0 + n > shape[0] {
        bail!("{what} {shape:?}: {len} values from row {row0} are not whole rows of it");
    }
    Ok(n)
}

/// `bytes` of a tensor stored as `dtype` (F32, F16 or BF16) as f32 values into `out`, which
/// holds as many values.
fn decode_f32(name: &str, dtype: Dtype, bytes: &[u8], out: &mut [f32]) -> Result<()> {
    match dtype {
        Dtype::F32 => decode_each(bytes, out, f32::from_le_bytes),
        Dtype::F16 => decode_each(bytes, out, |b| f16::from_le_bytes(b).to_f32()),
        Dtype::BF16 => decode_each(bytes, out, |b| bf16::from_le_bytes(b).to_f32()),
        other => bail!("tensor `{name}` has dtype {other:?}; supported: F32, F16, BF16"),
    }
    Ok(())
}

/// Each `N`-byte element of `bytes` through `value` into `out`.
fn decode_each<const N: usize>(bytes: &[u8], out: &mut [f32], value: impl Fn([u8; N]) -> f32) {
    for (o, b) in out.iter_mut().zip(bytes.chunks_exact(N)) {
        *o = value(b.try_into().expect("chunks of N bytes"));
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
