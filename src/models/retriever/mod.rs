//! The retriever (hybrid embedding, docs/retrieval.md): a clip's pooled video
//! embedding concatenated with its 28 control-signal values, through an MLP, to a unit
//! vector compared by cosine similarity.
//!
//! - [`RetrieverConfig`] (`retriever.json`) and [`RetrieverParams`]
//!   (`retriever.safetensors`, names and shapes in [`param_specs`]).
//! - [`Retriever::load`] + [`Retriever::embed`]: inference on the GPU.
//! - [`train`]: triplet-loss training on the GPU (forward, backward, Adam).

pub mod config;
pub mod embed;
pub mod io;
pub mod params;
pub mod train;

pub use config::{RetrieverConfig, CONFIG_FILE};
pub use embed::Retriever;
pub use params::{param_specs, weights_path, ParamSpec, RetrieverParams, TORCH_WEIGHTS_FILE, WEIGHTS_FILE};
