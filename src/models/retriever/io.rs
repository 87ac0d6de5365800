//! Reading the 2-D tensors the retriever commands take (`input`, `db`, `queries`).

use std::path::Path;

use anyhow::{bail, Context, Result};

use crate::weights::WeightStore;

/// Reads the tensor `name` of the safetensors file `path` (F32, F16 or BF16), which must
/// be 2-D, as f32 values with its (rows, cols).
pub fn read_matrix(path: &Path, name: &str) -> Result<(Vec<f32>, usize, usize)> {
    let store = WeightStore::open_files(&[path.to_path_buf()])?;
    let shape = store.shape(name).with_context(|| format!("{}: no tensor `{name}`", path.display()))?;
    let [rows, cols] = shape[..] else {
        bail!("{}: tensor `{name}` has shape {shape:?}, expected 2 dimensions", path.display());
    };
    Ok((store.f32(name, &shape)?, rows, cols))
}
