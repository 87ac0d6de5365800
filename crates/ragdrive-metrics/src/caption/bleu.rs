//! Corpus BLEU-1..4 exactly as pycocoevalcap's `bleu_scorer.py` computes it
//! with `option='closest'`: clipped n-gram matches and hypothesis n-gram
//! counts are summed over the corpus, the reference length of each segment
//! is the one closest to its hypothesis length (ties go to the shorter one),
//! `1e-15` is added to matches and `1e-9` to counts, and the brevity penalty
//! `exp(1 - r/c)` is applied when the corpus hypothesis length is shorter.

use std::collections::HashMap;

use super::ngrams::{count_ngrams, python_split, MAX_N};

const TINY: f64 = 1e-15;
const SMALL: f64 = 1e-9;

/// Corpus BLEU-1..4 of tokenized hypotheses against tokenized references.
pub fn corpus_bleu(segments: &[(&str, Vec<&str>)]) -> [f64; MAX_N] {
    let mut correct = [0usize; MAX_N];
    let mut guess = [0usize; MAX_N];
    let (mut test_len, mut ref_len) = (0usize, 0usize);
    for (hypothesis, references) in segments {
        let mut max_ref_counts: HashMap<Vec<&str>, usize> = HashMap::new();
        let mut ref_lens = Vec::with_capacity(references.len());
        for reference in references {
            let words = python_split(reference);
            ref_lens.push(words.len());
            for (gram, count) in count_ngrams(&words) {
                let slot = max_ref_counts.entry(gram).or_insert(0);
                *slot = (*slot).max(count);
            }
        }
        let words = python_split(hypothesis);
        let len = words.len();
        test_len += len;
        ref_len += ref_lens.iter().map(|&l| (l.abs_diff(len), l)).min().map_or(0, |(_, l)| l);
        for k in 1..=MAX_N {
            guess[k - 1] += (len + 1).saturating_sub(k);
        }
        for (gram, count) in count_ngrams(&words) {
            correct[gram.len() - 1] += count.min(max_ref_counts.get(&gram).copied().unwrap_or(0));
        }
    }
    let mut bleus = [0.0; MAX_N];
    let mut product = 1.0;
    for k in 0..MAX_N {
        product *= (correct[k] as f64 + TINY) / (guess[k] as f64 + SMALL);
        bleus[k] = product.powf(1.0 / (k as f64 + 1.0));
    }
    let ratio = (test_len as f64 + TINY) / (ref_len as f64 + SMALL);
    if ratio < 1.0 {
        for b in &mut bleus {
            *b *= (1.0 - 1.0 / ratio).exp();
        }
    }
    bleus
}
