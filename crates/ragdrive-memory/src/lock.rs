//! The writer lock of a memory directory: an advisory `flock` on `MEM/LOCK`, held for
//! the whole of an append or re-embedding. The kernel drops it when the holder dies, so a
//! killed writer never leaves a stale lock.

use std::fs::{File, OpenOptions, TryLockError};
use std::path::Path;
use std::time::{Duration, Instant};

use crate::error::{MemoryError, Result};

pub(crate) const LOCK_NAME: &str = "LOCK";
/// How often a waiting writer tries the lock again.
const POLL_INTERVAL: Duration = Duration::from_millis(25);

pub(crate) struct WriteLock {
    _file: File,
}

impl WriteLock {
    /// Takes the lock or fails at once with [`MemoryError::Locked`].
    pub(crate) fn acquire(dir: &Path) -> Result<WriteLock> {
        let path = dir.join(LOCK_NAME);
        let file = open(&path)?;
        match file.try_lock() {
            Ok(()) => Ok(WriteLock { _file: file }),
            Err(TryLockError::WouldBlock) => Err(MemoryError::Locked { path }),
            Err(TryLockError::Error(e)) => Err(MemoryError::io(&path, e)),
        }
    }

    /// Takes the lock, trying again every [`POLL_INTERVAL`] while another writer holds
    /// it, for at most `timeout`; then fails with [`MemoryError::LockWaitTimedOut`].
    pub(crate) fn acquire_waiting(dir: &Path, timeout: Duration) -> Result<WriteLock> {
        let path = dir.join(LOCK_NAME);
        let file = open(&path)?;
        let start = Instant::now();
        loop {
            match file.try_lock() {
                Ok(()) => return Ok(WriteLock { _file: file }),
                Err(TryLockError::WouldBlock) => {}
                Err(TryLockError::Error(e)) => return Err(MemoryError::io(&path, e)),
            }
            let waited = start.elapsed();
            if waited >= timeout {
                return Err(MemoryError::LockWaitTimedOut { path, waited });
            }
            std::thread::sleep(POLL_INTERVAL.min(timeout - waited));
        }
    }
}

fn open(path: &Path) -> Result<File> {
    OpenOptions::new().create(true).truncate(false).write(true).open(path).map_err(|e| MemoryError::io(path, e))
}
