//! ragdrive: a GPU-first inference engine on wgpu for RAG-Driver.

pub mod gpu;
pub mod kernels;
pub mod models;
pub mod pipeline;
pub mod progress;
pub mod retrieval;
pub mod weights;
