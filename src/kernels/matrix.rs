//! Weight matrices on the GPU: [rows, cols] in f32, packed f16 or ggml's q8_0 / q4_0 blocks
//! (`quant`), in storage buffers or textures ([`WeightStorage`]), split by rows into chunks
//! that each fit one binding (e.g. a 32000 x 4096 f16 embedding is 250 MiB, over lavapipe's
//! 128 MiB binding limit). Kernels run once per chunk. Values are read and converted on the
//! CPU in pieces of rows and streamed into each chunk, so loading holds no host copy of a
//! whole matrix.

use std::borrow::Cow;

use anyhow::{bail, Result};
use half::f16;

use super::quant;
use crate::gpu::texture::{TEXTURE_ROW_BYTES, WEIGHT_TEXTURE_WIDTH};
use crate::gpu::{GpuBuffer, GpuContext, Operand, WeightFormat, WeightStorage, WeightTexture};

/// Where one chunk's words live.
pub enum ChunkWords {
    Buffer(GpuBuffer),
    Texture(WeightTexture),
}

pub struct MatrixChunk {
    /// First row of the matrix held by this chunk.
    pub row0: usize,
    pub rows: usize,
    pub words: ChunkWords,
}

impl MatrixChunk {
    /// The chunk as a dispatch operand (the binding `w` of the weight loaders).
    pub fn operand(&self) -> Operand<'_> {
        match &self.words {
            ChunkWords::Buffer(buf) => Operand::Buffer(buf),
            ChunkWords::Texture(tex) => Operand::Texture(tex),
        }
    }

    /// Where the chunk's words live.
    pub fn storage(&self) -> WeightStorage {
        match self.words {
            ChunkWords::Buffer(_) => WeightStorage::Buffer,
            ChunkWords::Texture(_) => WeightStorage::Texture,
        }
    }

    /// The chunk's `rows * stride` words, read back to the host (tests check layouts).
    pub fn read_words(&self, ctx: &GpuContext, stride: usize) -> Result<Vec<u32>> {
        match &self.words {
            ChunkWords::Buffer(buf) => ctx.read(buf, 0, self.rows * stride),
            ChunkWords::Texture(tex) => ctx.read_texture(tex),
        }
    }

    fn bytes(&self) -> u64 {
        match &self.words {
            ChunkWords::Buffer(buf) => buf.bytes(),
            ChunkWords::Texture(tex) => tex.bytes(),
        }
    }
}

pub struct Matrix {
    pub rows: usize,
    pub cols: usize,
    pub format: WeightFormat,
    /// Row stride in storage words ([`WeightStorage::row_stride`]: [`WeightFormat::row_words`],
    /// padded to a multiple of 4 in textures).
    pub stride: usize,
    pub chunks: Vec<MatrixChunk>,
}

/// f32 values the streamed upload reads and converts at once (16 MiB), or one row where a
/// row is longer.
const PIECE_VALUES: usize = 4 << 20;

/// Packs f32 values as f16 pairs in u32 words (low half first), each row padded to even
/// length. Fails if a value does not fit f16 (|x| > 65504), rather than storing inf; errors
/// number the rows from `first_row` (the piece's place in its matrix).
pub fn pack_f16_rows(data: &[f32], rows: usize, cols: usize, first_row: usize) -> Result<Vec<u32>> {
    let stride = cols.div_ceil(2);
    let mut out = vec![0u32; rows * stride];
    for r in 0..rows {
        for c in 0..cols {
            let v = data[r * cols + c];
            let h = f16::from_f32(v);
            if h.is_infinite() && v.is_finite() {
                bail!("value {v} at row {}, column {c} overflows f16; use --weights f32", first_row + r);
            }
            let word = &mut out[r * stride + c / 2];
            *word |= (h.to_bits() as u32) << (16 * (c % 2));
        }
    }
    Ok(out)
}

impl Matrix {
    /// Uploads a row-major [rows, cols] f32 matrix, converting to `format`, in the storage
    /// the context's policy names, in chunks that fit the adapter's binding limit.
    pub fn upload(ctx: &GpuContext, data: &[f32], rows: usize, cols: usize, format: WeightFormat) -> Result<Self> {
        Self::upload_split(ctx, data, rows, cols, format, ctx.policy.weight_storage, ctx.max_binding_bytes())
    }

    /// [`Matrix::upload`] into `storage` with chunks of at most `max_chunk_bytes` (tests use
    /// small values to exercise the split path on small matrices).
    pub fn upload_split(
        ctx: &GpuContext,
        data: &[f32],
        rows: usize,
        cols: usize,
        format: WeightFormat,
        storage: WeightStorage,
        max_chunk_bytes: u64,
    ) -> Result<Self> {
        if data.len() != rows * cols {
            bail!("matrix data has {} values, expected {rows} x {cols}", data.len());
        }
        Self::stream(ctx, rows, cols, format, storage, max_chunk_bytes, |row0, out| {
            out.copy_from_slice(&data[row0 * cols..][..out.len()]);
            Ok(())
        })
    }

    /// Uploads a [rows, cols] matrix whose rows `read(row0, out)` puts into `out` (whole rows
    /// from `row0`, at most [`PIECE_VALUES`] values or one row), converting each piece to
    /// `format` and streaming it into its chunk in `storage`, chunks of at most
    /// `max_chunk_bytes` (and the binding or texture limit). Host memory stays near one
    /// piece, whatever the matrix's size.
    pub fn stream(
        ctx: &GpuContext,
        rows: usize,
        cols: usize,
        format: WeightFormat,
        storage: WeightStorage,
        max_chunk_bytes: u64,
        mut read: impl FnMut(usize, &mut [f32]) -> Result<()>,
    ) -> Result<Self> {
        if rows == 0 || cols == 0 {
            bail!("empty matrix {rows} x {cols}");
        }
        if format != WeightFormat::F32 && !ctx.adapter.f16_weights {
            bail!(
                "adapter `{}` cannot unpack f16 values, which {} weights hold; use --weights f32",
                ctx.adapter.name,
                format.variant_name()
            );
        }
        let words = format.row_words(cols);
        let stride = storage.row_stride(format, cols);
        let row_bytes = stride as u64 * 4;
        let binding = ctx.max_binding_bytes();
        let device_limit = match storage {
            WeightStorage::Buffer => binding,
            WeightStorage::Texture => {
                if ctx.max_texture_words() == 0 {
                    bail!(
                        "this adapter's textures are narrower than {WEIGHT_TEXTURE_WIDTH} texels, too narrow for weights; set RAGDRIVE_WEIGHT_STORAGE=buffer"
                    );
                }
                // Whole texture rows, so that the chunk's texture also copies back within
                // one binding (`GpuContext::read_texture`).
                let texture = (ctx.max_texture_words() as u64 * 4).min(binding);
                texture / TEXTURE_ROW_BYTES * TEXTURE_ROW_BYTES
            }
        };
        let limit = max_chunk_bytes.min(device_limit);
        let max_rows = (limit / row_bytes) as usize;
        if max_rows == 0 {
            let which = if max_chunk_bytes < device_limit {
                "the chunk size asked for"
            } else {
                "the adapter's limit for one binding"
            };
            bail!(
                "one row of {cols} values ({row_bytes} bytes in {}) exceeds {which} ({limit} bytes)",
                format.variant_name()
            );
        }
        let piece_rows = (PIECE_VALUES / cols).clamp(1, rows);
        let mut piece = vec![0.0f32; piece_rows * cols];
        let mut chunks = Vec::new();
        let mut row0 = 0;
        while row0 < rows {
            let n = max_rows.min(rows - row0);
            let mut upload = ChunkUpload::new(ctx, storage, n * stride)?;
            for first in (row0..row0 + n).step_by(piece_rows) {
                let k = piece_rows.min(row0 + n - first);
                let values = &mut piece[..k * cols];
                read(first, values)?;
                let packed: Cow<[u32]> = match format {
                    WeightFormat::F32 => Cow::Borrowed(bytemuck::cast_slice(values)),
                    WeightFormat::F16 => Cow::Owned(pack_f16_rows(values, k, cols, first)?),
                    WeightFormat::Q8_0 | WeightFormat::Q4_0 => {
                        Cow::Owned(quant::pack_rows(format, values, k, cols, first)?)
                    }
                };
                upload.push(&pad_rows(packed, words, stride))?;
            }
            chunks.push(MatrixChunk { row0, rows: n, words: upload.finish()? });
            row0 += n;
        }
        Ok(Self { rows, cols, format, stride, chunks })
    }

    /// Where the chunks live (all in one storage: [`Matrix::stream`] uploads them so).
    pub fn storage(&self) -> WeightStorage {
        self.chunks[0].storage()
    }

    /// Bytes of GPU memory the matrix occupies.
    pub fn bytes(&self) -> u64 {
        self.chunks.iter().map(MatrixChunk::bytes).sum()
    }
}

/// Rows of `words` words each, each followed by zeros up to `stride` words.
fn pad_rows(packed: Cow<[u32]>, words: usize, stride: usize) -> Cow<[u32]> {
    if words == stride {
        return packed;
    }
    let mut out = vec![0u32; packed.len() / words * stride];
    for (row, padded) in packed.chunks_exact(words).zip(out.chunks_exact_mut(stride)) {
        padded[..words].copy_from_slice(row);
    }
    Cow::Owned(out)
}

/// One chunk being streamed into its storage.
enum ChunkUpload<'a> {
    Buffer(crate::gpu::StreamedUpload<'a>),
    Texture(crate::gpu::texture::StreamedTexture<'a>),
}

impl<'a> ChunkUpload<'a> {
    fn new(ctx: &'a GpuContext, storage: WeightStorage, words: usize) -> Result<Self> {
        Ok(match storage {
            WeightStorage::Buffer => Self::Buffer(ctx.streamed_upload(words)?),
            WeightStorage::Texture => Self::Texture(ctx.streamed_texture(words)?),
        })
    }

    fn push(&mut self, words: &[u32]) -> Result<()> {
        match self {
            Self::Buffer(upload) => upload.push(words),
            Self::Texture(upload) => upload.push(words),
        }
    }

    fn finish(self) -> Result<ChunkWords> {
        Ok(match self {
            Self::Buffer(upload) => ChunkWords::Buffer(upload.finish()?),
            Self::Texture(upload) => ChunkWords::Texture(upload.finish()?),
        })
    }
}
