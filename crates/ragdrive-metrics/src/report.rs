//! The result of `score`: JSON with the toolkit's key names and scale, and
//! a human-readable table scaled x100 as the paper prints it.

use serde::{Serialize, Serializer};
use serde_json::{Map, Value};

use crate::caption::{CaptionScores, Meteor};
use crate::signal::{ErrorStats, SignalScores, SIGMAS};

/// Scores of one `score` run.
#[derive(Debug, Clone, PartialEq)]
pub enum Scores {
    Caption { scores: CaptionScores, n: usize },
    Signal(SignalScores),
}

fn number(x: f64) -> Value {
    serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number)
}

fn signal_keys(map: &mut Map<String, Value>, name: &str, stats: &ErrorStats) {
    map.insert(format!("{name}_RMSE"), stats.rmse.map_or(Value::Null, number));
    for (sigma, acc) in SIGMAS.iter().zip(stats.accuracy) {
        map.insert(format!("{name}_A{sigma:.1}"), number(acc));
    }
}

impl Scores {
    /// `Bleu_1`..`Bleu_4`, `METEOR` (or `METEOR_unavailable` with the
    /// reason), `ROUGE_L`, `CIDEr`, `n` for captions; `speed_RMSE`,
    /// `speed_A0.1`..`course_A10.0`, `n`, `unparsed` for signals.
    /// Values are on the toolkit's scale (fractions; CIDEr up to 10).
    pub fn to_json(&self) -> Value {
        let mut map = Map::new();
        match self {
            Scores::Caption { scores, n } => {
                for (k, b) in scores.bleu.iter().enumerate() {
                    map.insert(format!("Bleu_{}", k + 1), number(*b));
                }
                match &scores.meteor {
                    Meteor::Score(m) => map.insert("METEOR".into(), number(*m)),
                    Meteor::Unavailable(why) => map.insert("METEOR_unavailable".into(), Value::String(why.clone())),
                };
                map.insert("ROUGE_L".into(), number(scores.rouge_l));
                map.insert("CIDEr".into(), number(scores.cider));
                map.insert("n".into(), Value::from(*n));
            }
            Scores::Signal(s) => {
                signal_keys(&mut map, "speed", &s.speed);
                signal_keys(&mut map, "course", &s.course);
                map.insert("n".into(), Value::from(s.n));
                map.insert("unparsed".into(), Value::from(s.unparsed));
            }
        }
        Value::Object(map)
    }

    /// The paper's table layout: caption metrics x100 (one decimal);
    /// RMSE as is and `A_sigma` in percent (two decimals).
    pub fn render_table(&self) -> String {
        match self {
            Scores::Caption { scores, n } => {
                let meteor = match &scores.meteor {
                    Meteor::Score(m) => format!("{:>7.1}", m * 100.0),
                    Meteor::Unavailable(_) => format!("{:>7}", "n/a"),
                };
                let mut out = format!(
                    "{:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7}\n",
                    "B1", "B2", "B3", "B4", "METEOR", "ROUGE_L", "CIDEr"
                );
                for b in scores.bleu {
                    out.push_str(&format!("{:>7.1} ", b * 100.0));
                }
                out.push_str(&format!("{meteor} {:>7.1} {:>7.1}\n", scores.rouge_l * 100.0, scores.cider * 100.0));
                out.push_str(&format!("(x100, {n} clips)\n"));
                if let Meteor::Unavailable(why) = &scores.meteor {
                    out.push_str(&format!("METEOR not computed: {why}\n"));
                }
                out
            }
            Scores::Signal(s) => {
                let mut out = format!("{:<8}{:>8}", "", "RMSE");
                for sigma in SIGMAS {
                    out.push_str(&format!("{:>8}", format!("A{sigma:.1}")));
                }
                out.push('\n');
                for (name, stats) in [("Course", &s.course), ("Speed", &s.speed)] {
                    let rmse = stats.rmse.map_or("n/a".to_string(), |r| format!("{r:.2}"));
                    out.push_str(&format!("{name:<8}{rmse:>8}"));
                    for acc in stats.accuracy {
                        out.push_str(&format!("{:>8.2}", acc * 100.0));
                    }
                    out.push('\n');
                }
                out.push_str(&format!(
                    "({} clips; course in degrees, speed in m/s, A_sigma in % with |error| < sigma; \
                     {} unparsable prediction(s) count as misses in every A_sigma and are left out of RMSE)\n",
                    s.n, s.unparsed
                ));
                out
            }
        }
    }
}

impl Serialize for Scores {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        self.to_json().serialize(serializer)
    }
}
