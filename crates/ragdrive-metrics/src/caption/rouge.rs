//! ROUGE-L as pycocoevalcap's `rouge.py`: LCS-based F-measure with
//! beta = 1.2 using the best precision and best recall over the references,
//! averaged over segments. Like the toolkit, sentences are split on single
//! spaces (`str.split(" ")`), so an empty caption is one empty token.

const BETA: f64 = 1.2;

fn lcs_len(a: &[&str], b: &[&str]) -> usize {
    let mut row = vec![0usize; b.len() + 1];
    for x in a {
        let mut diagonal = 0;
        for (j, y) in b.iter().enumerate() {
            let above = row[j + 1];
            row[j + 1] = if x == y { diagonal + 1 } else { above.max(row[j]) };
            diagonal = above;
        }
    }
    row[b.len()]
}

/// ROUGE-L of one tokenized hypothesis against its tokenized references.
pub fn rouge_l(hypothesis: &str, references: &[&str]) -> f64 {
    let candidate: Vec<&str> = hypothesis.split(' ').collect();
    let (mut best_precision, mut best_recall) = (0.0f64, 0.0f64);
    for reference in references {
        let tokens: Vec<&str> = reference.split(' ').collect();
        let lcs = lcs_len(&tokens, &candidate) as f64;
        best_precision = best_precision.max(lcs / candidate.len() as f64);
        best_recall = best_recall.max(lcs / tokens.len() as f64);
    }
    if best_precision != 0.0 && best_recall != 0.0 {
        (1.0 + BETA * BETA) * best_precision * best_recall / (best_recall + BETA * BETA * best_precision)
    } else {
        0.0
    }
}

/// Mean ROUGE-L over segments (the toolkit's corpus score).
pub fn corpus_rouge_l(segments: &[(&str, Vec<&str>)]) -> f64 {
    let total: f64 = segments.iter().map(|(h, r)| rouge_l(h, r)).sum();
    total / segments.len() as f64
}
