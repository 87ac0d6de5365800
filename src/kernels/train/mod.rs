//! Kernels for training (backpropagation and optimisation), used by the retriever's
//! trainer: a strided general matmul for `dX = dY W` and `dW = dY^T X`, the erf GELU
//! gradient, column sums (bias and LayerNorm parameter gradients), the triplet margin loss
//! with its gradient, and the Adam update.

pub mod adam;
pub mod column_sums;
pub mod gelu_grad;
pub mod gemm;
pub mod triplet;
