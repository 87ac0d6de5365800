//! Frames of a clip: picking, decoding and preprocessing for the video tower
//! (docs/video-tower.md#preprocessing).

pub mod decode;
pub mod listing;
pub mod preprocess;
pub mod resize;
mod structure;

pub use decode::{decode_frame, probe_frame, FrameFormat, FrameInfo, RgbFrame};
pub use preprocess::{load_clip, preprocess_frames, PreprocessConfig, PreprocessedClip};
