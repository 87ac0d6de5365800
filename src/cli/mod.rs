//! Command-line front ends of the library modules (wired into the binary by `src/main.rs`).

pub mod probe_vision;
pub mod video_budget;
