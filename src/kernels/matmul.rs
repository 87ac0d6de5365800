//! `Y = X W^T + b` (PyTorch Linear): tiled / register-blocked / broadcast matmul and a coalesced
//! matrix-vector kernel for one-row decode, run once per row-chunk of W; optionally added
//! to Y (a residual add fused into the store).

use anyhow::{bail, Result};

use super::matrix::Matrix;
use super::views::{u32_of, Rows};
use crate::gpu::kernel::{kernel_params, Binding, Entry, Kernel, KernelParams};
use crate::gpu::policy::{uniform_input_fits, X_UNIFORM_BYTES};
use crate::gpu::shaders::{wgsl, MATMUL_WEIGHT_VARIANTS};
use crate::gpu::{GpuBuffer, GpuContext, KernelFamily, KernelPolicy, MatvecInput, MatvecReduction, Operand, Recorder};

kernel_params! {
    struct Params {
        m: u32,
        n: u32,
        k: u32,
        has_bias: u32,
        x_stride: u32,
        w_stride: u32,
        y_stride: u32,
        y_offset: u32,
        bias_offset: u32,
        x_offset: u32,
        accumulate: u32,
        _pad0: u32,
    }
}

/// Every entry point reads the weight `w`, the input `x` and the bias (a one-word dummy
/// without one) and writes `y`.
const OPERANDS: &[&str] = &["w", "x", "bias", "y"];

const BINDINGS: &[Binding] =
    &[Binding::read("w", 1), Binding::read("x", 2), Binding::read("bias", 3), Binding::read_write("y", 4)];

/// [`BINDINGS`] with `x` a uniform (x_uniform.wgsl).
const UNIFORM_X_BINDINGS: &[Binding] =
    &[Binding::read("w", 1), Binding::uniform("x", 2), Binding::read("bias", 3), Binding::read_write("y", 4)];

/// The matmul over the extent [N, M] (output columns along x, rows along y), one variant
/// per weight loader (each format, and f16 read natively).
pub const MATMUL: Kernel = Kernel {
    name: "matmul",
    sources: &[wgsl!("linear_io.wgsl"), wgsl!("x_storage.wgsl"), wgsl!("matmul.wgsl")],
    params: Params::LAYOUT,
    bindings: BINDINGS,
    entries: &[
        // 8x8 invocations, 4x4 outputs each.
        Entry::planar("mm_register", [8, 8, 1], [32, 32], OPERANDS),
        // 16x16 invocations, 4x4 outputs each, K staged through workgroup memory.
        Entry::planar("mm_tiled", [16, 16, 1], [64, 64], OPERANDS),
    ],
    variants: MATMUL_WEIGHT_VARIANTS,
};

/// [`MATMUL`]'s register blocks with X shared across subgroup lanes by shuffles
/// (matmul_broadcast.wgsl): the broadcast family's kernel, for CPU adapters.
pub const MATMUL_BROADCAST: Kernel = Kernel {
    name: "matmul_broadcast",
    sources: &[wgsl!("linear_io.wgsl"), wgsl!("x_storage.wgsl"), wgsl!("matmul_broadcast.wgsl")],
    params: Params::LAYOUT,
    bindings: BINDINGS,
    // 64 invocations, 16 rows x 8 columns each (one block of 16 rows per workgroup).
    entries: &[Entry::planar("mm_broadcast", [64, 1, 1], [512, 16], OPERANDS)],
    variants: MATMUL_WEIGHT_VARIANTS,
};

/// Output rows one matrix-vector workgroup computes (`MV_ROWS` in matvec.wgsl).
const MATVEC_ROWS: u32 = 8;

/// From this K on, every one of the matrix-vector workgroup's 64 invocations has at least one
/// 32-value block to read, and the kernels step over K by blocks (matvec_blocks.wgsl);
/// below it by 8 values (matvec_span.wgsl), which keeps the invocations busy.
pub const MATVEC_BLOCKS_MIN_K: usize = 64 * 32;

/// A matrix-vector kernel (M = 1) over the extent N: matvec.wgsl, a step file and a
/// reduction file (docs/kernels.md), its input from a storage buffer or a uniform.
macro_rules! matvec_kernel {
    ($name:literal, $step:literal, $reduction:literal) => {
        matvec_kernel!($name, $step, $reduction, "x_storage.wgsl", BINDINGS)
    };
    ($name:literal, $step:literal, $reduction:literal, uniform x) => {
        matvec_kernel!($name, $step, $reduction, "x_uniform.wgsl", UNIFORM_X_BINDINGS)
    };
    ($name:literal, $step:literal, $reduction:literal, $x:literal, $bindings:expr) => {
        Kernel {
            name: $name,
            sources: &[wgsl!("linear_io.wgsl"), wgsl!($x), wgsl!("matvec.wgsl"), wgsl!($step), wgsl!($reduction)],
            params: Params::LAYOUT,
            bindings: $bindings,
            entries: &[Entry::linear("matvec", [64, 1, 1], [MATVEC_ROWS, 1], OPERANDS)],
            variants: MATMUL_WEIGHT_VARIANTS,
        }
    };
}

/// Matrix-vector kernels reduced with subgroup operations, stepping by 8 values or by blocks.
pub const MATVEC_SUBGROUP: Kernel = matvec_kernel!("matvec_subgroup", "matvec_span.wgsl", "matvec_subgroup.wgsl");
pub const MATVEC_SUBGROUP_BLOCKS: Kernel =
    matvec_kernel!("matvec_subgroup_blocks", "matvec_blocks.wgsl", "matvec_subgroup.wgsl");

/// The same with a workgroup-memory tree reduction instead.
pub const MATVEC_TREE: Kernel = matvec_kernel!("matvec_tree", "matvec_span.wgsl", "matvec_tree.wgsl");
pub const MATVEC_TREE_BLOCKS: Kernel = matvec_kernel!("matvec_tree_blocks", "matvec_blocks.wgsl", "matvec_tree.wgsl");

/// The four with x read through a uniform binding ([`MatvecInput::Uniform`]).
pub const MATVEC_SUBGROUP_UNIFORM_X: Kernel =
    matvec_kernel!("matvec_subgroup_uniform_x", "matvec_span.wgsl", "matvec_subgroup.wgsl", uniform x);
pub const MATVEC_SUBGROUP_BLOCKS_UNIFORM_X: Kernel =
    matvec_kernel!("matvec_subgroup_blocks_uniform_x", "matvec_blocks.wgsl", "matvec_subgroup.wgsl", uniform x);
pub const MATVEC_TREE_UNIFORM_X: Kernel =
    matvec_kernel!("matvec_tree_uniform_x", "matvec_span.wgsl", "matvec_tree.wgsl", uniform x);
pub const MATVEC_TREE_BLOCKS_UNIFORM_X: Kernel =
    matvec_kernel!("matvec_tree_blocks_uniform_x", "matvec_blocks.wgsl", "matvec_tree.wgsl", uniform x);

/// The kernel and entry point of a matmul of `m` rows and depth `k` under `policy`, with a
/// one-row input bound as a uniform where `uniform_x`.
fn entry_point(policy: &KernelPolicy, m: usize, k: usize, uniform_x: bool) -> (&'static Kernel, &'static str) {
    let blocks = k >= MATVEC_BLOCKS_MIN_K;
    let kernel = match (m == 1, policy.matvec, policy.family) {
        (true, MatvecReduction::Subgroup, _) => match (blocks, uniform_x) {
            (true, true) => &MATVEC_SUBGROUP_BLOCKS_UNIFORM_X,
            (true, false) => &MATVEC_SUBGROUP_BLOCKS,
            (false, true) => &MATVEC_SUBGROUP_UNIFORM_X,
            (false, false) => &MATVEC_SUBGROUP,
        },
        (true, MatvecReduction::Tree, _) => match (blocks, uniform_x) {
            (true, true) => &MATVEC_TREE_BLOCKS_UNIFORM_X,
            (true, false) => &MATVEC_TREE_BLOCKS,
            (false, true) => &MATVEC_TREE_UNIFORM_X,
            (false, false) => &MATVEC_TREE,
        },
        (false, _, KernelFamily::RegisterBlocked) => return (&MATMUL, "mm_register"),
        (false, _, KernelFamily::Broadcast) => return (&MATMUL_BROADCAST, "mm_broadcast"),
        (false, _, KernelFamily::Tiled) => return (&MATMUL, "mm_tiled"),
    };
    (kernel, "matvec")
}

/// Where a one-row input `x` of `k` values binds as a uniform under `policy`: the binding's
/// byte offset in `x.buf` (a multiple of the device's uniform-offset alignment) and the
/// row's first element counted from there. None where the policy reads storage or the
/// device allows no such binding, where the buffer is smaller than one [`X_UNIFORM_BYTES`]
/// binding (pooled buffers are not: `GpuContext::scratch`), or where the row does not fit
/// in one from an aligned offset.
pub fn uniform_x(ctx: &GpuContext, policy: &KernelPolicy, x: Rows, k: usize) -> Option<(u64, usize)> {
    let size = x.buf.raw().size();
    let allowed = uniform_input_fits(ctx.limits.max_uniform_buffer_binding_size);
    if policy.matvec_input != MatvecInput::Uniform || x.rows != 1 || !allowed || size < X_UNIFORM_BYTES {
        return None;
    }
    let align = ctx.limits.min_uniform_buffer_offset_alignment.max(4) as u64;
    let start = x.offset as u64 * 4;
    // The binding starts at or below the row, and no later than its end fits the buffer.
    let offset = start.min(size - X_UNIFORM_BYTES) / align * align;
    let fits = start - offset + k as u64 * 4 <= X_UNIFORM_BYTES;
    fits.then_some((offset, ((start - offset) / 4) as usize))
}

/// Records `y = x w^T (+ bias)` for x [M, K] and w [N, K]; y gets N columns of each row.
pub fn linear(rec: &mut Recorder, x: Rows, w: &Matrix, bias: Option<&GpuBuffer>, y: Rows) -> Result<()> {
    let policy = rec.ctx().policy;
    linear_with(rec, &policy, x, w, bias, y, false)
}

/// Records `y += x w^T (+ bias)`: [`linear`] with the residual add fused into the store.
pub fn linear_add(rec: &mut Recorder, x: Rows, w: &Matrix, bias: Option<&GpuBuffer>, y: Rows) -> Result<()> {
    let policy = rec.ctx().policy;
    linear_with(rec, &policy, x, w, bias, y, true)
}

/// [`linear`] (or, with `accumulate`, [`linear_add`]) under an explicit kernel policy: tests
/// and benchmarks cover every family and matrix-vector reduction.
pub fn linear_with(
    rec: &mut Recorder,
    policy: &KernelPolicy,
    x: Rows,
    w: &Matrix,
    bias: Option<&GpuBuffer>,
    y: Rows,
    accumulate: bool,
) -> Result<()> {
    x.check(w.cols, "matmul input")?;
    y.check(w.rows, "matmul output")?;
    if x.rows != y.rows {
        bail!("matmul: {} input rows but {} output rows", x.rows, y.rows);
    }
    if let Some(b) = bias {
        if b.len < w.rows {
            bail!("matmul: bias has {} values, weight has {} rows", b.len, w.rows);
        }
    }
    let dummy = rec.ctx().dummy();
    let ux = uniform_x(rec.ctx(), policy, x, w.cols);
    let (kernel, entry) = entry_point(policy, x.rows, w.cols, ux.is_some());
    let module = kernel.variant(policy.weight_variant(w.format, w.storage()));
    let (x_operand, x_offset) = match ux {
        Some((offset, first)) => (Operand::Uniform { buf: x.buf, offset, bytes: X_UNIFORM_BYTES }, first),
        None => (Operand::Buffer(x.buf), x.offset),
    };
    for chunk in &w.chunks {
        let n = chunk.rows;
        let params = Params {
            m: u32_of(x.rows, "rows")?,
            n: u32_of(n, "cols")?,
            k: u32_of(w.cols, "K")?,
            has_bias: bias.is_some() as u32,
            x_stride: u32_of(x.stride, "x stride")?,
            w_stride: u32_of(w.stride, "w stride")?,
            y_stride: u32_of(y.stride, "y stride")?,
            y_offset: u32_of(y.offset + chunk.row0, "y offset")?,
            bias_offset: u32_of(chunk.row0, "bias offset")?,
            x_offset: u32_of(x_offset, "x offset")?,
            accumulate: accumulate as u32,
            ..Default::default()
        };
        rec.dispatch_operands(
            module,
            entry,
            &params,
            &[("w", chunk.operand()), ("x", x_operand), ("bias", bias.unwrap_or(dummy).into()), ("y", y.buf.into())],
            [n, x.rows],
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The uniform input binding the wrapper sizes is the array x_uniform.wgsl declares.
    #[test]
    fn uniform_x_binding_is_the_shaders_array() {
        let text = wgsl!("x_uniform.wgsl").text;
        let vec4s = X_UNIFORM_BYTES / 16;
        assert!(text.contains(&format!("const X_UNIFORM_VEC4S: u32 = {vec4s}u;")), "{text}");
    }
}
