//! Records many dispatches into one command buffer and submits them together, so a whole
//! forward step is one submit. Kernel parameters go into a uniform arena written just
//! before the submit. Dispatches name their bindings (buffers, buffer ranges or weight
//! textures); the recorder maps them to the slots of the kernel's declaration and computes
//! the workgroup grid from the entry's tile.

use anyhow::{anyhow, bail, Result};

use super::buffer::{GpuBuffer, ReadBack};
use super::context::GpuContext;
use super::kernel::{Access, Entry, Extent, Grid, Kernel, KernelModule, KernelParams, PARAMS_SLOT};
use super::texture::WeightTexture;
use super::timer::PassQueries;

/// A dispatch's operand at a binding slot.
#[derive(Clone, Copy)]
pub enum Operand<'b> {
    /// A whole storage buffer.
    Buffer(&'b GpuBuffer),
    /// A weight texture (words_texture.wgsl).
    Texture(&'b WeightTexture),
    /// `bytes` bytes of a buffer from byte `offset`, bound as a uniform (x_uniform.wgsl).
    Uniform { buf: &'b GpuBuffer, offset: u64, bytes: u64 },
}

impl<'b> From<&'b GpuBuffer> for Operand<'b> {
    fn from(buf: &'b GpuBuffer) -> Self {
        Self::Buffer(buf)
    }
}

impl<'b> Operand<'b> {
    /// Whether the operand can sit at a binding of `access`.
    fn fits(&self, access: Access) -> bool {
        matches!(
            (self, access),
            (Self::Buffer(_), Access::Read | Access::ReadWrite)
                | (Self::Texture(_), Access::Read)
                | (Self::Uniform { .. }, Access::Uniform)
        )
    }

    fn kind(&self) -> &'static str {
        match self {
            Self::Buffer(_) => "a buffer",
            Self::Texture(_) => "a texture",
            Self::Uniform { .. } => "a uniform range",
        }
    }

    fn resource(self) -> wgpu::BindingResource<'b> {
        match self {
            Self::Buffer(buf) => buf.raw().as_entire_binding(),
            Self::Texture(tex) => wgpu::BindingResource::TextureView(tex.view()),
            Self::Uniform { buf, offset, bytes } => wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                buffer: buf.raw(),
                offset,
                size: wgpu::BufferSize::new(bytes),
            }),
        }
    }
}

/// Uniform bytes per dispatch (each parameter block starts on a 256-byte boundary).
const PARAM_BYTES: u64 = 256;
const PARAMS_PER_ARENA: u64 = 512;

/// Largest workgroup count per grid dimension that every adapter accepts.
const MAX_GRID: u32 = 65535;

pub struct Recorder<'a> {
    ctx: &'a GpuContext,
    encoder: Option<wgpu::CommandEncoder>,
    pass: Option<wgpu::ComputePass<'static>>,
    arenas: Vec<(wgpu::Buffer, Vec<u8>)>,
    /// Timestamps of each pass, when the context times GPU work.
    queries: Option<PassQueries>,
}

/// Splits a linear workgroup count over x and y (kernels linearise `wg.x + wg.y * nwg.x`).
fn grid(workgroups: u32) -> [u32; 3] {
    if workgroups <= MAX_GRID {
        [workgroups.max(1), 1, 1]
    } else {
        let y = workgroups.div_ceil(MAX_GRID);
        [workgroups.div_ceil(y), y, 1]
    }
}

/// The workgroup grid of `entry` over `extent`: the extent divided by the entry's tile,
/// rounded up, then split ([`Grid::Linear`]) or checked per dimension ([`Grid::Planar`]).
fn workgroups(kernel: &Kernel, entry: &Entry, extent: Extent) -> Result<[u32; 3]> {
    let [x, y] = [0, 1].map(|i| extent.0[i].div_ceil(entry.tile[i] as usize));
    let too_large = || {
        anyhow!("kernel `{}` entry `{}`: {x} x {y} workgroups are too many for one dispatch", kernel.name, entry.name)
    };
    match entry.grid {
        Grid::Linear => {
            let total = x.checked_mul(y).and_then(|n| u32::try_from(n).ok()).ok_or_else(too_large)?;
            let split = grid(total);
            if split[1] > MAX_GRID {
                return Err(too_large());
            }
            Ok(split)
        }
        Grid::Planar => {
            if x > MAX_GRID as usize || y > MAX_GRID as usize {
                return Err(too_large());
            }
            Ok([x as u32, y as u32, 1])
        }
    }
}

/// The (slot, buffer) pairs of a dispatch: exactly the bindings `entry` uses, each once.
fn bind_slots<B: Copy>(kernel: &Kernel, entry: &Entry, buffers: &[(&str, B)]) -> Result<Vec<(u32, B)>> {
    let context = || format!("kernel `{}` entry `{}`", kernel.name, entry.name);
    for (i, (name, _)) in buffers.iter().enumerate() {
        if !entry.bindings.contains(name) {
            let why =
                if kernel.binding(name).is_some() { "is not used by this entry point" } else { "is not declared" };
            bail!("{}: binding `{name}` {why}", context());
        }
        if buffers[..i].iter().any(|(other, _)| other == name) {
            bail!("{}: binding `{name}` given twice", context());
        }
    }
    entry
        .bindings
        .iter()
        .map(|name| {
            let slot =
                kernel.binding(name).ok_or_else(|| anyhow!("{}: binding `{name}` is not declared", context()))?.slot;
            let buf = buffers
                .iter()
                .find(|(given, _)| given == name)
                .ok_or_else(|| anyhow!("{}: binding `{name}` is missing", context()))?
                .1;
            Ok((slot, buf))
        })
        .collect()
}

impl<'a> Recorder<'a> {
    pub fn new(ctx: &'a GpuContext) -> Self {
        let mut encoder = ctx.device.create_command_encoder(&Default::default());
        let mut queries = ctx.timer.as_ref().filter(|t| t.enabled()).map(|_| PassQueries::new(ctx));
        let pass = begin_pass(&mut encoder, queries.as_mut());
        Self { ctx, encoder: Some(encoder), pass: Some(pass), arenas: Vec::new(), queries }
    }

    pub fn ctx(&self) -> &'a GpuContext {
        self.ctx
    }

    fn push_params(&mut self, params: &[u8]) -> (usize, u64) {
        assert!(params.len() as u64 <= PARAM_BYTES, "a parameter block exceeds its 256 bytes");
        let need_new = self.arenas.last().is_none_or(|(_, bytes)| bytes.len() as u64 >= PARAM_BYTES * PARAMS_PER_ARENA);
        if need_new {
            let buffer = self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("params"),
                size: PARAM_BYTES * PARAMS_PER_ARENA,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            self.arenas.push((buffer, Vec::new()));
        }
        let arena = self.arenas.len() - 1;
        let bytes = &mut self.arenas[arena].1;
        let offset = bytes.len() as u64;
        bytes.extend_from_slice(params);
        bytes.resize((offset + PARAM_BYTES) as usize, 0);
        (arena, offset)
    }

    /// Records one dispatch of `entry` of `module` with `params` as its parameter block and
    /// `buffers` at the slots their names are declared at, over the workgroups that cover
    /// `extent` (split over a 2-D grid when needed). A binding the entry does not use, or one
    /// it uses and is not given, is an error naming the kernel, entry and binding.
    pub fn dispatch<P: KernelParams>(
        &mut self,
        module: impl Into<KernelModule>,
        entry: &str,
        params: &P,
        buffers: &[(&str, &GpuBuffer)],
        extent: impl Into<Extent>,
    ) -> Result<()> {
        self.record(module.into(), entry, params, buffers, extent.into())
    }

    /// [`Recorder::dispatch`] with operands that may be buffer ranges bound as uniforms or
    /// weight textures as well as buffers.
    pub fn dispatch_operands<P: KernelParams>(
        &mut self,
        module: impl Into<KernelModule>,
        entry: &str,
        params: &P,
        operands: &[(&str, Operand)],
        extent: impl Into<Extent>,
    ) -> Result<()> {
        self.record(module.into(), entry, params, operands, extent.into())
    }

    fn record<'b, P: KernelParams, O: Copy + Into<Operand<'b>>>(
        &mut self,
        module: KernelModule,
        entry: &str,
        params: &P,
        operands: &[(&str, O)],
        extent: Extent,
    ) -> Result<()> {
        let kernel = module.kernel;
        let entry =
            kernel.entry(entry).ok_or_else(|| anyhow!("kernel `{}` has no entry point `{entry}`", kernel.name))?;
        if P::LAYOUT != kernel.params {
            bail!("kernel `{}` entry `{}`: parameters of another layout", kernel.name, entry.name);
        }
        let needs = module.variant.features();
        if !needs.is_empty() && !self.ctx.device.features().contains(needs) {
            bail!(
                "shader module `{}` needs the device feature(s) {:?}, which this device lacks (for f16 weights: RAGDRIVE_F16=unpack)",
                module.name(),
                needs - self.ctx.device.features()
            );
        }
        // The operands' bind group entries, each checked against its binding's access; the
        // parameter block's entry goes last, once everything else is known to be valid.
        let mut entries = Vec::with_capacity(entry.bindings.len() + 1);
        for (slot, operand) in bind_slots(kernel, entry, operands)? {
            let operand: Operand = operand.into();
            if let Some(binding) = kernel.bindings.iter().find(|b| b.slot == slot).filter(|b| !operand.fits(b.access)) {
                bail!(
                    "kernel `{}` entry `{}`: binding `{}` is {:?}, given {}",
                    kernel.name,
                    entry.name,
                    binding.name,
                    binding.access,
                    operand.kind()
                );
            }
            entries.push(wgpu::BindGroupEntry { binding: slot, resource: operand.resource() });
        }
        let workgroups = workgroups(kernel, entry, extent)?;
        let pipeline = self.ctx.pipeline(module, entry);
        let (arena, offset) = self.push_params(bytemuck::bytes_of(params));
        entries.push(wgpu::BindGroupEntry {
            binding: PARAMS_SLOT,
            resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                buffer: &self.arenas[arena].0,
                offset,
                size: wgpu::BufferSize::new(std::mem::size_of::<P>() as u64),
            }),
        });
        let bind_group = self.ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(entry.name),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        });
        let pass = self.pass.as_mut().expect("pass open while recording");
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &bind_group, &[]);
        pass.dispatch_workgroups(workgroups[0], workgroups[1], workgroups[2]);
        Ok(())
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

    /// Copies `len` 4-byte values of `src` at element `offset` back to the host, in stream
    /// order: the values are ready once this recording's submission has run
    /// ([`ReadBack::wait`] with the index [`Recorder::submit`] returns).
    pub fn read_back(&mut self, src: &GpuBuffer, offset: usize, len: usize) -> Result<ReadBack> {
        self.pass = None;
        let encoder = self.encoder.as_mut().expect("encoder open while recording");
        let back = ReadBack::record(self.ctx, encoder, src, offset, len)?;
        self.pass = Some(begin_pass(encoder, self.queries.as_mut()));
        Ok(back)
    }

    /// Submits everything recorded, in one command buffer; the index says when it has run.
    pub fn submit(mut self) -> Result<wgpu::SubmissionIndex> {
        self.pass = None;
        for (buffer, bytes) in &self.arenas {
            self.ctx.queue.write_buffer(buffer, 0, bytes);
        }
        let mut encoder = self.encoder.take().expect("encoder present");
        let timestamps = self.queries.as_ref().and_then(|q| q.resolve(self.ctx, &mut encoder));
        let index = self.ctx.queue.submit([encoder.finish()]);
        if let (Some(timer), Some(t)) = (&self.ctx.timer, timestamps) {
            timer.push(t);
        }
        Ok(index)
    }
}

/// Opens a compute pass, with timestamp writes while `queries` has room.
fn begin_pass(encoder: &mut wgpu::CommandEncoder, queries: Option<&mut PassQueries>) -> wgpu::ComputePass<'static> {
    let timestamp_writes = queries.and_then(PassQueries::next);
    encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: None, timestamp_writes }).forget_lifetime()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gpu::kernel::{Binding, ParamsLayout, Variant};

    const TEST: Kernel = Kernel {
        name: "test",
        sources: &[],
        params: ParamsLayout { size: 16, fields: &[] },
        bindings: &[Binding::read("x", 1), Binding::read("y", 2), Binding::read_write("out", 3)],
        entries: &[
            Entry::linear("rows", [64, 1, 1], [1, 1], &["x", "out"]),
            Entry::linear("tiles", [64, 1, 1], [64, 1], &["x", "y", "out"]),
            Entry::planar("blocks", [8, 8, 1], [32, 32], &["x", "out"]),
        ],
        variants: Variant::ONLY,
    };

    fn wg(entry: &str, extent: impl Into<Extent>) -> Result<[u32; 3]> {
        workgroups(&TEST, TEST.entry(entry).unwrap(), extent.into())
    }

    #[test]
    fn linear_grids_split_over_y_past_one_dimension() {
        assert_eq!(wg("rows", 0).unwrap(), [1, 1, 1]);
        assert_eq!(wg("rows", 65535).unwrap(), [65535, 1, 1]);
        assert_eq!(wg("rows", 65536).unwrap(), [32768, 2, 1]);
        // 3 tiles of 64 queries times 5 heads: 15 workgroups, numbered linearly.
        assert_eq!(wg("tiles", [129, 5]).unwrap(), [15, 1, 1]);
        assert!(wg("rows", [1 << 20, 1 << 20]).is_err());
    }

    #[test]
    fn planar_grids_keep_x_and_y_and_refuse_oversize() {
        assert_eq!(wg("blocks", [33, 64]).unwrap(), [2, 2, 1]);
        let err = wg("blocks", [32 * 65536, 1]).unwrap_err().to_string();
        assert!(err.contains("kernel `test` entry `blocks`"), "{err}");
    }

    #[test]
    fn bindings_map_to_declared_slots_in_entry_order() {
        let entry = TEST.entry("tiles").unwrap();
        let slots = bind_slots(&TEST, entry, &[("out", 'o'), ("y", 'y'), ("x", 'x')]).unwrap();
        assert_eq!(slots, [(1, 'x'), (2, 'y'), (3, 'o')]);
    }

    #[test]
    fn binding_errors_name_kernel_entry_and_binding() {
        let rows = TEST.entry("rows").unwrap();
        let err = |given: &[(&str, char)]| bind_slots(&TEST, rows, given).unwrap_err().to_string();
        assert_eq!(err(&[("x", 'x')]), "kernel `test` entry `rows`: binding `out` is missing");
        assert_eq!(
            err(&[("x", 'x'), ("y", 'y'), ("out", 'o')]),
            "kernel `test` entry `rows`: binding `y` is not used by this entry point"
        );
        assert_eq!(err(&[("z", 'z')]), "kernel `test` entry `rows`: binding `z` is not declared");
        assert_eq!(err(&[("x", 'x'), ("x", 'x')]), "kernel `test` entry `rows`: binding `x` given twice");
    }
}
