//! The vocabulary every ragdrive crate shares, written once: the control signals of a
//! clip and their physical bounds, the prompt's reserved markers, crash-safe file writes, a
//! stable hash (FNV-1a), the seeded generator, a top-k hit, frame sampling, progress reports,
//! and command-line printing that never panics ([`out`](mod@out)). With the `fuzz` feature, also the mutation-fuzzing harness
//! the parser tests of the other crates use (the `fuzz` module).

pub mod atomic;
pub mod fnv;
#[cfg(feature = "fuzz")]
pub mod fuzz;
pub mod out;
pub mod progress;
pub mod prompt_markers;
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
