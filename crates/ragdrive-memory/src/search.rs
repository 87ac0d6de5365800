//! CPU reference of the retrieval step: cosine top-k over the memory's embeddings.
//! The engine runs the same search on the GPU; this is its oracle and fallback.

pub use ragdrive_core::Hit;

/// The `k` entries of `embeddings` (`[N, dim]` row-major, rows L2-normalised) most
/// similar to `query` (L2-normalised), best first; ties go to the lower index. `exclude`
/// drops one entry (the query's own, when it is in the memory).
pub fn top_k(embeddings: &[f32], dim: usize, query: &[f32], k: usize, exclude: Option<usize>) -> Vec<Hit> {
    assert_eq!(query.len(), dim, "query width");
    let mut hits: Vec<Hit> = embeddings
        .chunks_exact(dim)
        .enumerate()
        .filter(|(i, _)| Some(*i) != exclude)
        .map(|(index, row)| Hit { index, score: row.iter().zip(query).map(|(a, b)| a * b).sum() })
        .collect();
    let order = |a: &Hit, b: &Hit| b.score.total_cmp(&a.score).then(a.index.cmp(&b.index));
    if k < hits.len() {
        hits.select_nth_unstable_by(k, order);
        hits.truncate(k);
    }
    hits.sort_unstable_by(order);
    hits
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn best_first_ties_to_lower_index_and_exclusion() {
        let e = [1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.6, 0.8];
        let hits = top_k(&e, 2, &[1.0, 0.0], 3, None);
        let idx: Vec<usize> = hits.iter().map(|h| h.index).collect();
        assert_eq!(idx, vec![0, 2, 3]);
        let hits = top_k(&e, 2, &[1.0, 0.0], 2, Some(0));
        assert_eq!(hits.iter().map(|h| h.index).collect::<Vec<_>>(), vec![2, 3]);
    }
}
