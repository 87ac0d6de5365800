//! ragdrive: a GPU-first inference engine on wgpu for RAG-Driver.

pub mod gpu;
pub mod kernels;
