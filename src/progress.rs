//! Progress of long jobs, reported by the library and drawn by the command line
//! (the trait lives in `ragdrive_core` so that every crate reports the same way).

pub use ragdrive_core::progress::{Progress, Silent};
