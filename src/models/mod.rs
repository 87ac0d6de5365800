//! Model implementations on the engine's kernels.
pub mod fingerprint;
pub mod json_fields;
pub mod layers;
pub mod llama;
pub mod multimodal;
pub mod projector;
pub mod retriever;
pub mod video_features;
pub mod vision;
