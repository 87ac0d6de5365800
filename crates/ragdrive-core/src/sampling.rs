//! Temporal sampling of frames.

/// Indices of `count` frames picked from `available` frames the way LanguageBind's video
/// processor does: `np.linspace(0, available - 1, count, dtype=int)`, i.e. `i * step`
/// in float64 with `step = (available - 1) / (count - 1)`, truncated, the last index
/// exactly `available - 1`. With fewer frames than `count`, indices repeat.
///
/// Panics if `available == 0` or `count == 0`; callers check both first.
pub fn linspace_indices(available: usize, count: usize) -> Vec<usize> {
    assert!(available > 0 && count > 0, "linspace over {available} frames for {count} picks");
    if count == 1 {
        return vec![0];
    }
    let last = available - 1;
    let step = last as f64 / (count - 1) as f64;
    (0..count).map(|i| if i == count - 1 { last } else { (i as f64 * step) as usize }).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_numpy_linspace_cast_to_int() {
        // np.linspace(0, n-1, 8, dtype=int) for n = 10, 8, 3, 100, 1
        assert_eq!(linspace_indices(10, 8), [0, 1, 2, 3, 5, 6, 7, 9]);
        assert_eq!(linspace_indices(8, 8), [0, 1, 2, 3, 4, 5, 6, 7]);
        assert_eq!(linspace_indices(3, 8), [0, 0, 0, 0, 1, 1, 1, 2]);
        assert_eq!(linspace_indices(100, 8), [0, 14, 28, 42, 56, 70, 84, 99]);
        assert_eq!(linspace_indices(1, 8), [0; 8]);
        assert_eq!(linspace_indices(5, 1), [0]);
    }
}
