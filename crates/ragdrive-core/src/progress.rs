//! Progress of long jobs (loading weights, encoding clips, mining and training), reported
//! by the library to whoever shows it: the command line draws bars on stderr, tests and
//! other callers pass [`Silent`]. A job may be reported from several threads at once.

/// Receives the progress of one job at a time.
pub trait Progress: Sync {
    /// A job of `total` steps begins; `what` names it (`"loading"`, `"encoding clips"`).
    fn start(&self, what: &str, total: u64);
    /// `steps` more steps are done; `detail` names the latest one (may be empty).
    fn advance(&self, steps: u64, detail: &str);
    /// The job has ended (done or failed).
    fn finish(&self);
    /// A line for whoever watches the job (e.g. an epoch's losses), shown where its
    /// progress is shown.
    fn note(&self, _line: &str) {}
}

/// Reports nothing.
pub struct Silent;

impl Progress for Silent {
    fn start(&self, _what: &str, _total: u64) {}
    fn advance(&self, _steps: u64, _detail: &str) {}
    fn finish(&self) {}
}
