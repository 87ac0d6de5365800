//! The vocabulary every ragdrive crate shares, written once: the control signals of a
//! clip, crash-safe file writes, a stable hash, the seeded generator, a top-k hit and frame
//! sampling.

pub mod atomic;
pub mod fnv;
pub mod progress;
pub mod rng;
pub mod sampling;
pub mod signals;

/// One result of a top-k search: the entry's index and its similarity score.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Hit {
    /// Entry index in the searched rows.
    pub index: usize,
    /// Cosine similarity (dot product of L2-normalised vectors).
    pub score: f32,
}
