//! Parity with pycocoevalcap on the committed fixture
//! (`tools/scoring/gen_fixture.py` made it by running the toolkit).

use std::path::{Path, PathBuf};

use ragdrive_metrics::caption::{self, meteor, CaptionSegment};
use ragdrive_metrics::{io, score_files, Kind, Scores};
use serde_json::Value;

const TOLERANCE: f64 = 1e-6;

fn fixture(name: &str) -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/scoring")).join(name)
}

fn toolkit() -> Value {
    let text = std::fs::read_to_string(fixture("toolkit.json")).expect("fixtures/scoring/toolkit.json");
    serde_json::from_str(&text).expect("toolkit.json is JSON")
}

fn segments() -> Vec<CaptionSegment> {
    let pred = io::read_caption_file(&fixture("pred.json")).expect("pred.json");
    let reference = io::read_caption_file(&fixture("ref.json")).expect("ref.json");
    io::pair_up(&pred, &reference, &fixture("pred.json"), &fixture("ref.json"))
        .expect("fixture ids pair up")
        .into_iter()
        .map(|(_, hypothesis, references)| CaptionSegment { hypothesis, references })
        .collect()
}

fn strings(v: &Value) -> Vec<String> {
    v.as_array().expect("list").iter().map(|s| s.as_str().expect("string").to_string()).collect()
}

fn close(name: &str, ours: f64, theirs: f64) {
    assert!((ours - theirs).abs() <= TOLERANCE, "{name}: ours {ours} vs toolkit {theirs}");
}

#[test]
fn fixture_is_big_enough() {
    let segs = segments();
    assert!(segs.len() >= 300, "only {} pairs", segs.len());
    assert!(segs.iter().any(|s| s.hypothesis.is_empty()), "no empty hypothesis");
    assert!(segs.iter().any(|s| s.references.len() > 1), "no multi-reference segment");
}

#[test]
fn tokenization_matches_token_for_token() {
    let expected = toolkit();
    let tokenized = caption::tokenize_segments(&segments());
    let ours_refs: Vec<String> = tokenized.iter().flat_map(|(_, r)| r.clone()).collect();
    let ours_preds: Vec<String> = tokenized.iter().map(|(h, _)| h.clone()).collect();
    for (side, ours, theirs) in [
        ("reference", ours_refs, strings(&expected["ref_tokens"])),
        ("prediction", ours_preds, strings(&expected["pred_tokens"])),
    ] {
        assert_eq!(ours.len(), theirs.len(), "{side} caption count");
        let bad: Vec<String> = ours
            .iter()
            .zip(&theirs)
            .enumerate()
            .filter(|(_, (o, t))| o != t)
            .map(|(i, (o, t))| format!("{side} {i}: ours {o:?} toolkit {t:?}"))
            .collect();
        assert!(bad.is_empty(), "{} mismatches:\n{}", bad.len(), bad.join("\n"));
    }
}

#[test]
fn bleu_rouge_cider_match_toolkit() {
    let expected = toolkit();
    let scores = &expected["scores"];
    let tokenized = caption::tokenize_segments(&segments());
    let result = caption::score_tokenized(&tokenized, None).expect("scoring");
    for (k, b) in result.bleu.iter().enumerate() {
        let key = format!("Bleu_{}", k + 1);
        close(&key, *b, scores[&key].as_f64().expect("number"));
    }
    close("ROUGE_L", result.rouge_l, scores["ROUGE_L"].as_f64().expect("number"));
    close("CIDEr", result.cider, scores["CIDEr"].as_f64().expect("number"));

    let segs: Vec<(&str, Vec<&str>)> =
        tokenized.iter().map(|(h, r)| (h.as_str(), r.iter().map(String::as_str).collect())).collect();
    let cider_each = caption::cider_d(&segs);
    for (i, ((seg, theirs_rouge), theirs_cider)) in segs
        .iter()
        .zip(expected["rouge_l_per_segment"].as_array().expect("list"))
        .zip(expected["cider_per_segment"].as_array().expect("list"))
        .enumerate()
    {
        close(&format!("ROUGE_L[{i}]"), caption::rouge_l(seg.0, &seg.1), theirs_rouge.as_f64().expect("number"));
        close(&format!("CIDEr[{i}]"), cider_each[i], theirs_cider.as_f64().expect("number"));
    }
}

#[test]
fn score_files_matches_toolkit_including_meteor_when_jar_found() {
    let scores = score_files(&fixture("pred.json"), &fixture("ref.json"), Kind::Caption, None).expect("scoring");
    let json = scores.to_json();
    for key in ["Bleu_1", "Bleu_2", "Bleu_3", "Bleu_4", "ROUGE_L", "CIDEr", "n"] {
        assert!(json.get(key).is_some(), "missing {key} in {json}");
    }
    // METEOR runs through the jar only where one is found (CI has java but
    // not pycocoevalcap); elsewhere say loudly that the check was skipped.
    match (json.get("METEOR"), json.get("METEOR_unavailable")) {
        (Some(m), _) => {
            close("METEOR", m.as_f64().expect("number"), toolkit()["scores"]["METEOR"].as_f64().expect("number"))
        }
        (None, Some(why)) => eprintln!("SKIPPED METEOR parity ({why}); set {} to run it", meteor::JAR_ENV),
        (None, None) => panic!("neither METEOR nor METEOR_unavailable in {json}"),
    }
    close("CIDEr", json["CIDEr"].as_f64().expect("number"), toolkit()["scores"]["CIDEr"].as_f64().expect("number"));
    assert!(matches!(scores, Scores::Caption { n, .. } if n == segments().len()));
    assert!(scores.render_table().contains("CIDEr"));
}
