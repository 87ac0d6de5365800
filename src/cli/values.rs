//! Value parsers for flags whose nonsense values clap's types let through (a count of 0,
//! a NaN or negative temperature): refused while parsing, so that the error names the flag.

/// A count that must be at least 1 (`--max-new-tokens`).
pub fn at_least_one(text: &str) -> Result<usize, String> {
    match text.parse::<usize>() {
        Ok(0) => Err("must be at least 1".to_string()),
        Ok(n) => Ok(n),
        Err(e) => Err(e.to_string()),
    }
}

/// A sampling temperature: finite and >= 0 (0 is greedy).
pub fn temperature(text: &str) -> Result<f32, String> {
    let t = text.parse::<f32>().map_err(|e| e.to_string())?;
    if t.is_finite() && t >= 0.0 {
        Ok(t)
    } else {
        Err("must be a finite number >= 0 (0 is greedy)".to_string())
    }
}

/// A top-p nucleus: in (0, 1].
pub fn top_p(text: &str) -> Result<f32, String> {
    let p = text.parse::<f32>().map_err(|e| e.to_string())?;
    if p > 0.0 && p <= 1.0 {
        Ok(p)
    } else {
        Err("must be in (0, 1]".to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nonsense_values_are_refused() {
        assert_eq!(at_least_one("3"), Ok(3));
        assert!(at_least_one("0").is_err() && at_least_one("-1").is_err() && at_least_one("x").is_err());
        assert_eq!(temperature("0"), Ok(0.0));
        assert_eq!(temperature("0.7"), Ok(0.7));
        for bad in ["NaN", "inf", "-inf", "-0.5", "warm"] {
            assert!(temperature(bad).is_err(), "{bad}");
        }
        assert_eq!(top_p("1"), Ok(1.0));
        assert_eq!(top_p("0.9"), Ok(0.9));
        for bad in ["0", "-0.1", "1.5", "NaN", "inf"] {
            assert!(top_p(bad).is_err(), "{bad}");
        }
    }
}
