//! Errors of the memory database. Every variant names the file (or entry) and what is
//! wrong with it, so a damaged or foreign memory is diagnosed from the message alone.

use std::path::PathBuf;

/// Result alias used throughout the crate.
pub type Result<T> = std::result::Result<T, MemoryError>;

#[derive(Debug, thiserror::Error)]
pub enum MemoryError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// The path is not a memory directory at all (missing, a plain file, no MANIFEST).
    #[error("{path} is not a ragdrive memory: {reason}")]
    NotAMemory { path: PathBuf, reason: String },

    /// `create` was asked to write over an existing memory.
    #[error("{path} already holds a ragdrive memory; refusing to overwrite it")]
    AlreadyExists { path: PathBuf },

    /// The file does not start with the magic bytes of the expected kind of file.
    #[error("{path} is not a ragdrive memory {kind} file (expected magic {expected:?}, found bytes {found})")]
    Foreign { path: PathBuf, kind: &'static str, expected: String, found: String },

    #[error("{path} uses {kind} format version {found}; this build reads version {supported}")]
    UnsupportedVersion { path: PathBuf, kind: &'static str, found: u32, supported: u32 },

    /// The file is shorter than its own structure (or the manifest) says it must be.
    #[error("{path} is truncated: {detail}")]
    Truncated { path: PathBuf, detail: String },

    /// A checksum or an internal consistency check failed.
    #[error("{path} is corrupt: {detail}")]
    Corrupt { path: PathBuf, detail: String },

    #[error("id {id:?} is already in the memory (entry {existing}); pass the replace option to overwrite it")]
    DuplicateId { id: String, existing: usize },

    #[error("id {id:?} appears more than once in the entries being added (positions {first} and {second})")]
    DuplicateInBatch { id: String, first: usize, second: usize },

    /// An entry handed to `append` does not fit the memory's header or is malformed.
    #[error("entry {id:?}: field `{field}`: {detail}")]
    InvalidEntry { id: String, field: &'static str, detail: String },

    /// Bad arguments to an API call (not tied to one entry).
    #[error("{0}")]
    InvalidArgument(String),

    #[error("{path} is locked by another process that is modifying this memory")]
    Locked { path: PathBuf },

    /// A waiting writer gave up: another writer held the lock all along.
    #[error("{path} stayed locked by another writer for {:.1} s; try again later or wait longer", waited.as_secs_f64())]
    LockWaitTimedOut { path: PathBuf, waited: std::time::Duration },

    /// Another writer committed since this handle was opened; writing now would lose
    /// that commit.
    #[error("{path} changed on disk since it was opened (generation {opened}, now {current}); reopen it")]
    Stale { path: PathBuf, opened: u64, current: u64 },
}

impl MemoryError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        MemoryError::Io { path: path.into(), source }
    }

    pub(crate) fn corrupt(path: impl Into<PathBuf>, detail: impl Into<String>) -> Self {
        MemoryError::Corrupt { path: path.into(), detail: detail.into() }
    }

    pub(crate) fn truncated(path: impl Into<PathBuf>, detail: impl Into<String>) -> Self {
        MemoryError::Truncated { path: path.into(), detail: detail.into() }
    }
}

impl From<ragdrive_core::atomic::WriteError> for MemoryError {
    fn from(e: ragdrive_core::atomic::WriteError) -> Self {
        MemoryError::Io { path: e.path, source: e.source }
    }
}
