//! Caption metrics on the COCO caption toolkit's scale (0..1, CIDEr 0..10).

mod bleu;
mod cider;
pub mod meteor;
mod ngrams;
mod rouge;

pub use bleu::corpus_bleu;
pub use cider::{cider_d, corpus_cider_d};
pub use ngrams::python_split;
pub use rouge::{corpus_rouge_l, rouge_l};

use anyhow::Result;
use serde::Serialize;

use crate::tokenize::ptb_tokenize_lines;

/// METEOR's value, or why it is missing.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum Meteor {
    /// Corpus METEOR 1.5 from the official jar.
    Score(f64),
    /// Not computed; the reason is shown to the user.
    Unavailable(String),
}

/// Corpus caption scores, toolkit scale.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaptionScores {
    pub bleu: [f64; 4],
    pub meteor: Meteor,
    pub rouge_l: f64,
    pub cider: f64,
}

/// One segment: a prediction and its reference captions (raw text).
#[derive(Debug, Clone)]
pub struct CaptionSegment {
    pub hypothesis: String,
    pub references: Vec<String>,
}

/// Tokenized segments as the toolkit builds them: all references in one
/// PTB call, all hypotheses in another, in segment order.
pub fn tokenize_segments(segments: &[CaptionSegment]) -> Vec<(String, Vec<String>)> {
    let refs: Vec<&str> = segments.iter().flat_map(|s| s.references.iter().map(String::as_str)).collect();
    let hyps: Vec<&str> = segments.iter().map(|s| s.hypothesis.as_str()).collect();
    let mut ref_lines = ptb_tokenize_lines(&refs).into_iter().map(|t| t.join(" "));
    let hyp_lines = ptb_tokenize_lines(&hyps).into_iter().map(|t| t.join(" "));
    segments
        .iter()
        .zip(hyp_lines)
        .map(|(segment, hyp)| (hyp, ref_lines.by_ref().take(segment.references.len()).collect()))
        .collect()
}

/// BLEU-1..4, ROUGE_L and CIDEr-D (and METEOR when `meteor_jar` is given)
/// of already tokenized segments.
pub fn score_tokenized(
    tokenized: &[(String, Vec<String>)],
    meteor_jar: Option<&meteor::JarLocation>,
) -> Result<CaptionScores> {
    let segments: Vec<(&str, Vec<&str>)> =
        tokenized.iter().map(|(h, r)| (h.as_str(), r.iter().map(String::as_str).collect())).collect();
    let meteor = match meteor_jar {
        None => Meteor::Unavailable(format!(
            "no METEOR jar found (give --meteor-jar, set {}, or install pycocoevalcap)",
            meteor::JAR_ENV
        )),
        Some(jar) => match meteor::corpus_meteor(&jar.path, &segments) {
            Ok(score) => Meteor::Score(score),
            Err(e) if !jar.explicit => Meteor::Unavailable(format!("METEOR jar {} failed: {e:#}", jar.path.display())),
            Err(e) => return Err(e.context(format!("METEOR with {}", jar.path.display()))),
        },
    };
    Ok(CaptionScores {
        bleu: corpus_bleu(&segments),
        meteor,
        rouge_l: corpus_rouge_l(&segments),
        cider: corpus_cider_d(&segments),
    })
}

/// Tokenizes and scores raw segments.
pub fn score_captions(segments: &[CaptionSegment], meteor_jar: Option<&meteor::JarLocation>) -> Result<CaptionScores> {
    score_tokenized(&tokenize_segments(segments), meteor_jar)
}
