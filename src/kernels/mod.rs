//! Typed wrappers around the WGSL kernels in `shaders/`, one module per kernel family.
//! Each module declares its kernels (`crate::gpu::kernel::Kernel`: files, variants,
//! parameter block, bindings, entry points), validates its views against the buffers and
//! records dispatches by binding name.

pub mod argmax;
pub mod attention;
pub mod elementwise;
pub mod embedding;
pub mod fma_peak;
pub mod im2col;
pub mod l2norm;
pub mod matmul;
pub mod matrix;
pub mod norm;
pub mod quant;
pub mod read_peak;
pub mod rope;
pub mod topk;
pub mod train;
pub mod video_rows;
pub mod views;

use crate::gpu::Kernel;

pub use elementwise::{Activation, Span};
pub use matrix::Matrix;
pub use views::Rows;

/// Every kernel the engine compiles; the naga and contract tests check each variant of each.
pub const ALL: &[&Kernel] = &[
    &argmax::ARGMAX,
    &attention::ATTENTION,
    &attention::ATTENTION_TILED,
    &elementwise::ELEMENTWISE,
    &embedding::EMBEDDING,
    &fma_peak::FMA_PEAK,
    &im2col::IM2COL,
    &l2norm::L2NORM,
    &matmul::MATMUL,
    &matmul::MATMUL_BROADCAST,
    &matmul::MATVEC_SUBGROUP,
    &matmul::MATVEC_SUBGROUP_BLOCKS,
    &matmul::MATVEC_TREE,
    &matmul::MATVEC_TREE_BLOCKS,
    &matmul::MATVEC_SUBGROUP_UNIFORM_X,
    &matmul::MATVEC_SUBGROUP_BLOCKS_UNIFORM_X,
    &matmul::MATVEC_TREE_UNIFORM_X,
    &matmul::MATVEC_TREE_BLOCKS_UNIFORM_X,
    &norm::NORM,
    &read_peak::READ_PEAK,
    &rope::ROPE,
    &topk::TOPK,
    &train::adam::ADAM,
    &train::column_sums::COLUMN_SUMS,
    &train::gemm::GEMM,
    &train::triplet::TRIPLET,
    &video_rows::VIDEO_ROWS,
];
