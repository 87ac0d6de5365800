//! Model implementations on the engine's kernels.
pub mod llama;
pub mod retriever;
