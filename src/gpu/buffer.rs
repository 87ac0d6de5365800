//! GPU buffers: a tensor type, a pool that reuses kernel-output allocations, uploads and
//! read-backs.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use anyhow::{anyhow, bail, Result};
use wgpu::util::DeviceExt;

use super::context::GpuContext;
use super::policy::{MatvecInput, X_UNIFORM_BYTES};

/// Every buffer's usages: storage, copies, and uniform, which lets the matrix-vector kernels
/// bind a range of their input as a uniform (`MatvecInput::Uniform`).
const STORAGE: wgpu::BufferUsages = wgpu::BufferUsages::STORAGE
    .union(wgpu::BufferUsages::UNIFORM)
    .union(wgpu::BufferUsages::COPY_SRC)
    .union(wgpu::BufferUsages::COPY_DST);

/// Free buffers by thread and byte size (sizes are rounded up to a power of two, at least
/// 256 B, or 64 KiB under a uniform matrix-vector input: `GpuContext::scratch`). A buffer may be dropped while a recording that uses it is still unsubmitted; it
/// is then only safe to hand out again to work submitted after that recording, which holds
/// within one thread (recordings are submitted in order) but not across threads, hence the
/// per-thread free lists.
#[derive(Default)]
pub struct BufferPool {
    free: Mutex<HashMap<(std::thread::ThreadId, u64), Vec<wgpu::Buffer>>>,
}

impl BufferPool {
    fn size_class(bytes: u64) -> u64 {
        bytes.max(256).next_power_of_two()
    }

    fn take(&self, device: &wgpu::Device, bytes: u64) -> wgpu::Buffer {
        let class = Self::size_class(bytes);
        let key = (std::thread::current().id(), class);
        if let Some(buf) = self.free.lock().expect("pool lock").get_mut(&key).and_then(Vec::pop) {
            return buf;
        }
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("pooled"),
            size: class,
            usage: STORAGE,
            mapped_at_creation: false,
        })
    }

    fn give_back(&self, buf: wgpu::Buffer) {
        let key = (std::thread::current().id(), buf.size());
        self.free.lock().expect("pool lock").entry(key).or_default().push(buf);
    }
}

/// A storage buffer holding `len` f32 (or u32) values. Buffers taken from the pool go back
/// to it on drop; reuse within one recording is safe because wgpu orders dispatches that
/// touch the same buffer.
pub struct GpuBuffer {
    buffer: Option<wgpu::Buffer>,
    pool: Option<Arc<BufferPool>>,
    /// Number of 4-byte elements.
    pub len: usize,
}

impl GpuBuffer {
    pub fn raw(&self) -> &wgpu::Buffer {
        self.buffer.as_ref().expect("buffer present until drop")
    }

    pub fn bytes(&self) -> u64 {
        self.len as u64 * 4
    }
}

impl Drop for GpuBuffer {
    fn drop(&mut self) {
        if let (Some(pool), Some(buf)) = (self.pool.take(), self.buffer.take()) {
            pool.give_back(buf);
        }
    }
}

impl GpuContext {
    fn check_size(&self, bytes: u64, what: &str) -> Result<()> {
        if bytes > self.max_binding_bytes() {
            bail!(
                "{what} needs {bytes} bytes in one binding, more than this adapter's limit of {} bytes",
                self.max_binding_bytes()
            );
        }
        Ok(())
    }

    /// A scratch buffer of `len` 4-byte values from the pool (contents undefined).
    /// Under a uniform matrix-vector input, pooled buffers hold at least one such binding, so
    /// that the activations decode feeds the matrix-vector kernels (all pooled) bind as one.
    pub fn scratch(&self, len: usize) -> Result<GpuBuffer> {
        let bytes = (len.max(1) as u64) * 4;
        self.check_size(bytes, "a scratch buffer")?;
        let alloc = match self.policy.matvec_input {
            MatvecInput::Uniform => bytes.max(X_UNIFORM_BYTES),
            MatvecInput::Storage => bytes,
        };
        Ok(GpuBuffer { buffer: Some(self.pool.take(&self.device, alloc)), pool: Some(self.pool.clone()), len })
    }

    /// A zero-filled buffer of `len` 4-byte values that is not pooled (e.g. a KV cache).
    pub fn zeros(&self, len: usize) -> Result<GpuBuffer> {
        let bytes = (len.max(1) as u64) * 4;
        self.check_size(bytes, "a buffer")?;
        let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("zeros"),
            size: bytes.next_multiple_of(4),
            usage: STORAGE,
            mapped_at_creation: false,
        });
        Ok(GpuBuffer { buffer: Some(buffer), pool: None, len })
    }

    /// Uploads 4-byte values (f32 or u32) into a new, non-pooled buffer.
    pub fn upload<T: bytemuck::Pod>(&self, data: &[T]) -> Result<GpuBuffer> {
        if std::mem::size_of::<T>() != 4 {
            bail!("upload expects 4-byte elements");
        }
        let bytes: &[u8] = bytemuck::cast_slice(data);
        self.check_size(bytes.len() as u64, "an upload")?;
        let contents: &[u8] = if bytes.is_empty() { &[0u8; 4] } else { bytes };
        let buffer = self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("upload"),
            contents,
            usage: STORAGE,
        });
        Ok(GpuBuffer { buffer: Some(buffer), pool: None, len: data.len() })
    }

    /// A new, non-pooled buffer of `len` 4-byte values, to be filled in order, piece by
    /// piece ([`StreamedUpload`]).
    pub fn streamed_upload(&self, len: usize) -> Result<StreamedUpload<'_>> {
        let bytes = (len.max(1) as u64) * 4;
        self.check_size(bytes, "an upload")?;
        let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("streamed upload"),
            size: bytes,
            usage: STORAGE,
            mapped_at_creation: false,
        });
        Ok(StreamedUpload { ctx: self, buffer, len, written: 0, staged: Staged::default() })
    }

    /// Overwrites the start of `dst` with `data` (ordered before the next submit).
    pub fn write<T: bytemuck::Pod>(&self, dst: &GpuBuffer, offset_elems: usize, data: &[T]) -> Result<()> {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        if (offset_elems * 4 + bytes.len()) as u64 > dst.bytes() {
            bail!(
                "write of {} bytes at element {offset_elems} overflows a buffer of {} bytes",
                bytes.len(),
                dst.bytes()
            );
        }
        self.queue.write_buffer(dst.raw(), offset_elems as u64 * 4, bytes);
        Ok(())
    }

    /// Reads `len` 4-byte values starting at element `offset` back to the host (one copy
    /// submitted on its own, then a wait).
    pub fn read<T: bytemuck::Pod>(&self, src: &GpuBuffer, offset: usize, len: usize) -> Result<Vec<T>> {
        let mut encoder = self.device.create_command_encoder(&Default::default());
        let back = ReadBack::record(self, &mut encoder, src, offset, len)?;
        let index = self.queue.submit([encoder.finish()]);
        back.wait(self, index)
    }
}

/// Bytes a streamed upload lets wgpu stage before it submits the copies and waits for them.
const STAGED_BYTES: u64 = 64 << 20;

/// The staging memory of a streamed upload ([`StreamedUpload`], and its texture
/// counterpart in texture.rs): wgpu copies each `write_buffer` / `write_texture` through a
/// staging buffer that it frees only once a submission carrying the copy has completed, and
/// nothing is submitted while a model loads, so the queue is flushed and waited for whenever
/// [`STAGED_BYTES`] are staged, which bounds that memory.
#[derive(Default)]
pub(crate) struct Staged(u64);

impl Staged {
    /// Counts `bytes` just written through the queue, flushing when the bound is reached.
    pub(crate) fn add(&mut self, ctx: &GpuContext, bytes: u64) -> Result<()> {
        self.0 += bytes;
        if self.0 >= STAGED_BYTES {
            self.flush(ctx)?;
        }
        Ok(())
    }

    /// Submits the staged copies and waits for them, which frees their staging buffers.
    pub(crate) fn flush(&mut self, ctx: &GpuContext) -> Result<()> {
        ctx.queue.submit([]);
        self.0 = 0;
        ctx.wait()
    }
}

/// A buffer being filled in order from pieces on the host ([`GpuContext::streamed_upload`]),
/// so that a large weight matrix never needs a host copy of its own size.
pub struct StreamedUpload<'a> {
    ctx: &'a GpuContext,
    buffer: wgpu::Buffer,
    /// 4-byte values in the buffer, and those written so far.
    len: usize,
    written: usize,
    staged: Staged,
}

impl StreamedUpload<'_> {
    /// Writes `values` after those already written.
    pub fn push<T: bytemuck::Pod>(&mut self, values: &[T]) -> Result<()> {
        if std::mem::size_of::<T>() != 4 {
            bail!("upload expects 4-byte elements");
        }
        if self.written + values.len() > self.len {
            bail!("{} values written after {} overflow an upload of {}", values.len(), self.written, self.len);
        }
        let bytes: &[u8] = bytemuck::cast_slice(values);
        self.ctx.queue.write_buffer(&self.buffer, self.written as u64 * 4, bytes);
        self.written += values.len();
        self.staged.add(self.ctx, bytes.len() as u64)
    }

    /// The buffer, once every value has been written (and copied: nothing stays staged).
    pub fn finish(mut self) -> Result<GpuBuffer> {
        if self.written != self.len {
            bail!("an upload of {} values was finished after {}", self.len, self.written);
        }
        self.staged.flush(self.ctx)?;
        Ok(GpuBuffer { buffer: Some(self.buffer), pool: None, len: self.len })
    }
}

/// Values being copied from a GPU buffer into a host-mappable one, by a copy recorded into
/// some submission (`Recorder::read_back` puts it into the same submit as the work that
/// produces them).
pub struct ReadBack {
    staging: Option<wgpu::Buffer>,
}

impl ReadBack {
    /// Records the copy of `len` 4-byte values at element `offset` of `src` into `encoder`.
    pub(crate) fn record(
        ctx: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        src: &GpuBuffer,
        offset: usize,
        len: usize,
    ) -> Result<Self> {
        if offset + len > src.len {
            bail!("read of {len} values at {offset} past the end of a buffer of {}", src.len);
        }
        if len == 0 {
            return Ok(Self { staging: None });
        }
        let bytes = len as u64 * 4;
        let staging = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        encoder.copy_buffer_to_buffer(src.raw(), offset as u64 * 4, &staging, 0, bytes);
        Ok(Self { staging: Some(staging) })
    }

    /// The values, once `submission` (the one holding the copy) has run; later submissions
    /// may still be running.
    pub fn wait<T: bytemuck::Pod>(self, ctx: &GpuContext, submission: wgpu::SubmissionIndex) -> Result<Vec<T>> {
        if std::mem::size_of::<T>() != 4 {
            bail!("read expects 4-byte elements");
        }
        let Some(staging) = self.staging else {
            return Ok(Vec::new());
        };
        let slice = staging.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        ctx.device
            .poll(wgpu::PollType::Wait { submission_index: Some(submission), timeout: None })
            .map_err(|e| anyhow!("waiting for the GPU: {e}"))?;
        rx.recv()
            .map_err(|_| anyhow!("the GPU dropped a read-back"))?
            .map_err(|e| anyhow!("mapping a read-back buffer: {e}"))?;
        let view = slice.get_mapped_range().map_err(|e| anyhow!("mapping a read-back buffer: {e:?}"))?;
        let out = bytemuck::cast_slice::<u8, T>(&view).to_vec();
        drop(view);
        staging.unmap();
        Ok(out)
    }
}
