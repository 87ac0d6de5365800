//! The `ragdrive` command line: one module per command that the engine crate implements
//! (flags, a call into `ragdrive::pipeline`, printing), the flag groups they share, and
//! progress bars; the commands of the workspace crates (score, data, memory info) are
//! wired in `main.rs`.

pub mod adapters;
pub mod args;
pub mod bench;
pub mod convert;
pub mod demo;
pub mod eval;
pub mod generate;
pub mod infer;
pub mod inputs;
pub mod inspect;
pub mod memory;
pub mod pipeline_args;
pub mod print;
pub mod probe_lm;
pub mod probe_mllm;
pub mod probe_topk;
pub mod probe_vision;
pub mod progress;
pub mod prompt;
pub mod retriever;
pub mod tokenize;
pub mod values;
