//! LLaMA / Vicuna decoder: configuration, weights on the GPU, KV-cached decoding sessions.

pub mod config;
pub mod model;
pub mod session;

pub use config::{LlamaConfig, TensorNames};
pub use model::{KvCache, Llama};
pub use session::{Sampling, Segment, Session};
pub mod load;
pub use load::{choose_format, LanguageModel};
