//! Frames of a clip: picking, decoding and preprocessing for the video tower (issue 4).

pub mod decode;
pub mod listing;
pub mod preprocess;
pub mod resize;

pub use decode::{decode_frame, RgbFrame};
pub use preprocess::{load_clip, preprocess_frames, PreprocessConfig, PreprocessedClip};
