//! What the `ragdrive` commands run, without the command line: plain paths and option
//! structs in, results out, progress through [`crate::progress::Progress`], nothing
//! printed.
//!
//! - RA-ICL: [`open::Pipeline`] opens the model, memory and retriever; the [`Scheduler`]
//!   runs one query through the video tower, retrieval and the three-turn conversation;
//!   [`eval::EvalRun`] runs a test set resumably and scores it; [`report`] writes the
//!   HTML page of results; [`query_source`] reads a query clip.
//! - The memory: [`memory_ops`] (build, add, search, re-embed), [`neighbours`], the clip
//!   [`encoder`] they share and a memory's [`sources`] (what it was built with).
//! - Single models: [`generate`], [`probes`] and the [`video_input`] they read.
//! - Model directories: [`inspect`], and [`convert`] to safetensors.
//! - [`bench`]: what an adapter does with a model or a model shape (`ragdrive bench`).

pub mod bench;
pub mod convert;
pub mod encoder;
pub mod eval;
pub mod generate;
pub mod inspect;
pub mod manifest;
pub mod memory_ops;
pub mod neighbours;
pub mod open;
pub mod probes;
pub mod query_source;
pub mod report;
pub mod scheduler;
pub mod sources;
pub mod video_input;

pub use scheduler::{Example, GpuTimings, Inference, Options, Query, Retrieval, Scheduler, Timings, Turn, TurnMode};
