//! Typed wrappers around the WGSL kernels in `shaders/`, one module per kernel family.
//! Each wrapper validates its views against the buffers and records dispatches.

pub mod argmax;
pub mod attention;
pub mod elementwise;
pub mod embedding;
pub mod im2col;
pub mod l2norm;
pub mod matmul;
pub mod matrix;
pub mod norm;
pub mod rope;
pub mod topk;
pub mod train;
pub mod video_rows;
pub mod views;

pub use elementwise::{Activation, Span};
pub use matrix::Matrix;
pub use views::Rows;
