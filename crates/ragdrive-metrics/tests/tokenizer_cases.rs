//! Token-for-token parity with the toolkit's PTBTokenizer on adversarial
//! probe lines (`tools/scoring/probe_tokenizer.py` made the fixture by
//! tokenizing all lines in one toolkit call, so cross-line context counts).

use ragdrive_metrics::tokenize::ptb_tokenize_lines;
use serde_json::Value;

#[test]
fn tokenizer_cases_match_toolkit() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/scoring/tokenizer_cases.json");
    let data: Value =
        serde_json::from_str(&std::fs::read_to_string(path).expect("tokenizer_cases.json")).expect("JSON");
    let lines: Vec<&str> =
        data["lines"].as_array().expect("lines").iter().map(|v| v.as_str().expect("string")).collect();
    let expected: Vec<&str> =
        data["tokens"].as_array().expect("tokens").iter().map(|v| v.as_str().expect("string")).collect();
    assert!(lines.len() >= 1000 && lines.len() == expected.len());
    let ours = ptb_tokenize_lines(&lines);
    let bad: Vec<String> = ours
        .iter()
        .map(|t| t.join(" "))
        .zip(&expected)
        .zip(&lines)
        .filter(|((o, e), _)| o != *e)
        .map(|((o, e), l)| format!("{l:?}: ours {o:?} toolkit {e:?}"))
        .collect();
    assert!(bad.is_empty(), "{} of {} lines differ:\n{}", bad.len(), lines.len(), bad.join("\n"));
}
