//! LLaMA / Vicuna decoder: configuration, weights on the GPU, KV-cached decoding sessions.

pub mod config;
pub mod defaulted;
pub mod load;
pub mod model;
pub mod session;

pub use config::LlamaConfig;
pub use load::{choose_format, LanguageModel};
pub use model::{KvCache, Llama};
pub use session::{Sampling, Segment, Session};
