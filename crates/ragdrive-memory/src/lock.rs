//! The writer lock of a memory directory: an advisory `flock` on `MEM/LOCK`, held for
//! the whole of an append or re-embedding. The kernel drops it when the holder dies, so a
//! killed writer never leaves a stale lock.

use std::fs::{File, OpenOptions, TryLockError};
use std::path::Path;

use crate::error::{MemoryError, Result};

pub(crate) const LOCK_NAME: &str = "LOCK";

pub(crate) struct WriteLock {
    _file: File,
}

impl WriteLock {
    /// Takes the lock or fails at once with [`MemoryError::Locked`].
    pub(crate) fn acquire(dir: &Path) -> Result<WriteLock> {
        let path = dir.join(LOCK_NAME);
        let file = OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(|e| MemoryError::io(&path, e))?;
        match file.try_lock() {
            Ok(()) => Ok(WriteLock { _file: file }),
            Err(TryLockError::WouldBlock) => Err(MemoryError::Locked { path }),
            Err(TryLockError::Error(e)) => Err(MemoryError::io(&path, e)),
        }
    }
}
