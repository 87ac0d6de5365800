//! The GPU context shared by the tests of one test binary (also used by kernels-tests).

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
