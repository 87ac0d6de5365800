//! Weight words in textures: an rgba32uint texture holds a chunk's words in order, four a
//! texel (word i in component i % 4 of texel i / 4) and [`WEIGHT_TEXTURE_WIDTH`] texels a
//! texture row, which words_texture.wgsl reads back with `textureLoad`. On lavapipe a texel
//! fetch costs far less than a storage-buffer load (docs/lavapipe.md); the kernel policy
//! chooses the storage ([`crate::gpu::KernelPolicy::weight_storage`]).

use anyhow::{bail, Result};

use super::buffer::Staged;
use super::context::GpuContext;

/// Texels per texture row (`W_TEXTURE_WIDTH` in words_texture.wgsl): a power of two, so the
/// shader's division by it is a shift, and 64 KiB a row, a multiple of the 256 bytes a
/// texture copy's rows must be.
pub const WEIGHT_TEXTURE_WIDTH: u32 = 4096;

/// Words and bytes per texture row.
const ROW_WORDS: usize = WEIGHT_TEXTURE_WIDTH as usize * 4;
pub const TEXTURE_ROW_BYTES: u64 = ROW_WORDS as u64 * 4;

/// Bytes of the texture that holds `words` words: whole texture rows, the last padded.
pub fn texture_bytes(words: usize) -> u64 {
    (words.max(1).div_ceil(ROW_WORDS) * ROW_WORDS * 4) as u64
}

/// A chunk of weight words in a texture.
pub struct WeightTexture {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    /// Words written; the last texture row is padded with zeros.
    len: usize,
}

impl WeightTexture {
    pub fn view(&self) -> &wgpu::TextureView {
        &self.view
    }

    /// Bytes of device memory the texture occupies (whole texture rows).
    pub fn bytes(&self) -> u64 {
        texture_bytes(self.len)
    }

    fn rows(&self) -> u32 {
        self.texture.height()
    }
}

/// Whether a device whose 2-D textures are at most `max_side` texels a side holds weight
/// textures ([`WEIGHT_TEXTURE_WIDTH`] texels wide).
pub const fn textures_fit(max_side: u32) -> bool {
    max_side >= WEIGHT_TEXTURE_WIDTH
}

impl GpuContext {
    /// The most words one weight texture holds on this device: 0 where textures are
    /// narrower than [`WEIGHT_TEXTURE_WIDTH`] texels.
    pub fn max_texture_words(&self) -> usize {
        let side = self.limits.max_texture_dimension_2d;
        if textures_fit(side) {
            side as usize * ROW_WORDS
        } else {
            0
        }
    }

    /// A new weight texture of `len` words, to be filled in order, piece by piece
    /// ([`StreamedTexture`]).
    pub fn streamed_texture(&self, len: usize) -> Result<StreamedTexture<'_>> {
        if len > self.max_texture_words() {
            bail!(
                "a weight texture of {len} words exceeds this adapter's largest ({} words, {} texels a side); set RAGDRIVE_WEIGHT_STORAGE=buffer",
                self.max_texture_words(),
                self.limits.max_texture_dimension_2d
            );
        }
        let rows = len.max(1).div_ceil(ROW_WORDS) as u32;
        let texture = self.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("weights"),
            size: wgpu::Extent3d { width: WEIGHT_TEXTURE_WIDTH, height: rows, depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba32Uint,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        Ok(StreamedTexture {
            ctx: self,
            texture,
            len,
            written: 0,
            rows_written: 0,
            pending: Vec::new(),
            staged: Staged::default(),
        })
    }

    /// Reads the words of a weight texture back to the host (one copy submitted on its own,
    /// then a wait): how tests check what a texture holds.
    pub fn read_texture(&self, tex: &WeightTexture) -> Result<Vec<u32>> {
        let rows = tex.rows();
        let buf = self.zeros(rows as usize * ROW_WORDS)?;
        let mut encoder = self.device.create_command_encoder(&Default::default());
        encoder.copy_texture_to_buffer(
            tex.texture.as_image_copy(),
            wgpu::TexelCopyBufferInfo { buffer: buf.raw(), layout: row_layout() },
            extent(rows),
        );
        self.queue.submit([encoder.finish()]);
        self.read(&buf, 0, tex.len)
    }
}

fn row_layout() -> wgpu::TexelCopyBufferLayout {
    wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(TEXTURE_ROW_BYTES as u32), rows_per_image: None }
}

fn extent(rows: u32) -> wgpu::Extent3d {
    wgpu::Extent3d { width: WEIGHT_TEXTURE_WIDTH, height: rows, depth_or_array_layers: 1 }
}

/// A weight texture being filled in order from pieces on the host, whole texture rows at
/// a time: the words of a partial row wait in `pending` (less than one row) for the next
/// piece, and [`StreamedTexture::finish`] pads the last row with zeros.
pub struct StreamedTexture<'a> {
    ctx: &'a GpuContext,
    texture: wgpu::Texture,
    len: usize,
    /// Words pushed so far (in written rows, or pending), and the texture rows written.
    written: usize,
    rows_written: u32,
    pending: Vec<u32>,
    staged: Staged,
}

impl StreamedTexture<'_> {
    /// Writes `words` after those already written.
    pub fn push(&mut self, mut words: &[u32]) -> Result<()> {
        if self.written + words.len() > self.len {
            bail!("{} words written after {} overflow a texture of {}", words.len(), self.written, self.len);
        }
        self.written += words.len();
        if !self.pending.is_empty() {
            let take = (ROW_WORDS - self.pending.len()).min(words.len());
            self.pending.extend_from_slice(&words[..take]);
            words = &words[take..];
            if self.pending.len() == ROW_WORDS {
                let row = std::mem::take(&mut self.pending);
                self.write_rows(&row)?;
            }
        }
        let whole = words.len() / ROW_WORDS * ROW_WORDS;
        if whole > 0 {
            self.write_rows(&words[..whole])?;
        }
        self.pending.extend_from_slice(&words[whole..]);
        Ok(())
    }

    /// Writes whole texture rows after the rows already written.
    fn write_rows(&mut self, words: &[u32]) -> Result<()> {
        let rows = (words.len() / ROW_WORDS) as u32;
        self.ctx.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &self.texture,
                mip_level: 0,
                origin: wgpu::Origin3d { x: 0, y: self.rows_written, z: 0 },
                aspect: wgpu::TextureAspect::All,
            },
            bytemuck::cast_slice(words),
            row_layout(),
            extent(rows),
        );
        self.rows_written += rows;
        self.staged.add(self.ctx, words.len() as u64 * 4)
    }

    /// The texture, once every word has been written (and copied: nothing stays staged).
    pub fn finish(mut self) -> Result<WeightTexture> {
        if self.written != self.len {
            bail!("a texture of {} words was finished after {}", self.len, self.written);
        }
        if !self.pending.is_empty() {
            let mut row = std::mem::take(&mut self.pending);
            row.resize(ROW_WORDS, 0);
            self.write_rows(&row)?;
        }
        self.staged.flush(self.ctx)?;
        let view = self.texture.create_view(&Default::default());
        Ok(WeightTexture { texture: self.texture, view, len: self.len })
    }
}
