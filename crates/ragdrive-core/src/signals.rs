//! The four control-signal series of a clip and the 28-value retrieval key (docs/signals.md).

use serde::{Deserialize, Serialize};

/// Values per series: 7 observed values (prompt and retrieval key) and the target.
pub const SERIES_LEN: usize = 8;
/// Observed values per series that go into the prompt and the retrieval key.
pub const OBSERVED_LEN: usize = SERIES_LEN - 1;
/// Length of the retrieval key: 4 series x 7 observed values.
pub const KEY_LEN: usize = 4 * OBSERVED_LEN;

/// Control signals of one clip, each series sub-sampled to 8 values (stride 4 over the
/// raw recording in RAG-Driver's processing). Values are kept as `f64` because the prompt
/// prints them the way Python prints `round(x, 2)` of a float64.
///
/// Units: speed m/s, curvature as computed from the GPS track (1/m), acceleration m/s^2,
/// course: heading change in degrees between consecutive sampled frames (first value 0).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Signals {
    pub speed: [f64; SERIES_LEN],
    pub curvature: [f64; SERIES_LEN],
    pub acceleration: [f64; SERIES_LEN],
    pub course: [f64; SERIES_LEN],
}

/// Values of [`Signals`] flattened: four series of [`SERIES_LEN`] (the memory's on-disk order).
pub const FLAT_LEN: usize = 4 * SERIES_LEN;

/// Names of the series in key order, as spelled in manifests.
pub const SERIES_NAMES: [&str; 4] = ["speed", "curvature", "acceleration", "course"];

/// The largest magnitude a value of one series can have as a measurement of driving.
/// The bounds are far beyond real driving (100 m/s is 360 km/h, 100 m/s^2 is 10 g, a
/// curvature of 10 1/m is a circle of 10 cm radius, and a course change is a fraction of
/// a turn), so they refuse only values that cannot be measurements, such as a mistyped
/// `1e300` or a speed in the wrong unit (docs/manifest.md).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeriesBound {
    pub name: &'static str,
    /// Largest allowed `|value|`.
    pub limit: f64,
    pub unit: &'static str,
}

/// The bound of each series, in key order.
pub const SERIES_BOUNDS: [SeriesBound; 4] = [
    SeriesBound { name: "speed", limit: 100.0, unit: "m/s" },
    SeriesBound { name: "curvature", limit: 10.0, unit: "1/m" },
    SeriesBound { name: "acceleration", limit: 100.0, unit: "m/s^2" },
    SeriesBound { name: "course", limit: 360.0, unit: "deg" },
];

impl SeriesBound {
    /// Why `value` cannot be a value of this series, or `None` when it can.
    pub fn check(&self, value: f64) -> Option<String> {
        if !value.is_finite() {
            Some(format!("{value} is not a finite number"))
        } else if value.abs() > self.limit {
            Some(format!(
                "{value:?} is beyond the physical bound |{}| <= {} {}; check the units and the source data",
                self.name, self.limit, self.unit
            ))
        } else {
            None
        }
    }
}

/// A value of [`Signals`] that fails its series' [`SeriesBound`].
#[derive(Debug, Clone, PartialEq)]
pub struct BadSignal {
    /// Series name, as spelled in manifests.
    pub series: &'static str,
    /// Index within the series (0..8).
    pub index: usize,
    /// What is wrong, naming the value and the bound.
    pub detail: String,
}

impl std::fmt::Display for BadSignal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "signals.{}[{}]: {}", self.series, self.index, self.detail)
    }
}

impl Signals {
    /// The series in key order: speed, curvature, acceleration, course.
    pub fn series(&self) -> [&[f64; SERIES_LEN]; 4] {
        [&self.speed, &self.curvature, &self.acceleration, &self.course]
    }

    /// The first value, in key order, that is not finite or beyond its [`SeriesBound`].
    pub fn check_bounds(&self) -> Result<(), BadSignal> {
        for (series, bound) in self.series().iter().zip(&SERIES_BOUNDS) {
            for (index, value) in series.iter().enumerate() {
                if let Some(detail) = bound.check(*value) {
                    return Err(BadSignal { series: bound.name, index, detail });
                }
            }
        }
        Ok(())
    }

    /// The 28-value retrieval key: the first 7 values of speed, curvature, acceleration,
    /// course, in that order.
    pub fn key28(&self) -> [f32; KEY_LEN] {
        let mut key = [0f32; KEY_LEN];
        for (s, series) in self.series().iter().enumerate() {
            for (i, v) in series[..OBSERVED_LEN].iter().enumerate() {
                key[s * OBSERVED_LEN + i] = *v as f32;
            }
        }
        key
    }

    /// speed x8, curvature x8, acceleration x8, course x8.
    pub fn to_flat(&self) -> [f64; FLAT_LEN] {
        let mut out = [0.0; FLAT_LEN];
        for (k, series) in self.series().iter().enumerate() {
            out[k * SERIES_LEN..(k + 1) * SERIES_LEN].copy_from_slice(&series[..]);
        }
        out
    }

    /// Inverse of [`Signals::to_flat`].
    pub fn from_flat(flat: &[f64; FLAT_LEN]) -> Signals {
        let series = |k: usize| -> [f64; SERIES_LEN] {
            flat[k * SERIES_LEN..(k + 1) * SERIES_LEN].try_into().expect("SERIES_LEN values")
        };
        Signals { speed: series(0), curvature: series(1), acceleration: series(2), course: series(3) }
    }

    /// The 8th speed value: the control target for speed (m/s).
    pub fn target_speed(&self) -> f64 {
        self.speed[OBSERVED_LEN]
    }

    /// The 8th course value: the control target for course (degrees).
    pub fn target_course(&self) -> f64 {
        self.course[OBSERVED_LEN]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flat_round_trips() {
        let s = Signals { speed: [1.5; 8], curvature: [0.01; 8], acceleration: [-2.0; 8], course: [3.0; 8] };
        let flat = s.to_flat();
        assert_eq!(flat[8], 0.01);
        assert_eq!(Signals::from_flat(&flat), s);
    }

    #[test]
    fn bounds_refuse_non_finite_and_implausible_values_only() {
        let mut s = Signals { speed: [100.0; 8], curvature: [-10.0; 8], acceleration: [99.5; 8], course: [-360.0; 8] };
        assert_eq!(s.check_bounds(), Ok(()));
        assert_eq!(SERIES_BOUNDS.map(|b| b.name), SERIES_NAMES);
        s.acceleration[3] = -100.5;
        let bad = s.check_bounds().unwrap_err();
        assert_eq!((bad.series, bad.index), ("acceleration", 3));
        assert!(bad.to_string().contains("-100.5 is beyond the physical bound |acceleration| <= 100 m/s^2"), "{bad}");
        s.speed[7] = f64::NAN;
        assert_eq!(s.check_bounds().unwrap_err().to_string(), "signals.speed[7]: NaN is not a finite number");
        assert!(SERIES_BOUNDS[0].check(1e300).unwrap().starts_with("1e300 is beyond"));
    }

    #[test]
    fn key_order_is_speed_curvature_acceleration_course_without_targets() {
        let series = |base: f64| std::array::from_fn(|i| base + i as f64);
        let s =
            Signals { speed: series(0.0), curvature: series(10.0), acceleration: series(20.0), course: series(30.0) };
        let key = s.key28();
        assert_eq!(key[0], 0.0);
        assert_eq!(key[6], 6.0);
        assert_eq!(key[7], 10.0);
        assert_eq!(key[14], 20.0);
        assert_eq!(key[27], 36.0);
        assert_eq!(s.target_speed(), 7.0);
        assert_eq!(s.target_course(), 37.0);
    }
}
