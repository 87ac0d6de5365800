//! Every kernel against a plain-Rust CPU reference, on the default adapter (lavapipe in CI),
//! plus naga validation and translation of every shader module and the reflection test of
//! every kernel's declaration against its WGSL.

mod common;

mod attention;
mod contract;
mod elementwise;
mod embedding;
mod matmul;
mod misc;
mod naga_validation;
mod norm;
mod quant;
mod topk;
mod train;
mod video_rows;
