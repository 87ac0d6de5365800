//! Records many dispatches into one command buffer and submits them together, so a whole
//! forward step is one submit. Kernel parameters go into a uniform arena written just
//! before the submit.

use anyhow::Result;

use super::buffer::GpuBuffer;
use super::context::GpuContext;
use super::shaders::ShaderSource;
use super::timer::PassQueries;

/// Uniform bytes per dispatch (each parameter block starts on a 256-byte boundary).
const PARAM_SLOT: u64 = 256;
const SLOTS_PER_ARENA: u64 = 512;

/// Largest workgroup count per grid dimension that every adapter accepts.
const MAX_GRID: u32 = 65535;

pub struct Recorder<'a> {
    ctx: &'a GpuContext,
    encoder: Option<wgpu::CommandEncoder>,
    pass: Option<wgpu::ComputePass<'static>>,
    arenas: Vec<(wgpu::Buffer, Vec<u8>)>,
    dispatches: usize,
    /// Timestamps of each pass, when the context times GPU work.
    queries: Option<PassQueries>,
}

/// Splits a linear workgroup count over x and y (kernels linearise `wg.x + wg.y * nwg.x`).
pub fn grid(workgroups: u32) -> [u32; 3] {
    if workgroups <= MAX_GRID {
        [workgroups.max(1), 1, 1]
    } else {
        let y = workgroups.div_ceil(MAX_GRID);
        [workgroups.div_ceil(y), y, 1]
    }
}

impl<'a> Recorder<'a> {
    pub fn new(ctx: &'a GpuContext) -> Self {
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        let mut queries = ctx.timer.as_ref().filter(|t| t.enabled()).map(|_| PassQueries::new(ctx));
        let pass = begin_pass(&mut encoder, queries.as_mut());
        Self { ctx, encoder: Some(encoder), pass: Some(pass), arenas: Vec::new(), dispatches: 0, queries }
    }

    pub fn ctx(&self) -> &'a GpuContext {
        self.ctx
    }

    fn param_slot(&mut self, params: &[u8]) -> (usize, u64) {
        assert!(params.len() as u64 <= PARAM_SLOT, "kernel parameters exceed one slot");
        let need_new = self.arenas.last().is_none_or(|(_, bytes)| bytes.len() as u64 >= PARAM_SLOT * SLOTS_PER_ARENA);
        if need_new {
            let buffer = self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("params"),
                size: PARAM_SLOT * SLOTS_PER_ARENA,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            self.arenas.push((buffer, Vec::new()));
        }
        let arena = self.arenas.len() - 1;
        let bytes = &mut self.arenas[arena].1;
        let offset = bytes.len() as u64;
        bytes.extend_from_slice(params);
        bytes.resize((offset + PARAM_SLOT) as usize, 0);
        (arena, offset)
    }

    /// Records one dispatch of `entry` with `params` at binding 0 and `buffers` at the given
    /// binding indices, over `workgroups` workgroups (split over a 2D grid when needed).
    pub fn dispatch<P: bytemuck::Pod>(
        &mut self,
        source: &'static ShaderSource,
        entry: &'static str,
        params: &P,
        buffers: &[(u32, &GpuBuffer)],
        workgroups: [u32; 3],
    ) {
        let pipeline = self.ctx.pipeline(source, entry);
        let (arena, offset) = self.param_slot(bytemuck::bytes_of(params));
        let mut entries = vec![wgpu::BindGroupEntry {
            binding: 0,
            resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                buffer: &self.arenas[arena].0,
                offset,
                size: wgpu::BufferSize::new(std::mem::size_of::<P>() as u64),
            }),
        }];
        entries.extend(
            buffers.iter().map(|(binding, buf)| wgpu::BindGroupEntry {
                binding: *binding,
                resource: buf.raw().as_entire_binding(),
            }),
        );
        let bind_group = self.ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(entry),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        });
        let pass = self.pass.as_mut().expect("pass open while recording");
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &bind_group, &[]);
        pass.dispatch_workgroups(workgroups[0], workgroups[1], workgroups[2]);
        self.dispatches += 1;
    }

    /// Copies `len` 4-byte values between buffers, in stream order with the dispatches.
    pub fn copy(&mut self, src: &GpuBuffer, src_offset: usize, dst: &GpuBuffer, dst_offset: usize, len: usize) {
        self.pass = None;
        let encoder = self.encoder.as_mut().expect("encoder open while recording");
        encoder.copy_buffer_to_buffer(
            src.raw(),
            src_offset as u64 * 4,
            dst.raw(),
            dst_offset as u64 * 4,
            len as u64 * 4,
        );
        self.pass = Some(begin_pass(encoder, self.queries.as_mut()));
    }

    /// Number of dispatches recorded so far.
    pub fn dispatches(&self) -> usize {
        self.dispatches
    }

    /// Submits everything recorded, in one command buffer.
    pub fn submit(mut self) -> Result<()> {
        self.pass = None;
        for (buffer, bytes) in &self.arenas {
            self.ctx.queue.write_buffer(buffer, 0, bytes);
        }
        let mut encoder = self.encoder.take().expect("encoder present");
        let timestamps = self.queries.as_ref().and_then(|q| q.resolve(self.ctx, &mut encoder));
        self.ctx.queue.submit([encoder.finish()]);
        if let (Some(timer), Some(t)) = (&self.ctx.timer, timestamps) {
            timer.push(t);
        }
        Ok(())
    }
}

/// Opens a compute pass, with timestamp writes while `queries` has room.
fn begin_pass(encoder: &mut wgpu::CommandEncoder, queries: Option<&mut PassQueries>) -> wgpu::ComputePass<'static> {
    let timestamp_writes = queries.and_then(PassQueries::next);
    encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: None, timestamp_writes }).forget_lifetime()
}
