//! The memory database of RAG-Driver: human-explained driving clips, stored so that new
//! experience is added without retraining, plus the CPU side of retrieval and the TF-IDF
//! triplet mining used to train the retriever.
//!
//! # Storage
//! A memory is a directory (format in docs/memory-format.md, version [`FORMAT_VERSION`]):
//! immutable segment files holding entries (text, signals, retriever input, frames),
//! per-segment embedding files, and a `MANIFEST` that names them. Every change writes new
//! files and then replaces the manifest atomically, so a crash or a full disk leaves the
//! previous state. [`Memory::open`] checks magic, version, lengths and checksums and says
//! which file is wrong and how.
//!
//! - [`Memory::create`] / [`Memory::open`]
//! - [`Memory::append`] or [`Memory::begin_append`] (or [`Memory::begin_append_waiting`],
//!   which waits for another writer's lock) + [`Appender::push`] + [`Appender::commit`]
//!   (streaming), with [`DuplicatePolicy`]; [`MemoryEntry::validate`] refuses non-finite
//!   numbers and texts holding the prompt's reserved markers
//! - [`Memory::verify`]: frame checksums and every stored entry checked as on append
//! - [`Memory::embeddings`] (`[N, D]` contiguous, for one GPU upload),
//!   [`Memory::retrieval_inputs`] (`[N, video_dim + 28]`), [`Memory::entry`],
//!   [`Memory::find_id`], [`Memory::records`]
//! - [`Memory::replace_embeddings`] after retriever retraining;
//!   [`Memory::open_for_reembed`] ([`ReembedMemory`]) opens a memory whose embedding files
//!   are damaged or missing, to rebuild them
//! - [`VideoCache`]: encoded example videos under `MEM/cache/`, keyed by entry id and
//!   model fingerprint
//! - [`search::top_k`]: CPU cosine top-k, the reference for the GPU search
//! - [`tfidf`]: scikit-learn-compatible TF-IDF and deterministic positive/negative mining
//!
//! # CLI ([`cli`])
//! - `ragdrive memory info --memory MEM [--json] [--verify]`: implemented by
//!   [`cli::run_info`]: entry count, format version and generation, dims, frame
//!   geometry, retriever and model fingerprints, bytes on disk (segments, embeddings,
//!   manifest, video cache), histogram of coarse action kinds; `--verify` first checksums
//!   all frames and checks every stored entry ([`Memory::verify`]).
//! - `ragdrive memory build --model DIR --retriever DIR --data MANIFEST.jsonl --out MEM`
//!   ([`cli::BuildArgs`]), `ragdrive memory add --memory MEM --data MORE.jsonl
//!   [--replace] [--wait SECONDS]` ([`cli::AddArgs`]), `ragdrive memory search --memory MEM (--clip
//!   CLIP.json | --id ID) [-k 2] [--json]` ([`cli::SearchArgs`]): argument types only;
//!   the `ragdrive` binary runs them with the engine (`src/cli/memory.rs`, which adds
//!   the engine's flags: `--key`, `--model`/`--retriever` for `add` and `search --clip`,
//!   tower options), using [`Memory`] and
//!   [`cli::print_search_hits`]; it also adds `memory reembed` and `memory neighbours`.
//! - Fingerprints in the header are computed by the engine (`ragdrive::models::fingerprint`); this crate only stores and compares
//!   them.

mod action_kind;
mod cache;
pub mod cli;
mod codec;
mod embfile;
mod entry;
mod error;
mod lock;
mod manifest;
mod reembed;
pub mod search;
mod segment;
mod store;
pub mod tfidf;

pub use action_kind::classify as action_kind;
pub use cache::{CachedVideo, VideoCache};
pub use entry::{EntryRecord, FrameGeometry, Frames, MemoryEntry, Signals, NORM_TOLERANCE};
pub use error::{MemoryError, Result};
pub use manifest::MemoryHeader;
pub use reembed::ReembedMemory;
pub use store::{AppendSummary, Appender, DiskUsage, DuplicatePolicy, Memory};

/// Version of every file kind of the on-disk format (docs/memory-format.md).
pub const FORMAT_VERSION: u32 = 2;
