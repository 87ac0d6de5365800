//! Python-compatible number formatting, as RAG-Driver's prompt builder produces it with
//! `str([round(s, 2) for s in series])`.

/// Python's `round(x, 2)` for a float64: the exact binary value rounded to 2 decimals,
/// ties (only possible when the binary value is exactly halfway, e.g. 0.125) to even,
/// the sign of zero kept (`round(-0.004, 2) == -0.0`).
///
/// Rust's `{:.2}` formatting is exact and rounds ties to even, like CPython's
/// `_Py_dg_dtoa` mode 3 which `round` uses; parsing the string back is correctly
/// rounded, like CPython's `strtod`.
pub fn py_round2(x: f64) -> f64 {
    if !x.is_finite() {
        return x;
    }
    format!("{x:.2}").parse().expect("a formatted finite float always parses")
}

/// Python's `repr(x)` for a float64: the shortest digits that round-trip, in fixed
/// notation when the decimal exponent is in `-4..16` (always with a fractional part,
/// `100.0`), otherwise in scientific notation with a signed exponent of at least two
/// digits (`1e-05`, `1.5e+16`); `inf`, `-inf`, `nan`.
pub fn py_float_repr(x: f64) -> String {
    if x.is_nan() {
        return "nan".into();
    }
    if x.is_infinite() {
        return if x > 0.0 { "inf".into() } else { "-inf".into() };
    }
    let sign = if x.is_sign_negative() { "-" } else { "" };
    if x == 0.0 {
        return format!("{sign}0.0");
    }
    // `{:e}` gives the shortest round-trip digits, e.g. "1.2345e-5" or "6e0".
    let sci = format!("{:e}", x.abs());
    let (mantissa, exponent) = sci.split_once('e').expect("`{:e}` always has an exponent");
    let exponent: i32 = exponent.parse().expect("`{:e}` exponent is an integer");
    let digits: String = mantissa.chars().filter(|c| *c != '.').collect();
    let body = if (-4..16).contains(&exponent) {
        fixed_notation(&digits, exponent)
    } else {
        let (first, rest) = digits.split_at(1);
        let fraction = if rest.is_empty() { String::new() } else { format!(".{rest}") };
        let exp_sign = if exponent < 0 { '-' } else { '+' };
        format!("{first}{fraction}e{exp_sign}{:02}", exponent.abs())
    };
    format!("{sign}{body}")
}

/// `digits` (d1 d2 d3 ...) meaning d1.d2d3... x 10^exponent, written without exponent.
fn fixed_notation(digits: &str, exponent: i32) -> String {
    if exponent < 0 {
        let zeros = "0".repeat((-exponent - 1) as usize);
        return format!("0.{zeros}{digits}");
    }
    let int_len = exponent as usize + 1;
    if digits.len() <= int_len {
        format!("{digits}{}.0", "0".repeat(int_len - digits.len()))
    } else {
        format!("{}.{}", &digits[..int_len], &digits[int_len..])
    }
}

/// Python's `str(list)` of the values rounded to 2 decimals: `[6.44, 4.8, 0.0, -0.0]`.
pub fn py_rounded_list(values: &[f64]) -> String {
    let items: Vec<String> = values.iter().map(|v| py_float_repr(py_round2(*v))).collect();
    format!("[{}]", items.join(", "))
}

#[cfg(test)]
mod tests {
    use super::*;

    // Expected strings are what CPython 3 prints for `str(round(x, 2))`.
    #[test]
    fn rounding_matches_python_on_tricky_values() {
        let cases = [
            (2.675, "2.67"), // binary value is 2.67499999...
            (0.125, "0.12"), // exact tie -> even
            (0.375, "0.38"), // exact tie -> even
            (-0.125, "-0.12"),
            (1.005, "1.0"), // binary value is 1.00499999...
            (0.015, "0.01"),
            (0.025, "0.03"),
            (8.345, "8.35"),
            (-0.004, "-0.0"), // sign of zero kept
            (1e-5, "0.0"),
            (100.0, "100.0"),
            (6.4449, "6.44"),
            (4.795, "4.79"), // 4.79499999...
            (12.0, "12.0"),
            (-359.999, "-360.0"),
            (123456.789, "123456.79"),
        ];
        for (x, expected) in cases {
            assert_eq!(py_float_repr(py_round2(x)), expected, "round({x}, 2)");
        }
    }

    #[test]
    fn repr_matches_python_for_exponent_forms() {
        assert_eq!(py_float_repr(1e-5), "1e-05");
        assert_eq!(py_float_repr(1.5e-5), "1.5e-05");
        assert_eq!(py_float_repr(0.0001), "0.0001");
        assert_eq!(py_float_repr(1e16), "1e+16");
        assert_eq!(py_float_repr(1.2345e16), "1.2345e+16");
        assert_eq!(py_float_repr(9999999999999998.0), "9999999999999998.0");
        assert_eq!(py_float_repr(1e300), "1e+300");
        assert_eq!(py_float_repr(-0.0), "-0.0");
        assert_eq!(py_float_repr(0.1 + 0.2), "0.30000000000000004");
        assert_eq!(py_float_repr(f64::INFINITY), "inf");
    }

    #[test]
    fn list_matches_python_str_of_list() {
        assert_eq!(
            py_rounded_list(&[6.44, 4.8, 0.0, -0.0, 12.0, 2.675, -0.004]),
            "[6.44, 4.8, 0.0, -0.0, 12.0, 2.67, -0.0]"
        );
        assert_eq!(py_rounded_list(&[]), "[]");
    }
}
