//! Printing for the command line that never panics. `println!` and `eprintln!` panic when
//! a write fails, as it does on a closed pipe (`ragdrive ... | head -1`); the macros here
//! ([`outln!`](macro@crate::outln), [`out!`](macro@crate::out), [`errln!`](macro@crate::errln)) write to the
//! locked stream instead, and the first failed write closes that stream for the rest of
//! the process: later output to it is dropped, as Unix tools stop printing once their
//! reader is gone, while the command's work and its exit status go on unaffected.

use std::fmt;
use std::io::{self, Write};
use std::sync::atomic::{AtomicBool, Ordering};

/// Set by the first failed write to stdout / stderr.
static STDOUT_FAILED: AtomicBool = AtomicBool::new(false);
static STDERR_FAILED: AtomicBool = AtomicBool::new(false);

/// Writes to stdout, unless a write to it has failed before.
pub fn stdout(args: fmt::Arguments) {
    write(&mut io::stdout().lock(), &STDOUT_FAILED, |w| w.write_fmt(args));
}

/// Writes to stderr, unless a write to it has failed before.
pub fn stderr(args: fmt::Arguments) {
    write(&mut io::stderr().lock(), &STDERR_FAILED, |w| w.write_fmt(args));
}

/// Shows what stdout holds of an unfinished line now (e.g. text streamed as it is made).
pub fn flush_stdout() {
    write(&mut io::stdout().lock(), &STDOUT_FAILED, |w| w.flush());
}

fn write<W: Write>(w: &mut W, failed: &AtomicBool, op: impl FnOnce(&mut W) -> io::Result<()>) {
    if !failed.load(Ordering::Relaxed) && op(w).is_err() {
        failed.store(true, Ordering::Relaxed);
    }
}

/// `println!` that never panics (see [`ragdrive_core::out`](mod@crate::out)).
#[macro_export]
macro_rules! outln {
    () => {
        $crate::out::stdout(format_args!("\n"))
    };
    ($($arg:tt)*) => {
        $crate::out::stdout(format_args!("{}\n", format_args!($($arg)*)))
    };
}

/// `print!` that never panics (see [`ragdrive_core::out`](mod@crate::out)).
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::out::stdout(format_args!($($arg)*))
    };
}

/// `eprintln!` that never panics (see [`ragdrive_core::out`](mod@crate::out)).
#[macro_export]
macro_rules! errln {
    ($($arg:tt)*) => {
        $crate::out::stderr(format_args!("{}\n", format_args!($($arg)*)))
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stream whose reader is gone, counting the writes tried on it.
    struct Closed(usize);

    impl Write for Closed {
        fn write(&mut self, _: &[u8]) -> io::Result<usize> {
            self.0 += 1;
            Err(io::ErrorKind::BrokenPipe.into())
        }

        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn the_first_failed_write_closes_the_stream() {
        let (mut stream, failed) = (Closed(0), AtomicBool::new(false));
        for line in ["first", "second"] {
            write(&mut stream, &failed, |w| w.write_fmt(format_args!("{line}\n")));
        }
        assert!(failed.load(Ordering::Relaxed));
        assert_eq!(stream.0, 1, "nothing is tried after the failure");
    }
}
