//! Repeated timings, as llama-bench reports them: one warm-up run, then `reps` timed runs,
//! summarised as the median rate and its standard deviation.

use std::time::Instant;

use anyhow::Result;
use serde::Serialize;

/// A rate (work per second) over several runs.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Rate {
    /// Median over the runs.
    pub median: f64,
    /// Sample standard deviation over the runs (0 for one run).
    pub stddev: f64,
    pub runs: usize,
}

impl Rate {
    /// The rates `work / seconds` of the given run times.
    pub fn of(work: f64, seconds: &[f64]) -> Self {
        let rates: Vec<f64> = seconds.iter().map(|s| work / s).collect();
        let n = rates.len();
        let median = median(&rates);
        let mean = rates.iter().sum::<f64>() / n as f64;
        let var = if n > 1 { rates.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (n - 1) as f64 } else { 0.0 };
        Self { median, stddev: var.sqrt(), runs: n }
    }
}

/// The median of non-empty `values`.
pub fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// Seconds of each of `reps` timed runs of `run`, after one untimed warm-up (which also
/// compiles the pipelines). `run` must wait for the GPU before it returns.
pub fn time_runs(reps: usize, mut run: impl FnMut() -> Result<()>) -> Result<Vec<f64>> {
    run()?;
    (0..reps)
        .map(|_| {
            let start = Instant::now();
            run()?;
            Ok(start.elapsed().as_secs_f64())
        })
        .collect()
}

/// The process's peak resident set (`VmHWM` of /proc/self/status), in bytes; None where
/// the system does not say (off Linux).
pub fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.trim_start_matches("VmHWM:").trim().trim_end_matches("kB").trim().parse().ok()?;
    Some(kib * 1024)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_median_and_spread() {
        let r = Rate::of(10.0, &[1.0, 2.0, 0.5]);
        assert_eq!((r.median, r.runs), (10.0, 3));
        // rates 10, 5, 20: mean 35 / 3, sample variance ((5/3)^2 + (20/3)^2 + (25/3)^2) / 2
        let want = ((25.0 + 400.0 + 625.0) / 9.0 / 2.0f64).sqrt();
        assert!((r.stddev - want).abs() < 1e-12, "{} vs {want}", r.stddev);
        assert_eq!(Rate::of(4.0, &[2.0]).stddev, 0.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
    }

    #[test]
    fn warm_up_is_not_timed() {
        let mut calls = 0;
        let times = time_runs(2, || {
            calls += 1;
            Ok(())
        })
        .unwrap();
        assert_eq!((calls, times.len()), (3, 2));
    }
}
