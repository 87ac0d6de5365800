//! TF-IDF similarity and mining against scikit-learn (fixture from
//! tools/memory/gen_tfidf_fixture.py): similarities to 1e-6 (in practice they agree to
//! about 1e-16), mined index lists identical.

use ragdrive_core::progress::Silent;
use std::collections::HashMap;

use ragdrive_memory::tfidf::{mine, MiningConfig, TfidfMatrix};
use serde::Deserialize;

const FIXTURE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../fixtures/memory/tfidf_sklearn.json");

#[derive(Deserialize)]
struct Fixture {
    small: Small,
    large: Large,
}

#[derive(Deserialize)]
struct Small {
    docs: Vec<String>,
    vocabulary: Vec<String>,
    idf: Vec<f64>,
    similarity: Vec<Vec<f64>>,
    positives: Vec<Vec<usize>>,
    negatives: Vec<Vec<usize>>,
}

#[derive(Deserialize)]
struct Large {
    docs: Vec<String>,
    similarity_rows: HashMap<String, Vec<f64>>,
    positives: Vec<Vec<usize>>,
    negatives: HashMap<String, Vec<usize>>,
    negative_digests: Vec<u64>,
    negative_counts: Vec<usize>,
}

fn fixture() -> Fixture {
    let text = std::fs::read_to_string(FIXTURE).expect("read tfidf fixture");
    serde_json::from_str(&text).expect("parse tfidf fixture")
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

#[test]
fn small_set_matches_sklearn_exactly() {
    let small = fixture().small;
    let matrix = TfidfMatrix::fit_transform(&small.docs);
    assert_eq!(matrix.vocabulary(), &small.vocabulary[..]);
    let idf_diff = max_abs_diff(matrix.idf(), &small.idf);
    assert!(idf_diff < 1e-12, "idf differs by {idf_diff}");

    let expected: Vec<f64> = small.similarity.concat();
    let sim_diff = max_abs_diff(&matrix.similarity_matrix(), &expected);
    println!("small: max |sim - sklearn| = {sim_diff:e}");
    assert!(sim_diff < 1e-6, "similarity differs by {sim_diff}");

    let mined = mine(&matrix, &MiningConfig::default(), &Silent);
    for (i, m) in mined.iter().enumerate() {
        assert_eq!(m.positives, small.positives[i], "positives of anchor {i}");
        assert_eq!(m.negatives, small.negatives[i], "negatives of anchor {i}");
    }
}

#[test]
fn large_set_uses_the_original_band_and_matches_sklearn() {
    let large = fixture().large;
    let matrix = TfidfMatrix::fit_transform(&large.docs);
    let n = matrix.len();
    let mut row = vec![0.0; n];
    for (anchor, expected) in &large.similarity_rows {
        matrix.similarity_row(anchor.parse().unwrap(), &mut row);
        let diff = max_abs_diff(&row, expected);
        println!("large: anchor {anchor}: max |sim - sklearn| = {diff:e}");
        assert!(diff < 1e-6, "similarity row {anchor} differs by {diff}");
    }

    let config = MiningConfig::default();
    assert_eq!(config.negative_band(n - 1), 200..1200);
    let mined = mine(&matrix, &config, &Silent);
    for (i, m) in mined.iter().enumerate() {
        assert_eq!(m.positives, large.positives[i], "positives of anchor {i}");
        assert_eq!(m.negatives.len(), large.negative_counts[i], "negatives of anchor {i}");
        let digest: u64 = m.negatives.iter().enumerate().map(|(r, &j)| (r as u64 + 1) * j as u64).sum();
        assert_eq!(digest, large.negative_digests[i], "negatives of anchor {i}");
    }
    for (anchor, expected) in &large.negatives {
        let i: usize = anchor.parse().unwrap();
        assert_eq!(&mined[i].negatives, expected, "negatives of anchor {i}");
    }
}
