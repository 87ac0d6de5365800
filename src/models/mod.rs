//! Model implementations on the engine's kernels.
pub mod config_file;
pub mod fingerprint;
pub mod layers;
pub mod llama;
pub mod model_dir;
pub mod multimodal;
pub mod projector;
pub mod retriever;
pub mod tokenizer;
pub mod var_builder;
pub mod video_features;
pub mod vision;
