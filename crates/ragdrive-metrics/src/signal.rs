//! Control-signal metrics: RMSE and tolerant accuracy `A_sigma`
//! (`|gt - pred| < sigma`, strict) for speed (m/s) and course (degrees).
//!
//! Answers are parsed like RAG-Driver's `Speed: {speed} Course: {course}`:
//! the first `speed` (any case) followed by optional spaces, `:` and a
//! number, then the first `course` after it likewise; any other text around
//! them is ignored. A prediction that does not parse is counted in
//! `unparsed`, is left out of the RMSE, and counts as a miss for every
//! `A_sigma` (whose denominator is all `n` clips). References must parse.

use anyhow::{bail, Result};
use serde::Serialize;

/// The tolerances of the paper's Table 3.
pub const SIGMAS: [f64; 5] = [0.1, 0.5, 1.0, 5.0, 10.0];

/// One parsed control answer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Signal {
    pub speed: f64,
    pub course: f64,
}

/// RMSE and accuracies of one quantity.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ErrorStats {
    /// `None` when no prediction parsed.
    pub rmse: Option<f64>,
    /// Fractions (0..1) for each of [`SIGMAS`].
    pub accuracy: [f64; 5],
}

/// Speed and course statistics over `n` clips.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SignalScores {
    pub speed: ErrorStats,
    pub course: ErrorStats,
    pub n: usize,
    pub unparsed: usize,
}

/// A decimal number at the start of `s` (after spaces): `[+-]digits[.digits]`
/// or `[+-].digits`, with an optional exponent. Returns it and the rest.
fn leading_number(s: &str) -> Option<(f64, &str)> {
    let s = s.trim_start();
    let bytes = s.as_bytes();
    let mut end = 0;
    if matches!(bytes.first(), Some(b'+' | b'-')) {
        end += 1;
    }
    let digits = |from: usize| bytes[from..].iter().take_while(|b| b.is_ascii_digit()).count();
    let int = digits(end);
    end += int;
    let mut frac = 0;
    if bytes.get(end) == Some(&b'.') {
        frac = digits(end + 1);
        if frac > 0 {
            end += 1 + frac;
        }
    }
    if int + frac == 0 {
        return None;
    }
    if matches!(bytes.get(end), Some(b'e' | b'E')) {
        let sign = usize::from(matches!(bytes.get(end + 1), Some(b'+' | b'-')));
        let exp = digits(end + 1 + sign);
        if exp > 0 {
            end += 1 + sign + exp;
        }
    }
    let value: f64 = s[..end].parse().ok()?;
    value.is_finite().then_some((value, &s[end..]))
}

/// The value after the first `label` (case-insensitive) followed by `:`.
fn labelled<'a>(text: &'a str, label: &str) -> Option<(f64, &'a str)> {
    let lower = text.to_ascii_lowercase();
    let mut from = 0;
    while let Some(pos) = lower[from..].find(label) {
        let after = &text[from + pos + label.len()..];
        if let Some(rest) = after.trim_start().strip_prefix(':') {
            if let Some(found) = leading_number(rest) {
                return Some(found);
            }
        }
        from += pos + label.len();
    }
    None
}

/// Parses `Speed: x Course: y` anywhere in `text`.
pub fn parse_signal(text: &str) -> Option<Signal> {
    let (speed, rest) = labelled(text, "speed")?;
    let (course, _) = labelled(rest, "course")?;
    Some(Signal { speed, course })
}

fn stats(errors: &[Option<f64>]) -> ErrorStats {
    let parsed: Vec<f64> = errors.iter().flatten().copied().collect();
    let rmse = (!parsed.is_empty()).then(|| (parsed.iter().map(|e| e * e).sum::<f64>() / parsed.len() as f64).sqrt());
    let accuracy = SIGMAS.map(|sigma| parsed.iter().filter(|e| e.abs() < sigma).count() as f64 / errors.len() as f64);
    ErrorStats { rmse, accuracy }
}

/// Scores `(id, prediction, reference)` triples.
pub fn score_signals(pairs: &[(String, String, String)]) -> Result<SignalScores> {
    let mut speed = Vec::with_capacity(pairs.len());
    let mut course = Vec::with_capacity(pairs.len());
    let mut unparsed = 0;
    for (id, prediction, reference) in pairs {
        let Some(truth) = parse_signal(reference) else {
            bail!("reference for id {id} is not `Speed: x Course: y`: {reference:?}");
        };
        match parse_signal(prediction) {
            Some(p) => {
                speed.push(Some(truth.speed - p.speed));
                course.push(Some(truth.course - p.course));
            }
            None => {
                unparsed += 1;
                speed.push(None);
                course.push(None);
            }
        }
    }
    if pairs.is_empty() {
        bail!("no clips to score");
    }
    Ok(SignalScores { speed: stats(&speed), course: stats(&course), n: pairs.len(), unparsed })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_with_extra_text() {
        assert_eq!(parse_signal("Speed: 3.21 Course: -0.5"), Some(Signal { speed: 3.21, course: -0.5 }));
        assert_eq!(parse_signal("The next signal is speed:4 course : .5."), Some(Signal { speed: 4.0, course: 0.5 }));
        assert_eq!(parse_signal("Course: 1 Speed: 2"), None);
        assert_eq!(parse_signal("Speed: fast Course: 2"), None);
        assert_eq!(parse_signal(""), None);
    }

    #[test]
    fn unparsed_count_as_misses_not_in_rmse() {
        let pairs = vec![
            ("a".into(), "Speed: 1 Course: 0".into(), "Speed: 1.05 Course: 3".into()),
            ("b".into(), "no idea".into(), "Speed: 2 Course: 0".into()),
        ];
        let s = score_signals(&pairs).unwrap();
        assert_eq!((s.n, s.unparsed), (2, 1));
        assert!((s.speed.rmse.unwrap() - 0.05).abs() < 1e-12);
        assert_eq!(s.speed.accuracy, [0.5, 0.5, 0.5, 0.5, 0.5]);
        assert_eq!(s.course.accuracy, [0.0, 0.0, 0.0, 0.5, 0.5]);
    }

    #[test]
    fn bad_reference_is_an_error() {
        let pairs = vec![("x".into(), "Speed: 1 Course: 0".into(), "fast".into())];
        assert!(score_signals(&pairs).unwrap_err().to_string().contains("id x"));
    }
}
