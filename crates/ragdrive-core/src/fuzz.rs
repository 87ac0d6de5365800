//! Bounded mutation fuzzing on stable Rust, for the tests of every parser of untrusted
//! bytes in the workspace (feature `fuzz`, enabled by those crates' dev-dependencies).
//!
//! A target starts from valid inputs made by the crates' own writers, applies a few
//! random [`Mutator`] edits per case (bit flips, byte insertions and deletions,
//! truncations, integer fields set to huge values, NaN/inf written into float fields,
//! numbers in text replaced by extreme ones), and checks the property of every parser:
//! it returns an error or a valid value, never panics, and never allocates more than a
//! bound at once. Allocation is measured by [`CountingAlloc`], which a fuzz test binary
//! installs as its `#[global_allocator]`; it counts per thread, so the targets of one
//! binary may run in parallel.
//!
//! The budget is a fixed, seeded number of cases per target; `RAGDRIVE_FUZZ_ITERS` sets
//! another count for every target (a long run) and `RAGDRIVE_FUZZ_SEED` another seed.
//! A failing case is written to the temporary directory and named in the panic message,
//! with the seed and case number that reproduce it.

use crate::fnv::fnv1a64;
use crate::rng::{mix64, SplitMix64};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::fmt;
use std::fs::OpenOptions;
use std::io::Write;
use std::panic::{self, AssertUnwindSafe};
use std::path::Path;

/// Environment variable: cases per target, instead of each target's default.
pub const ITERS_ENV: &str = "RAGDRIVE_FUZZ_ITERS";
/// Environment variable: the base seed (each target mixes in its name).
pub const SEED_ENV: &str = "RAGDRIVE_FUZZ_SEED";
/// One allocation request larger than this fails at once (the process then aborts with
/// the size), so that a parser's huge allocation shows as a failure instead of swapping.
pub const REQUEST_LIMIT: usize = 2 << 30;
/// The allocation every parse may make regardless of its input.
pub const BASE_ALLOWANCE: u64 = 64 << 20;

thread_local! {
    static LIVE: Cell<i64> = const { Cell::new(0) };
    static PEAK: Cell<i64> = const { Cell::new(0) };
}

fn count(delta: i64) {
    let _ = LIVE.try_with(|live| {
        let now = live.get() + delta;
        live.set(now);
        let _ = PEAK.try_with(|peak| peak.set(peak.get().max(now)));
    });
}

/// The system allocator, counting the bytes each thread holds and its peak.
pub struct CountingAlloc;

// SAFETY: every call forwards to `System` with the caller's layout; the counters are
// thread-local cells without destructors, so updating them never allocates.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() > REQUEST_LIMIT {
            return std::ptr::null_mut();
        }
        let ptr = System.alloc(layout);
        if !ptr.is_null() {
            count(layout.size() as i64);
        }
        ptr
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if layout.size() > REQUEST_LIMIT {
            return std::ptr::null_mut();
        }
        let ptr = System.alloc_zeroed(layout);
        if !ptr.is_null() {
            count(layout.size() as i64);
        }
        ptr
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout);
        count(-(layout.size() as i64));
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > REQUEST_LIMIT {
            return std::ptr::null_mut();
        }
        let new = System.realloc(ptr, layout, new_size);
        if !new.is_null() {
            count(new_size as i64 - layout.size() as i64);
        }
        new
    }
}

/// Runs `f` and returns its result with the most bytes the current thread held at once
/// during `f` beyond what it held before (0 unless [`CountingAlloc`] is the global
/// allocator).
pub fn peak_allocation<R>(f: impl FnOnce() -> R) -> (R, u64) {
    let start = LIVE.with(Cell::get);
    PEAK.with(|peak| peak.set(start));
    let result = f();
    let peak = PEAK.with(Cell::get);
    (result, (peak - start).max(0) as u64)
}

/// Integer values a length or count field is set to by a lie.
const LIES_U32: [u32; 6] = [u32::MAX, 0x7fff_ffff, 0x8000_0000, 0x1000_0000, 0xffff, 0];
const LIES_U64: [u64; 6] = [u64::MAX, 1 << 63, 1 << 62, 1 << 40, 0xffff_ffff, 0];
/// Replacements for a number written as text (JSON, CSV).
const NUMBER_TEXTS: [&str; 12] = [
    "1e309",
    "-1e309",
    "1e300",
    "NaN",
    "-0",
    "18446744073709551616",
    "99999999999999999999999999",
    "4294967295",
    "-1",
    "0",
    "1.5",
    "1e-320",
];

/// Random edits of an input, from a seed.
pub struct Mutator {
    rng: SplitMix64,
}

impl Mutator {
    pub fn new(seed: u64) -> Self {
        Mutator { rng: SplitMix64::new(seed) }
    }

    /// The generator, for a target's own choices (which base input, whether to reseal).
    pub fn rng(&mut self) -> &mut SplitMix64 {
        &mut self.rng
    }

    /// `base` with 1 to 4 random edits. `fields` are offsets of integer and float fields
    /// of `base` (length fields, counts, values), which the lies and the non-finite
    /// floats hit half of the time; other edits go anywhere.
    pub fn mutate(&mut self, base: &[u8], fields: &[usize]) -> Vec<u8> {
        let mut bytes = base.to_vec();
        for _ in 0..1 + self.rng.below(4) {
            self.edit(&mut bytes, fields);
        }
        bytes
    }

    fn offset(&mut self, len: usize, fields: &[usize]) -> usize {
        if !fields.is_empty() && self.rng.below(2) == 0 {
            fields[self.rng.below(fields.len())]
        } else {
            self.rng.below(len.max(1))
        }
    }

    fn edit(&mut self, bytes: &mut Vec<u8>, fields: &[usize]) {
        let len = bytes.len();
        match self.rng.below(10) {
            0 if len > 0 => {
                let i = self.rng.below(len);
                bytes[i] ^= 1 << self.rng.below(8);
            }
            1 if len > 0 => {
                let i = self.rng.below(len);
                bytes[i] = [0x00, 0xff, 0x7f, 0x80, self.rng.next_u64() as u8][self.rng.below(5)];
            }
            2 => {
                let at = self.rng.below(len + 1);
                let n = 1 + self.rng.below(16);
                let fill: Vec<u8> = (0..n).map(|_| self.rng.next_u64() as u8).collect();
                bytes.splice(at..at, fill);
            }
            3 if len > 0 => {
                let at = self.rng.below(len);
                let n = (1 + self.rng.below(16)).min(len - at);
                bytes.drain(at..at + n);
            }
            4 => bytes.truncate(self.rng.below(len + 1)),
            5 if len > 0 => {
                let from = self.rng.below(len);
                let n = (1 + self.rng.below(64)).min(len - from);
                let chunk = bytes[from..from + n].to_vec();
                let at = self.rng.below(len + 1);
                bytes.splice(at..at, chunk);
            }
            6 => {
                let at = self.offset(len, fields);
                let big_endian = self.rng.below(2) == 0;
                if self.rng.below(2) == 0 {
                    let v =
                        if self.rng.below(4) == 0 { self.rng.next_u64() as u32 } else { LIES_U32[self.rng.below(6)] };
                    put(bytes, at, &if big_endian { v.to_be_bytes() } else { v.to_le_bytes() });
                } else {
                    let v = if self.rng.below(4) == 0 { self.rng.next_u64() } else { LIES_U64[self.rng.below(6)] };
                    put(bytes, at, &if big_endian { v.to_be_bytes() } else { v.to_le_bytes() });
                }
            }
            7 => {
                let at = self.offset(len, fields);
                if self.rng.below(2) == 0 {
                    let v = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, f32::MAX][self.rng.below(4)];
                    put(bytes, at, &v.to_le_bytes());
                } else {
                    let v = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, f64::MAX][self.rng.below(4)];
                    put(bytes, at, &v.to_le_bytes());
                }
            }
            8 | 9 => self.replace_number(bytes),
            _ => {}
        }
    }

    /// Replaces one number written as text (digits with sign, point and exponent, not
    /// part of a word) by an extreme one; inputs without numbers get a bit flip instead.
    fn replace_number(&mut self, bytes: &mut Vec<u8>) {
        let starts: Vec<usize> = (0..bytes.len())
            .filter(|&i| {
                let digit_follows = |j: usize| bytes.get(j).is_some_and(u8::is_ascii_digit);
                let opens = bytes[i].is_ascii_digit() || (bytes[i] == b'-' && digit_follows(i + 1));
                let free = i == 0 || !(bytes[i - 1].is_ascii_alphanumeric() || is_number_byte(bytes[i - 1]));
                opens && free
            })
            .collect();
        if starts.is_empty() {
            if !bytes.is_empty() {
                let i = self.rng.below(bytes.len());
                bytes[i] ^= 1 << self.rng.below(8);
            }
            return;
        }
        let start = starts[self.rng.below(starts.len())];
        let end = (start + 1..bytes.len()).find(|&i| !is_number_byte(bytes[i])).unwrap_or(bytes.len());
        let text = NUMBER_TEXTS[self.rng.below(NUMBER_TEXTS.len())];
        bytes.splice(start..end, text.bytes());
    }
}

fn is_number_byte(b: u8) -> bool {
    b.is_ascii_digit() || matches!(b, b'.' | b'e' | b'E' | b'+' | b'-')
}

/// Writes `value` at `at`, clipped to the input's end.
fn put(bytes: &mut [u8], at: usize, value: &[u8]) {
    for (k, v) in value.iter().enumerate() {
        if let Some(b) = bytes.get_mut(at + k) {
            *b = *v;
        }
    }
}

/// What a target's check found about one case.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Parsed into a value that passed the target's validity checks.
    Accepted,
    /// Refused with an error.
    Refused,
    /// Parsed into a value that breaks the parser's promises (the failure).
    Invalid(String),
}

/// One target's run: how many cases, from which seed, with what outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    pub target: String,
    pub iterations: u64,
    pub seed: u64,
    pub accepted: u64,
    pub refused: u64,
    /// The largest allocation peak of one case, in bytes.
    pub max_peak: u64,
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "fuzz {}: {} cases (seed {:#018x}): {} accepted, {} refused, peak allocation {:.1} KiB",
            self.target,
            self.iterations,
            self.seed,
            self.accepted,
            self.refused,
            self.max_peak as f64 / 1024.0
        )
    }
}

/// A fuzz target: a name (which also seeds it), its default number of cases and the
/// allocation bound of one parse.
pub struct Target<'a> {
    pub name: &'a str,
    pub default_iterations: u64,
    /// The most bytes the parse of `input` may hold at once.
    pub bound: &'a dyn Fn(&[u8]) -> u64,
}

/// The usual bound: [`BASE_ALLOWANCE`] plus 16 bytes per input byte.
pub fn default_bound(input: &[u8]) -> u64 {
    BASE_ALLOWANCE + 16 * input.len() as u64
}

impl Target<'_> {
    /// Runs the target: `make` builds each case's input from the mutator, `check` parses
    /// it and judges the result. Panics (after saving the input) on a parser panic, an
    /// invalid value or an allocation above the bound.
    pub fn run(
        &self,
        mut make: impl FnMut(&mut Mutator) -> Vec<u8>,
        mut check: impl FnMut(&[u8]) -> Verdict,
    ) -> Report {
        let iterations = std::env::var(ITERS_ENV).ok().and_then(|v| v.parse().ok()).unwrap_or(self.default_iterations);
        let base_seed = std::env::var(SEED_ENV).ok().and_then(|v| parse_seed(&v)).unwrap_or(0x5eed);
        // FNV-1a of the target's name: each target draws its own cases from one base seed.
        let seed = mix64(base_seed ^ fnv1a64(self.name.as_bytes()));
        let mut mutator = Mutator::new(seed);
        let mut report =
            Report { target: self.name.to_string(), iterations, seed, accepted: 0, refused: 0, max_peak: 0 };
        for case in 0..iterations {
            let input = make(&mut mutator);
            let (outcome, peak) = peak_allocation(|| panic::catch_unwind(AssertUnwindSafe(|| check(&input))));
            let failure = match outcome {
                Ok(Verdict::Accepted) => {
                    report.accepted += 1;
                    None
                }
                Ok(Verdict::Refused) => {
                    report.refused += 1;
                    None
                }
                Ok(Verdict::Invalid(why)) => Some(format!("accepted an invalid value: {why}")),
                Err(payload) => Some(format!("panicked: {}", panic_message(&payload))),
            };
            let bound = (self.bound)(&input);
            let failure = failure.or_else(|| {
                (peak > bound).then(|| format!("allocated {peak} bytes at once, more than its bound of {bound}"))
            });
            if let Some(failure) = failure {
                let saved = std::env::temp_dir().join(format!("ragdrive-fuzz-{}-{seed:016x}-{case}.bin", self.name));
                let saved = match std::fs::write(&saved, &input) {
                    Ok(()) => format!("input saved to {}", saved.display()),
                    Err(e) => format!("input not saved ({e})"),
                };
                panic!(
                    "fuzz {}: case {case} of seed {seed:#018x} ({} bytes) {failure}; {saved}",
                    self.name,
                    input.len()
                );
            }
            report.max_peak = report.max_peak.max(peak);
        }
        report
    }
}

/// Writes a case's input over `path`. Unlike `std::fs::write`, it does not first truncate
/// the file to zero length, which makes ext4 flush the file at close: thousands of cases
/// then cost seconds of waiting instead of milliseconds.
pub fn write_case(path: &Path, bytes: &[u8]) {
    let mut file = OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .unwrap_or_else(|e| panic!("cannot write fuzz case to {}: {e}", path.display()));
    file.write_all(bytes)
        .and_then(|()| file.set_len(bytes.len() as u64))
        .unwrap_or_else(|e| panic!("cannot write fuzz case to {}: {e}", path.display()));
}

fn parse_seed(text: &str) -> Option<u64> {
    match text.strip_prefix("0x") {
        Some(hex) => u64::from_str_radix(hex, 16).ok(),
        None => text.parse().ok(),
    }
}

fn panic_message(payload: &Box<dyn std::any::Any + Send>) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "(no message)".to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mutations_repeat_from_a_seed_and_change_the_input() {
        let base: Vec<u8> = (0..200u8).collect();
        let run = |seed| {
            let mut m = Mutator::new(seed);
            (0..50).map(|_| m.mutate(&base, &[4, 40])).collect::<Vec<_>>()
        };
        assert_eq!(run(1), run(1));
        assert_ne!(run(1), run(2));
        assert!(run(3).iter().filter(|case| **case != base).count() > 40);
    }

    #[test]
    fn numbers_in_text_are_replaced_whole() {
        let mut m = Mutator::new(9);
        let base = b"{\"rows\": -12.5e3}";
        let mut seen = std::collections::HashSet::new();
        for _ in 0..200 {
            let mut bytes = base.to_vec();
            m.replace_number(&mut bytes);
            let text = String::from_utf8(bytes).unwrap();
            assert!(text.starts_with("{\"rows\": ") && text.ends_with('}'), "{text}");
            seen.insert(text);
        }
        assert!(seen.contains("{\"rows\": 1e309}") && seen.contains("{\"rows\": NaN}"), "{seen:?}");
    }

    #[test]
    fn a_failing_case_names_target_seed_and_case() {
        let target = Target { name: "always-invalid", default_iterations: 3, bound: &default_bound };
        let err =
            panic::catch_unwind(AssertUnwindSafe(|| target.run(|_| vec![1, 2, 3], |_| Verdict::Invalid("bad".into()))))
                .unwrap_err();
        let message = panic_message(&err);
        assert!(message.contains("fuzz always-invalid: case 0 of seed") && message.contains("bad"), "{message}");
    }
}
