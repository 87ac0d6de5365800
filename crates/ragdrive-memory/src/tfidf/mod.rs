//! TF-IDF mining of triplets for retriever training (docs/retrieval.md, Triplet mining).
//!
//! RAG-Driver (`retrieval/matching.py`) vectorises `action + " " + justification` of
//! every training sample with scikit-learn's `TfidfVectorizer()` defaults, takes the
//! cosine similarity matrix, zeroes its diagonal and mines, for every sample, positives
//! from the top of the descending order and negatives from a band near the bottom of
//! the ascending order. [`vectorizer`] reproduces the vectoriser and similarity
//! bit-for-bit in the usual case; [`mining`] the selection, made deterministic.

pub mod mining;
pub mod vectorizer;

pub use mining::{mine, MinedExamples, MiningConfig};
pub use vectorizer::{tokenize, TfidfMatrix};

/// The text RAG-Driver vectorises for a sample.
pub fn sample_text(action: &str, justification: &str) -> String {
    format!("{action} {justification}")
}
