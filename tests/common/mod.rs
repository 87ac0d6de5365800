//! What the tests of every test binary share (also included by kernels-tests): the GPU
//! context, fixture paths, scratch directories, running the `ragdrive` binary and tolerance
//! checks. Each binary uses a different part of it.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use ragdrive::gpu::GpuContext;

/// One context per test binary. Fails (never skips) when no adapter exists: CI installs
/// lavapipe, so a missing adapter is a broken environment.
pub fn ctx() -> &'static GpuContext {
    static CTX: OnceLock<GpuContext> = OnceLock::new();
    CTX.get_or_init(|| {
        let ctx = GpuContext::new(None).unwrap_or_else(|e| panic!("no GPU adapter for the tests: {e:#}"));
        eprintln!("tests on {}", ctx.describe());
        ctx
    })
}

/// A path under the repository's `fixtures/`, e.g. `fixture("llama/f16")`.
pub fn fixture(rel: &str) -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures")).join(rel)
}

/// A fresh, empty scratch directory for one test of this process.
pub fn scratch(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ragdrive-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Copies the directory tree `from` to `to`.
pub fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        if e.path().is_dir() {
            copy_dir(&e.path(), &to.join(e.file_name()));
        } else {
            std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    }
}

/// The `ragdrive` binary of this build, to be given arguments and run.
pub fn ragdrive_command() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_ragdrive"));
    // Mesa's lavapipe complains on stderr without it; harmless either way.
    c.env("XDG_RUNTIME_DIR", std::env::temp_dir());
    c
}

/// Runs the `ragdrive` binary of this build with `args`, capturing its output.
pub fn ragdrive(args: &[&str]) -> Output {
    ragdrive_command().args(args).output().expect("running ragdrive")
}

/// Runs `ragdrive` and requires success; returns stdout.
pub fn ragdrive_ok(args: &[&str]) -> String {
    let out = ragdrive(args);
    assert!(out.status.success(), "ragdrive {args:?} failed:\n{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

/// Runs `ragdrive` and requires failure; returns stderr.
pub fn ragdrive_fails(args: &[&str]) -> String {
    let out = ragdrive(args);
    assert!(!out.status.success(), "ragdrive {args:?} should have failed");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

pub fn max_abs(v: &[f32]) -> f32 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

/// Asserts max |got - want| <= rel x max |want| (a NaN anywhere fails), and prints the
/// measured ratio (shown with `--nocapture`).
pub fn assert_close(what: &str, got: &[f32], want: &[f32], rel: f32) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    let scale = max_abs(want).max(1e-30);
    let (mut worst, mut at) = (0.0f32, 0);
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        let d = (g - w).abs();
        // Greater or unordered (NaN), as `!(d <= worst)`.
        if !matches!(d.partial_cmp(&worst), Some(std::cmp::Ordering::Less | std::cmp::Ordering::Equal)) {
            worst = d;
            at = i;
        }
    }
    eprintln!("{what}: max |diff| {worst:.3e}, max |ref| {scale:.3e}, ratio {:.3e}", worst / scale);
    assert!(
        worst <= rel * scale,
        "{what}: max |diff| {worst:e} at {at} (got {}, want {}) exceeds {rel:e} x max|want| {scale:e}",
        got[at],
        want[at]
    );
}
