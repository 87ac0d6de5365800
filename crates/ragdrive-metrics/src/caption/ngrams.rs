//! N-gram counting shared by BLEU and CIDEr (`precook` in both toolkit scorers).

use std::collections::HashMap;

/// The toolkit's maximum n-gram order.
pub const MAX_N: usize = 4;

/// Python `str.split()` with no argument: splits on Unicode whitespace
/// (including U+00A0, which the PTB lexer puts inside fractions and phone
/// numbers) and the ASCII separators U+001C..U+001F, dropping empty pieces.
pub fn python_split(s: &str) -> Vec<&str> {
    s.split(|c: char| c.is_whitespace() || ('\u{1c}'..='\u{1f}').contains(&c)).filter(|w| !w.is_empty()).collect()
}

/// Counts of every 1..=4-gram of a whitespace-split sentence.
pub fn count_ngrams<'a>(words: &[&'a str]) -> HashMap<Vec<&'a str>, usize> {
    let mut counts = HashMap::new();
    for k in 1..=MAX_N {
        for gram in words.windows(k) {
            *counts.entry(gram.to_vec()).or_insert(0) += 1;
        }
    }
    counts
}
