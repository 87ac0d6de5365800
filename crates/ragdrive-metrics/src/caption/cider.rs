//! CIDEr-D exactly as pycocoevalcap's `cider_scorer.py` (class `Cider`):
//!
//! * document frequency of every 1..4-gram over the *references* of the
//!   scored set (an n-gram counts once per segment), `idf = ln(N) - ln(max(1, df))`;
//! * tf-idf vectors per n, similarity = sum over hypothesis n-grams of
//!   `min(h, r) * r` divided by the product of the (unclipped) norms when
//!   both are non-zero;
//! * Gaussian length penalty `e^(-(delta^2) / (2 * 6^2))` where, a quirk of
//!   the toolkit kept here, `delta` is the difference in the number of
//!   *bigrams* (the code's `if n == 1` counts index 1, i.e. 2-grams);
//! * mean over n, averaged over references, times 10; corpus score = mean
//!   of the segment scores.

use std::collections::{HashMap, HashSet};

use super::ngrams::{count_ngrams, python_split, MAX_N};

const SIGMA: f64 = 6.0;

type Counts<'a> = HashMap<Vec<&'a str>, usize>;

struct TfIdf<'a> {
    vec: [HashMap<Vec<&'a str>, f64>; MAX_N],
    norm: [f64; MAX_N],
    /// The toolkit's "length": the number of bigrams.
    length: usize,
}

fn tf_idf<'a>(counts: &Counts<'a>, df: &HashMap<Vec<&'a str>, f64>, log_n: f64) -> TfIdf<'a> {
    let mut vec: [HashMap<Vec<&'a str>, f64>; MAX_N] = Default::default();
    let mut norm = [0.0; MAX_N];
    let mut length = 0;
    for (gram, &tf) in counts {
        let n = gram.len() - 1;
        let weight = tf as f64 * (log_n - df.get(gram).copied().unwrap_or(0.0).max(1.0).ln());
        vec[n].insert(gram.clone(), weight);
        norm[n] += weight * weight;
        if n == 1 {
            length += tf;
        }
    }
    TfIdf { vec, norm: norm.map(f64::sqrt), length }
}

fn similarity(hyp: &TfIdf, reference: &TfIdf) -> [f64; MAX_N] {
    let delta = hyp.length as f64 - reference.length as f64;
    let penalty = std::f64::consts::E.powf(-(delta * delta) / (2.0 * SIGMA * SIGMA));
    std::array::from_fn(|n| {
        let mut val: f64 = 0.0;
        for (gram, &h) in &hyp.vec[n] {
            let r = reference.vec[n].get(gram).copied().unwrap_or(0.0);
            val += h.min(r) * r;
        }
        if hyp.norm[n] != 0.0 && reference.norm[n] != 0.0 {
            val /= hyp.norm[n] * reference.norm[n];
        }
        val * penalty
    })
}

/// Per-segment CIDEr-D scores; the corpus score is their mean.
pub fn cider_d(segments: &[(&str, Vec<&str>)]) -> Vec<f64> {
    let split_refs: Vec<Vec<Vec<&str>>> =
        segments.iter().map(|(_, refs)| refs.iter().map(|r| python_split(r)).collect()).collect();
    let ref_counts: Vec<Vec<Counts>> =
        split_refs.iter().map(|refs| refs.iter().map(|w| count_ngrams(w)).collect()).collect();
    let mut df: HashMap<Vec<&str>, f64> = HashMap::new();
    for refs in &ref_counts {
        let grams: HashSet<&Vec<&str>> = refs.iter().flat_map(|c| c.keys()).collect();
        for gram in grams {
            *df.entry(gram.clone()).or_insert(0.0) += 1.0;
        }
    }
    let log_n = (segments.len() as f64).ln();
    segments
        .iter()
        .zip(&ref_counts)
        .map(|((hypothesis, _), refs)| {
            let hyp_words = python_split(hypothesis);
            let hyp = tf_idf(&count_ngrams(&hyp_words), &df, log_n);
            let mut score = [0.0; MAX_N];
            for reference in refs {
                let sim = similarity(&hyp, &tf_idf(reference, &df, log_n));
                for n in 0..MAX_N {
                    score[n] += sim[n];
                }
            }
            let mean = score.iter().sum::<f64>() / MAX_N as f64;
            mean / refs.len() as f64 * 10.0
        })
        .collect()
}

/// The toolkit's corpus CIDEr: the mean of the segment scores.
pub fn corpus_cider_d(segments: &[(&str, Vec<&str>)]) -> f64 {
    let scores = cider_d(segments);
    scores.iter().sum::<f64>() / scores.len() as f64
}
