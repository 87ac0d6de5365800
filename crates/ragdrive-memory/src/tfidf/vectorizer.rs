//! scikit-learn `TfidfVectorizer()` with its defaults, plus `cosine_similarity`.
//!
//! What is matched (scikit-learn 1.x, float64 throughout):
//! - preprocessing: `str.lower()`; tokens: `(?u)\b\w\w+\b`, i.e. maximal runs of two or
//!   more word characters (alphanumeric or `_`). ASCII text tokenises identically; for
//!   other scripts Rust's `char::is_alphanumeric` and Python's `\w` can disagree on rare
//!   characters (e.g. some combining marks).
//! - vocabulary sorted by code point (Rust `String` order is the same);
//! - tf = raw counts; idf = ln((n + 1) / (df + 1)) + 1 (`smooth_idf=True`);
//! - rows L2-normalised (sum of squares in ascending term order, rows of norm 0 left
//!   as zeros), as `TfidfVectorizer.transform` does;
//! - `cosine_similarity(X)` normalises the rows once more and takes `X @ X.T`, with each
//!   dot product accumulated in ascending term order, as scipy's sparse product does.
//!   Both steps are reproduced in the same order; measured against scikit-learn 1.9
//!   the similarities differ by at most 4.4e-16 (numpy's SIMD `log` and Rust's `ln`
//!   may round an idf differently). Exact ties (e.g. duplicate texts) are exact in both,
//!   so the mined lists agree (tests/tfidf_sklearn.rs).

use std::collections::{BTreeMap, HashMap};

/// Lower-cases `text` and returns its tokens in order.
pub fn tokenize(text: &str) -> Vec<String> {
    let lower = text.to_lowercase();
    let mut tokens = Vec::new();
    let mut current = String::new();
    let mut run_chars = 0usize;
    for c in lower.chars().chain(std::iter::once(' ')) {
        if c.is_alphanumeric() || c == '_' {
            current.push(c);
            run_chars += 1;
        } else {
            if run_chars >= 2 {
                tokens.push(std::mem::take(&mut current));
            } else {
                current.clear();
            }
            run_chars = 0;
        }
    }
    tokens
}

/// A sparse row: ascending term indices and their values.
#[derive(Debug, Clone, Default, PartialEq)]
struct SparseRow {
    terms: Vec<u32>,
    values: Vec<f64>,
}

impl SparseRow {
    /// In-place L2 normalisation as scikit-learn's `inplace_csr_row_normalize_l2`.
    fn normalize_l2(&mut self) {
        let sum: f64 = self.values.iter().fold(0.0, |acc, v| acc + v * v);
        if sum == 0.0 {
            return;
        }
        let norm = sum.sqrt();
        for v in &mut self.values {
            *v /= norm;
        }
    }
}

/// TF-IDF vectors of a document collection, fitted on that collection.
pub struct TfidfMatrix {
    vocabulary: Vec<String>,
    idf: Vec<f64>,
    /// `TfidfVectorizer.fit_transform` output.
    rows: Vec<SparseRow>,
    /// The rows as `cosine_similarity` uses them (normalised once more), transposed:
    /// for each term, (document, value) in ascending document order.
    postings: Vec<Vec<(u32, f64)>>,
    /// The same normalised rows, by document.
    unit_rows: Vec<SparseRow>,
}

impl TfidfMatrix {
    /// `TfidfVectorizer().fit_transform(docs)`.
    pub fn fit_transform<S: AsRef<str>>(docs: &[S]) -> TfidfMatrix {
        let counts: Vec<BTreeMap<String, u32>> = docs
            .iter()
            .map(|d| {
                let mut m = BTreeMap::new();
                for t in tokenize(d.as_ref()) {
                    *m.entry(t).or_insert(0) += 1;
                }
                m
            })
            .collect();
        let mut df: BTreeMap<&str, u32> = BTreeMap::new();
        for doc in &counts {
            for term in doc.keys() {
                *df.entry(term.as_str()).or_insert(0) += 1;
            }
        }
        let vocabulary: Vec<String> = df.keys().map(|t| t.to_string()).collect();
        let index: HashMap<&str, u32> = vocabulary.iter().enumerate().map(|(i, t)| (t.as_str(), i as u32)).collect();
        let n = docs.len() as f64 + 1.0;
        let idf: Vec<f64> = df.values().map(|&d| (n / (d as f64 + 1.0)).ln() + 1.0).collect();
        let rows: Vec<SparseRow> = counts
            .iter()
            .map(|doc| {
                // BTreeMap iteration is in term order, which is vocabulary order.
                let terms: Vec<u32> = doc.keys().map(|t| index[t.as_str()]).collect();
                let values = doc.values().zip(&terms).map(|(&c, &t)| c as f64 * idf[t as usize]).collect();
                let mut row = SparseRow { terms, values };
                row.normalize_l2();
                row
            })
            .collect();
        let unit_rows: Vec<SparseRow> = rows
            .iter()
            .map(|r| {
                let mut u = r.clone();
                u.normalize_l2();
                u
            })
            .collect();
        let mut postings = vec![Vec::new(); vocabulary.len()];
        for (doc, row) in unit_rows.iter().enumerate() {
            for (&t, &v) in row.terms.iter().zip(&row.values) {
                postings[t as usize].push((doc as u32, v));
            }
        }
        TfidfMatrix { vocabulary, idf, rows, postings, unit_rows }
    }

    /// Number of documents.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// Terms in column order (`get_feature_names_out()`).
    pub fn vocabulary(&self) -> &[String] {
        &self.vocabulary
    }

    /// `idf_`, in column order.
    pub fn idf(&self) -> &[f64] {
        &self.idf
    }

    /// Row `doc` of the TF-IDF matrix as (column, value) pairs, ascending columns.
    pub fn row(&self, doc: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let r = &self.rows[doc];
        r.terms.iter().map(|&t| t as usize).zip(r.values.iter().copied())
    }

    /// Row `doc` of `cosine_similarity(X)` into `out` (length `len()`); the diagonal
    /// entry is left as computed (about 1, or 0 for an empty document).
    pub fn similarity_row(&self, doc: usize, out: &mut [f64]) {
        assert_eq!(out.len(), self.len(), "similarity row buffer length");
        out.fill(0.0);
        let row = &self.unit_rows[doc];
        for (&t, &a) in row.terms.iter().zip(&row.values) {
            for &(other, b) in &self.postings[t as usize] {
                out[other as usize] += a * b;
            }
        }
    }

    /// The dense `[len, len]` similarity matrix (for small collections and tests).
    pub fn similarity_matrix(&self) -> Vec<f64> {
        let n = self.len();
        let mut out = vec![0.0; n * n];
        for (doc, row) in out.chunks_exact_mut(n.max(1)).enumerate().take(n) {
            self.similarity_row(doc, row);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_are_runs_of_two_or_more_word_chars() {
        assert_eq!(tokenize("The car's I-95 a_b x Café, 2nd!"), vec!["the", "car", "95", "a_b", "café", "2nd"]);
        assert!(tokenize("a b . ,").is_empty());
    }

    #[test]
    fn identical_documents_have_similarity_one() {
        let m = TfidfMatrix::fit_transform(&["car stops", "car stops", "light is red", "x"]);
        let s = m.similarity_matrix();
        assert!((s[1] - 1.0).abs() < 1e-15);
        assert_eq!(s[2], 0.0);
        // "x" has no token: a zero row, similar to nothing, itself included.
        assert_eq!(s[3 * 4 + 3], 0.0);
    }
}
