//! NumPy-compatible numeric helpers used by the BDD-X signal derivation.

/// `np.gradient(values)` with unit spacing (`coords = None`) or `np.gradient(values,
/// coords)` for strictly increasing coordinates: second-order central differences inside
/// (NumPy's non-uniform formula), first-order one-sided differences at both ends.
/// Needs at least 2 values.
pub fn gradient(values: &[f64], coords: Option<&[f64]>) -> Vec<f64> {
    let n = values.len();
    assert!(n >= 2, "gradient needs at least 2 values");
    let x = |i: usize| coords.map_or(i as f64, |c| c[i]);
    let mut out = vec![0.0; n];
    out[0] = (values[1] - values[0]) / (x(1) - x(0));
    out[n - 1] = (values[n - 1] - values[n - 2]) / (x(n - 1) - x(n - 2));
    for i in 1..n - 1 {
        let (hp, hn) = (x(i) - x(i - 1), x(i + 1) - x(i));
        out[i] = (hp * hp * values[i + 1] - hn * hn * values[i - 1] + (hn * hn - hp * hp) * values[i])
            / (hp * hn * (hp + hn));
    }
    out
}

/// `np.interp(at, xs, ys)`: piecewise-linear interpolation over increasing `xs`, holding
/// the end values outside the range.
pub fn interp(at: f64, xs: &[f64], ys: &[f64]) -> f64 {
    let n = xs.len();
    if at <= xs[0] {
        return ys[0];
    }
    if at >= xs[n - 1] {
        return ys[n - 1];
    }
    // First index with xs[i] > at; 1 <= i <= n - 1 here.
    let i = xs.partition_point(|x| *x <= at);
    let (x0, x1) = (xs[i - 1], xs[i]);
    let w = (at - x0) / (x1 - x0);
    ys[i - 1] + w * (ys[i] - ys[i - 1])
}

/// `np.linspace(start, stop, count)` (count >= 2), last value exactly `stop`.
pub fn linspace(start: f64, stop: f64, count: usize) -> Vec<f64> {
    let step = (stop - start) / (count - 1) as f64;
    (0..count).map(|i| if i == count - 1 { stop } else { start + i as f64 * step }).collect()
}

/// An angle difference in degrees wrapped to `[-180, 180)`.
pub fn wrap_degrees(delta: f64) -> f64 {
    (delta + 180.0).rem_euclid(360.0) - 180.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_matches_numpy() {
        // np.gradient([1, 4, 9, 16]) = [3, 4, 6, 7]
        assert_eq!(gradient(&[1.0, 4.0, 9.0, 16.0], None), [3.0, 4.0, 6.0, 7.0]);
        // np.gradient([1, 4, 9, 16], [0, 1, 3, 4]) = [3, 2.8333.., 5.5, 7]
        let g = gradient(&[1.0, 4.0, 9.0, 16.0], Some(&[0.0, 1.0, 3.0, 4.0]));
        let expected = [3.0, 17.0 / 6.0, 5.5, 7.0];
        assert!(g.iter().zip(expected).all(|(a, b)| (a - b).abs() < 1e-12), "{g:?}");
    }

    #[test]
    fn interp_and_wrap() {
        let xs = [0.0, 1.0, 3.0];
        let ys = [0.0, 10.0, 30.0];
        assert_eq!(interp(-1.0, &xs, &ys), 0.0);
        assert_eq!(interp(2.0, &xs, &ys), 20.0);
        assert_eq!(interp(1.0, &xs, &ys), 10.0);
        assert_eq!(interp(9.0, &xs, &ys), 30.0);
        assert_eq!(linspace(0.0, 1.0, 3), [0.0, 0.5, 1.0]);
        assert_eq!(wrap_degrees(350.0), -10.0);
        assert_eq!(wrap_degrees(-190.0), 170.0);
        assert_eq!(wrap_degrees(45.0), 45.0);
    }
}
