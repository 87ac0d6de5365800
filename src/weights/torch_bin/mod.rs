//! PyTorch `.bin` checkpoints (torch.save of a state dict, torch >= 1.6): a zip archive of
//! stored members `{prefix}/data.pkl` (the pickled dict, read by the restricted
//! [`unpickle`]), `{prefix}/data/{key}` (each storage's raw little-endian elements) and
//! `{prefix}/byteorder`. Tensors are views into the storages: contiguous ones are byte ranges
//! of the mapped file, strided ones are gathered when read. The format facts and what is
//! refused: docs/checkpoints.md, "PyTorch .bin checkpoints".

mod unpickle;
mod zip;

use std::collections::HashMap;
use std::ops::Range;

use anyhow::{bail, Result};

use super::stored::{element_bytes, Place, StoredTensor};
use unpickle::TensorRef;

/// The first bytes of a zip archive's first local header.
pub const ZIP_MAGIC: &[u8; 4] = b"PK\x03\x04";

/// The archive's members under `{prefix}/`, by the rest of their name, with the prefix.
fn members(file: &[u8]) -> Result<(String, HashMap<String, Range<usize>>)> {
    let entries = zip::entries(file)?;
    let pickles: Vec<&str> = entries
        .iter()
        .filter_map(|e| e.name.strip_suffix("/data.pkl"))
        .filter(|prefix| !prefix.contains('/'))
        .collect();
    let prefix = match pickles.as_slice() {
        [one] => one.to_string(),
        [] => {
            let names: Vec<&str> = entries.iter().take(5).map(|e| e.name.as_str()).collect();
            bail!(
                "a zip archive without `<name>/data.pkl`, so not a torch.save checkpoint (its members include {names:?})"
            );
        }
        many => bail!("a zip archive with {} `*/data.pkl` members ({many:?}); torch.save writes one", many.len()),
    };
    let start = format!("{prefix}/");
    let members =
        entries.into_iter().filter_map(|e| Some((e.name.strip_prefix(&start)?.to_string(), e.data))).collect();
    Ok((prefix, members))
}

/// Where `tensor`'s elements are, after checking its storage and that the view stays inside.
fn place(name: &str, tensor: &TensorRef, storage: Range<usize>) -> Result<StoredTensor> {
    let s = &tensor.storage;
    let elem = element_bytes(s.dtype);
    let what = format!(
        "tensor `{name}` ({:?}, size {:?}, stride {:?}, offset {})",
        s.dtype, tensor.size, tensor.stride, tensor.offset
    );
    let want = s.numel.checked_mul(elem as u64);
    if want != Some(storage.len() as u64) {
        bail!(
            "{what}: its storage `data/{}` holds {} bytes, but the pickle says {} elements of {elem} bytes: damaged \
             or mismatched file",
            s.key,
            storage.len(),
            s.numel
        );
    }
    let usize_of = |v: u64| usize::try_from(v).map_err(|_| anyhow::anyhow!("{what}: {v} does not fit in memory"));
    let shape: Vec<usize> = tensor.size.iter().map(|&d| usize_of(d)).collect::<Result<_>>()?;
    let stride: Vec<usize> = tensor.stride.iter().map(|&d| usize_of(d)).collect::<Result<_>>()?;
    let offset = usize_of(tensor.offset)?;
    let numel = shape.iter().try_fold(1usize, |n, &d| n.checked_mul(d));
    let Some(numel) = numel.filter(|n| n.checked_mul(elem).is_some()) else {
        bail!("{what}: its size does not fit in memory");
    };
    let dtype = s.dtype;
    if numel == 0 {
        return Ok(StoredTensor { dtype, shape, place: Place::Bytes(storage.start..storage.start) });
    }
    let last = shape.iter().zip(&stride).try_fold(offset, |at, (&d, &st)| at.checked_add((d - 1).checked_mul(st)?));
    if last.is_none_or(|last| last as u64 >= s.numel) {
        bail!("{what}: the view reaches past the {} elements of its storage `data/{}`", s.numel, s.key);
    }
    // Row-major strides (dimensions of size 1 may have any stride).
    let mut expected = 1;
    let mut contiguous = true;
    for (&d, &st) in shape.iter().zip(&stride).rev() {
        contiguous &= d == 1 || st == expected;
        expected *= d;
    }
    let place = if contiguous {
        let start = storage.start + offset * elem;
        Place::Bytes(start..start + numel * elem)
    } else if numel as u64 > s.numel {
        // An expanded view (a stride of 0) larger than its storage: gathering it could take
        // any amount of memory, and no checkpoint stores a weight that way.
        bail!(
            "{what}: a view with more elements ({numel}) than its storage `data/{}` ({}), i.e. an expanded \
             tensor; save it with .contiguous() or .clone()",
            s.key,
            s.numel
        );
    } else {
        Place::Strided { storage, offset, stride }
    };
    Ok(StoredTensor { dtype, shape, place })
}

/// The tensors of the torch.save checkpoint whose whole content is `file`.
pub fn read(file: &[u8]) -> Result<HashMap<String, StoredTensor>> {
    if !file.starts_with(ZIP_MAGIC) {
        bail!(
            "not a torch.save zip archive (torch >= 1.6 writes one): an older torch.save file or another format; \
             load it in torch and save the state dict again, or convert it to safetensors"
        );
    }
    let (prefix, members) = members(file)?;
    if let Some(order) = members.get("byteorder") {
        match &file[order.clone()] {
            b"little" => {}
            b"big" => {
                bail!("`{prefix}/byteorder` says big: saved on a big-endian machine, which ragdrive does not read")
            }
            other => bail!("`{prefix}/byteorder` says {:?}, neither little nor big", String::from_utf8_lossy(other)),
        }
    }
    let pickle = &file[members["data.pkl"].clone()];
    let dict = unpickle::state_dict(pickle).map_err(|e| anyhow::anyhow!("`{prefix}/data.pkl`: {e:#}"))?;
    let mut dtypes = HashMap::new();
    let mut tensors = HashMap::new();
    for (name, tensor) in dict {
        let key = &tensor.storage.key;
        if *dtypes.entry(key.clone()).or_insert(tensor.storage.dtype) != tensor.storage.dtype {
            bail!("tensor `{name}`: its storage `data/{key}` is also read as {:?} by another tensor", dtypes[key]);
        }
        let Some(storage) = members.get(&format!("data/{key}")) else {
            bail!(
                "tensor `{name}`: its storage `{prefix}/data/{key}` is not in the archive (truncated or damaged file)"
            );
        };
        let stored = place(&name, &tensor, storage.clone())?;
        if tensors.insert(name.clone(), stored).is_some() {
            bail!("tensor `{name}` appears twice in the state dict");
        }
    }
    Ok(tensors)
}

#[cfg(test)]
mod tests {
    use super::*;
    use safetensors::Dtype;
    use unpickle::StorageRef;

    /// A view of storage `0` (`numel` f32 elements at bytes 100..100 + 4 numel).
    fn view(numel: u64, offset: u64, size: &[u64], stride: &[u64]) -> Result<StoredTensor> {
        let storage = StorageRef { key: "0".into(), dtype: Dtype::F32, numel };
        let tensor = TensorRef { storage, offset, size: size.to_vec(), stride: stride.to_vec() };
        place("w", &tensor, 100..100 + 4 * numel as usize)
    }

    #[test]
    fn views_are_placed_or_refused() {
        let row = view(12, 4, &[2, 4], &[4, 1]).unwrap();
        assert!(matches!(row.place, Place::Bytes(ref r) if *r == (116..148)));
        let column = view(12, 0, &[3, 1], &[1, 7]).unwrap();
        assert!(matches!(column.place, Place::Bytes(ref r) if *r == (100..112)), "size-1 dims: any stride");
        let transposed = view(12, 0, &[4, 3], &[1, 4]).unwrap();
        assert!(matches!(transposed.place, Place::Strided { offset: 0, .. }));
        let empty = view(12, 0, &[0, 5], &[5, 1]).unwrap();
        assert_eq!(empty.byte_len(), 0);

        let err = |r: Result<StoredTensor>| format!("{:#}", r.expect_err("refused"));
        assert!(err(view(12, 5, &[2, 4], &[4, 1])).contains("reaches past the 12 elements"));
        assert!(err(view(12, 0, &[1 << 40], &[0])).contains("more elements (1099511627776) than its storage"));
        assert!(err(view(12, 0, &[u64::MAX, 4], &[4, 1])).contains("does not fit in memory"));
        let storage = StorageRef { key: "0".into(), dtype: Dtype::F32, numel: 12 };
        let short = TensorRef { storage, offset: 0, size: vec![12], stride: vec![1] };
        assert!(err(place("w", &short, 0..44)).contains("holds 44 bytes, but the pickle says 12 elements of 4 bytes"));
    }
}
