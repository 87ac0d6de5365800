//! Retrieval for RA-ICL: from a clip to its retrieval key, and from a key to the most
//! similar entries of a memory database, on the GPU (docs/retrieval.md).
//!
//! The data path of one query:
//! 1. the tower's `VisionConfig::preprocess` -> `ragdrive_data::frames::load_clip`;
//! 2. [`pooled_embeddings`] (the tower's `pooled` output: `post_layernorm` of each frame's
//!    CLS after the last layer, averaged over the clip's frames; several clips per forward);
//! 3. [`retrieval_input`]: pooled video embedding ++ the 28 signal values (speed x7,
//!    curvature x7, acceleration x7, course x7) -- what a memory entry stores as its
//!    `retrieval_input`;
//! 4. [`MemoryIndex::query_keys`]: the key the index compares -- the retriever's unit
//!    embedding ([`RetrievalKey::Hybrid`]) or the L2-normalised video part alone
//!    ([`RetrievalKey::Video`], the paper's visual-only ablation);
//! 5. [`MemoryIndex::search`]: exact cosine top-k on the GPU, ties to the lower index,
//!    given entries excluded (a query's own entry).
//!
//! Choice (the paper leaves it open): the video half of the key is the tower's pooled
//! output, computed from the clip's *unrounded* preprocessed frames (the same values
//! `probe vision --frames` feeds the tower), so a clip that is in the memory and is
//! encoded again from its source files gets its stored key back.

mod index;
mod input;
mod key;

pub use index::{exact_topk, MemoryIndex};
pub use input::{clips_per_forward, pooled_embeddings, retrieval_input, SIGNAL_KEY_LEN};
pub use key::{key_rows, normalise_rows, RetrievalKey};
