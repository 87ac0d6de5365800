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

impl Signals {
    /// The series in key order: speed, curvature, acceleration, course.
    pub fn series(&self) -> [&[f64; SERIES_LEN]; 4] {
        [&self.speed, &self.curvature, &self.acceleration, &self.course]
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
