//! Progress bars on stderr for the library's [`Progress`] reports.

use std::sync::Mutex;

use indicatif::{ProgressBar, ProgressStyle};
use ragdrive::progress::Progress;
use ragdrive_core::errln;

/// Draws one bar per job on stderr; jobs of fewer than `min_steps` steps draw nothing.
pub struct Bars {
    min_steps: u64,
    bar: Mutex<Option<ProgressBar>>,
}

impl Bars {
    pub fn new(min_steps: u64) -> Self {
        Self { min_steps, bar: Mutex::new(None) }
    }

    /// A bar only when `show` is set (e.g. not under `--json` or `--quiet`).
    pub fn shown_if(show: bool) -> Self {
        Self::new(if show { 0 } else { u64::MAX })
    }

    /// Loading bars: only for checkpoints of more than 40 tensors (smaller ones load in a
    /// blink).
    pub fn loading() -> Self {
        Self::new(41)
    }
}

impl Progress for Bars {
    fn start(&self, what: &str, total: u64) {
        let bar = if total >= self.min_steps {
            ProgressBar::new(total).with_style(
                ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg} ({elapsed}, eta {eta})")
                    .expect("static template")
                    .progress_chars("=> "),
            )
        } else {
            ProgressBar::hidden()
        };
        bar.set_prefix(what.to_string());
        *self.bar.lock().expect("progress lock") = Some(bar);
    }

    fn advance(&self, steps: u64, detail: &str) {
        if let Some(bar) = self.bar.lock().expect("progress lock").as_ref() {
            bar.inc(steps);
            if !detail.is_empty() {
                bar.set_message(detail.to_string());
            }
        }
    }

    fn finish(&self) {
        if let Some(bar) = self.bar.lock().expect("progress lock").take() {
            bar.finish_and_clear();
        }
    }

    /// Printed above the job's bar, when it is drawn.
    fn note(&self, line: &str) {
        if let Some(bar) = self.bar.lock().expect("progress lock").as_ref().filter(|b| !b.is_hidden()) {
            bar.suspend(|| errln!("{line}"));
        }
    }
}
