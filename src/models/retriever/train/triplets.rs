//! Triplets for training: a seeded train / held-out split, TF-IDF mining inside each part
//! (`ragdrive_memory::tfidf`, RAG-Driver's `retrieval/matching.py` bands), and per-epoch
//! sampling of one positive and one negative per anchor.

use ragdrive_memory::tfidf::{mine, MiningConfig, TfidfMatrix};

use super::data::TrainingSet;
use super::network::TripletBatch;
use crate::progress::Progress;
use ragdrive_core::rng::SplitMix64;

/// An anchor with the samples mined for it (indices into the training set).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Candidates {
    pub anchor: usize,
    pub positives: Vec<usize>,
    pub negatives: Vec<usize>,
}

/// (anchor, positive, negative) sample indices.
pub type Triplet = (usize, usize, usize);

/// Splits 0..n into (train, held-out) with `round(n * fraction)` held-out samples chosen
/// by a seeded shuffle; both lists ascending.
pub fn split(n: usize, fraction: f64, rng: &mut SplitMix64) -> (Vec<usize>, Vec<usize>) {
    let mut order: Vec<usize> = (0..n).collect();
    rng.shuffle(&mut order);
    let held = ((n as f64 * fraction).round() as usize).min(n);
    let mut held_out = order[..held].to_vec();
    let mut train = order[held..].to_vec();
    held_out.sort_unstable();
    train.sort_unstable();
    (train, held_out)
}

/// Mines positives and negatives among `subset` only (TF-IDF fitted on the subset's
/// texts, as RAG-Driver fits it on its training set). Anchors left without a positive or
/// a negative (possible in very small sets) are dropped. `progress` advances by one per
/// anchor.
pub fn mine_subset(set: &TrainingSet, subset: &[usize], progress: &dyn Progress) -> Vec<Candidates> {
    let texts: Vec<&str> = subset.iter().map(|&i| set.texts[i].as_str()).collect();
    let matrix = TfidfMatrix::fit_transform(&texts);
    mine(&matrix, &MiningConfig::default(), progress)
        .into_iter()
        .enumerate()
        .filter(|(_, m)| !m.positives.is_empty() && !m.negatives.is_empty())
        .map(|(local, m)| Candidates {
            anchor: subset[local],
            positives: m.positives.iter().map(|&j| subset[j]).collect(),
            negatives: m.negatives.iter().map(|&j| subset[j]).collect(),
        })
        .collect()
}

/// One epoch: every anchor once, in shuffled order, with a random positive and negative
/// from its candidates.
pub fn sample_epoch(candidates: &[Candidates], rng: &mut SplitMix64) -> Vec<Triplet> {
    let mut order: Vec<usize> = (0..candidates.len()).collect();
    rng.shuffle(&mut order);
    order
        .into_iter()
        .map(|c| {
            let c = &candidates[c];
            (c.anchor, c.positives[rng.below(c.positives.len())], c.negatives[rng.below(c.negatives.len())])
        })
        .collect()
}

/// The input rows of `triplets` as one batch.
pub fn gather(set: &TrainingSet, triplets: &[Triplet]) -> TripletBatch {
    let mut rows = Vec::with_capacity(3 * triplets.len() * set.input_dim);
    for pick in [|t: &Triplet| t.0, |t: &Triplet| t.1, |t: &Triplet| t.2] {
        for t in triplets {
            rows.extend_from_slice(set.row(pick(t)));
        }
    }
    TripletBatch { rows, triplets: triplets.len() }
}
