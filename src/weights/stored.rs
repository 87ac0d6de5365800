//! Where a tensor's elements are in a memory-mapped weight file: one byte range (every
//! safetensors tensor, and torch tensors that are contiguous views), or a strided view into
//! a torch storage, gathered into row-major order when read.

use std::borrow::Cow;
use std::ops::Range;

use safetensors::Dtype;

/// One tensor of a weight file.
#[derive(Debug, Clone)]
pub struct StoredTensor {
    pub dtype: Dtype,
    pub shape: Vec<usize>,
    pub place: Place,
}

#[derive(Debug, Clone)]
pub enum Place {
    /// The row-major elements, at these bytes of the file.
    Bytes(Range<usize>),
    /// Element `i` (a multi-index) is element `offset + sum(i[d] * stride[d])` of the storage
    /// at these bytes; every such element lies inside it (checked when the file is opened).
    Strided { storage: Range<usize>, offset: usize, stride: Vec<usize> },
}

/// The bytes of one element of `dtype` (every dtype a weight file may hold is whole bytes).
pub fn element_bytes(dtype: Dtype) -> usize {
    dtype.bitsize().div_ceil(8)
}

impl StoredTensor {
    /// The row-major bytes of the tensor: borrowed from `file` where they are contiguous.
    pub fn bytes<'m>(&self, file: &'m [u8]) -> Cow<'m, [u8]> {
        match &self.place {
            Place::Bytes(range) => Cow::Borrowed(&file[range.clone()]),
            Place::Strided { storage, offset, stride } => {
                Cow::Owned(gather(&file[storage.clone()], element_bytes(self.dtype), *offset, &self.shape, stride))
            }
        }
    }

    /// The row-major bytes of rows `row0..row0 + n` along the first dimension (which the
    /// shape has): borrowed from `file` where they are contiguous.
    pub fn row_bytes<'m>(&self, file: &'m [u8], row0: usize, n: usize) -> Cow<'m, [u8]> {
        let elem = element_bytes(self.dtype);
        match &self.place {
            Place::Bytes(range) => {
                let row_bytes = self.shape[1..].iter().product::<usize>() * elem;
                Cow::Borrowed(&file[range.start + row0 * row_bytes..][..n * row_bytes])
            }
            Place::Strided { storage, offset, stride } => {
                // The rows are the view with its first index shifted by row0 and n long.
                let mut shape = self.shape.clone();
                shape[0] = n;
                Cow::Owned(gather(&file[storage.clone()], elem, offset + row0 * stride[0], &shape, stride))
            }
        }
    }

    /// The bytes of the file that hold rows `rows` (along the first dimension), once no
    /// later row needs them: exactly those rows' bytes of a contiguous tensor; a strided
    /// view's rows spread over its whole storage, which is done with only after its last row
    /// (None before).
    pub fn file_range_done(&self, rows: Range<usize>) -> Option<Range<usize>> {
        let all = self.shape.first().copied().unwrap_or(1);
        match &self.place {
            Place::Bytes(range) => {
                // A scalar (no dimensions) is one row of one element.
                let row_values: usize = self.shape.get(1..).map_or(1, |rest| rest.iter().product());
                let row_bytes = row_values * element_bytes(self.dtype);
                Some(range.start + rows.start * row_bytes..range.start + rows.end.min(all) * row_bytes)
            }
            Place::Strided { storage, .. } => (rows.end >= all).then(|| storage.clone()),
        }
    }

    /// The bytes of the row-major tensor.
    pub fn byte_len(&self) -> usize {
        self.shape.iter().product::<usize>() * element_bytes(self.dtype)
    }
}

/// The elements of a strided view in row-major order (`elem` bytes each).
fn gather(storage: &[u8], elem: usize, offset: usize, shape: &[usize], stride: &[usize]) -> Vec<u8> {
    let numel: usize = shape.iter().product();
    let mut out = Vec::with_capacity(numel * elem);
    if numel == 0 {
        return out;
    }
    let mut index = vec![0usize; shape.len()];
    let mut at = offset;
    loop {
        out.extend_from_slice(&storage[at * elem..(at + 1) * elem]);
        // The next multi-index, last dimension fastest.
        let mut d = shape.len();
        loop {
            if d == 0 {
                return out;
            }
            d -= 1;
            index[d] += 1;
            at += stride[d];
            if index[d] < shape[d] {
                break;
            }
            at -= stride[d] * shape[d];
            index[d] = 0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A transposed 2 x 3 view of a 3 x 2 storage, and a view with a zero stride (expand).
    #[test]
    fn gather_follows_strides() {
        let storage: Vec<u8> = (0..6).collect();
        assert_eq!(gather(&storage, 1, 0, &[2, 3], &[1, 2]), vec![0, 2, 4, 1, 3, 5]);
        assert_eq!(gather(&storage, 1, 1, &[2, 2], &[0, 2]), vec![1, 3, 1, 3]);
        assert_eq!(gather(&storage, 2, 1, &[2], &[1]), vec![2, 3, 4, 5]);
        assert_eq!(gather(&storage, 1, 4, &[], &[]), vec![4]);
        assert!(gather(&storage, 1, 0, &[0, 3], &[3, 1]).is_empty());
    }
}
