//! Positive / negative mining from TF-IDF similarity, as RAG-Driver's
//! `retrieval/matching.py` does it, made deterministic.
//!
//! For anchor `i`, let the candidates be all other samples (`m = n - 1` of them):
//! - **positives**: ranks `positive_ranks` of the candidates sorted by similarity,
//!   descending. The code's `np.argsort(-sim)[:, 1:4]` with the diagonal zeroed skips
//!   the single most similar sample and takes the next three; the default keeps that.
//! - **negatives**: ranks `negative_ranks` of the candidates sorted by similarity,
//!   ascending, at most `max_negatives` of them (code: `np.argsort(sim)[:, 200:3000]`
//!   then `[:1000]`, i.e. ascending ranks 200..1200).
//!
//! Deviations, all documented choices:
//! - **Ties** are broken by ascending sample index in both orders (numpy's default
//!   argsort is not stable, so the original's tie order is unspecified; this equals
//!   `np.argsort(..., kind="stable")`).
//! - **The anchor itself** is never a candidate. In the code its zeroed self-similarity
//!   could land among the negatives (or, for a sample with fewer than 4 similar others,
//!   among the positives).
//! - **Small datasets**: the negative band is clamped to
//!   `start = min(negative_ranks.start, m / 4)`,
//!   `end = min(negative_ranks.end, start + max_negatives, m / 2)` (and `end >= start`),
//!   so negatives always come from the less similar half. From `m >= 2400` (the
//!   original's 16,803 samples included) this is exactly the code's band. Positive ranks
//!   are clamped to `m`. A negative that is also a positive (possible only when `m` is
//!   tiny) is dropped from the negatives.

use std::cmp::Ordering;
use std::ops::Range;

use ragdrive_core::progress::Progress;

use super::vectorizer::TfidfMatrix;

/// Which ranks become positives and negatives (defaults: RAG-Driver's code).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MiningConfig {
    /// Ranks in the descending similarity order of the other samples.
    pub positive_ranks: Range<usize>,
    /// Ranks in the ascending similarity order of the other samples (before clamping).
    pub negative_ranks: Range<usize>,
    pub max_negatives: usize,
}

impl Default for MiningConfig {
    fn default() -> Self {
        MiningConfig { positive_ranks: 1..4, negative_ranks: 200..3000, max_negatives: 1000 }
    }
}

impl MiningConfig {
    /// The negative band actually used for `m` candidates (see the module doc).
    pub fn negative_band(&self, m: usize) -> Range<usize> {
        let start = self.negative_ranks.start.min(m / 4);
        let end = self.negative_ranks.end.min(start.saturating_add(self.max_negatives)).min(m / 2).max(start);
        start..end
    }

    /// The positive ranks actually used for `m` candidates.
    pub fn positive_band(&self, m: usize) -> Range<usize> {
        let end = self.positive_ranks.end.min(m);
        self.positive_ranks.start.min(end)..end
    }
}

/// Mined sample indices for one anchor.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct MinedExamples {
    pub positives: Vec<usize>,
    pub negatives: Vec<usize>,
}

/// Mines positives and negatives for every sample of `matrix`. `progress` advances by
/// one per anchor.
pub fn mine(matrix: &TfidfMatrix, config: &MiningConfig, progress: &dyn Progress) -> Vec<MinedExamples> {
    let n = matrix.len();
    let m = n.saturating_sub(1);
    let positive_band = config.positive_band(m);
    let negative_band = config.negative_band(m);
    let mut sims = vec![0.0; n];
    let mut order: Vec<usize> = Vec::with_capacity(m);
    (0..n)
        .map(|anchor| {
            matrix.similarity_row(anchor, &mut sims);
            let descending = |a: &usize, b: &usize| by_similarity(&sims, *b, *a).then(a.cmp(b));
            let ascending = |a: &usize, b: &usize| by_similarity(&sims, *a, *b).then(a.cmp(b));
            let positives = ranks(&mut order, anchor, n, positive_band.clone(), descending);
            let mut negatives = ranks(&mut order, anchor, n, negative_band.clone(), ascending);
            negatives.retain(|j| !positives.contains(j));
            progress.advance(1, "");
            MinedExamples { positives, negatives }
        })
        .collect()
}

/// Similarities are sums of non-negative products: finite and never -0.0, so
/// `total_cmp` is the numeric order.
fn by_similarity(sims: &[f64], a: usize, b: usize) -> Ordering {
    sims[a].total_cmp(&sims[b])
}

/// Elements at `band` of the candidates (all indices but `anchor`) sorted by `cmp`,
/// a total order. Uses partial selection: O(n) plus sorting the band's prefix.
fn ranks(
    order: &mut Vec<usize>,
    anchor: usize,
    n: usize,
    band: Range<usize>,
    cmp: impl Fn(&usize, &usize) -> Ordering,
) -> Vec<usize> {
    if band.is_empty() {
        return Vec::new();
    }
    order.clear();
    order.extend((0..n).filter(|&j| j != anchor));
    let prefix = &mut order[..];
    if band.end < prefix.len() {
        prefix.select_nth_unstable_by(band.end, &cmp);
    }
    let head = &mut prefix[..band.end];
    head.sort_unstable_by(&cmp);
    head[band].to_vec()
}

#[cfg(test)]
mod tests {
    use super::*;
    use ragdrive_core::progress::Silent;

    #[test]
    fn band_matches_the_original_for_large_sets() {
        let c = MiningConfig::default();
        assert_eq!(c.negative_band(16_802), 200..1200);
        assert_eq!(c.negative_band(2400), 200..1200);
        assert_eq!(c.negative_band(59), 14..29);
        assert_eq!(c.negative_band(1), 0..0);
        assert_eq!(c.positive_band(2), 1..2);
    }

    #[test]
    fn positives_skip_the_top_rank_and_exclude_the_anchor() {
        let docs = ["car stops red light", "car stops red light", "car stops light", "car stops", "car", "road clear"];
        let mined = mine(&TfidfMatrix::fit_transform(&docs), &MiningConfig::default(), &Silent);
        // Anchor 0: doc 1 is the top rank (identical), skipped; then 2, 3, 4.
        assert_eq!(mined[0].positives, vec![2, 3, 4]);
        assert!(mined.iter().enumerate().all(|(i, e)| !e.positives.contains(&i)));
    }
}
