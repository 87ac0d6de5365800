//! ragdrive-data (wip)
pub mod atomic;
pub mod manifest;
pub mod paths;
pub mod prompt;
pub mod pyfmt;
pub mod signals;
