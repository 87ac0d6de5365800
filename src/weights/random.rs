//! Random weights of a given tensor list, made on demand instead of read from a file: what
//! `ragdrive bench` runs model shapes with when it has no checkpoint. Values are
//! deterministic (a seed and the tensor's name), uniform, scaled so that activations stay
//! near unit size: matrices in +-sqrt(3 / fan_in) (unit-variance outputs for unit inputs),
//! vectors (norm weights, biases) in 1 +- 0.1.

use std::collections::HashMap;

use anyhow::{anyhow, bail, Result};
use ragdrive_core::fnv::fnv1a64;
use ragdrive_core::rng::SplitMix64;

/// Values generated per worker task (each from its own seed, so threads do not change them).
const CHUNK: usize = 1 << 20;

/// A checkpoint's tensor names and shapes, without stored values.
pub struct RandomWeights {
    shapes: HashMap<String, Vec<usize>>,
    seed: u64,
}

impl RandomWeights {
    /// Tensors `(name, shape)`, each name once.
    pub fn new(tensors: impl IntoIterator<Item = (String, Vec<usize>)>, seed: u64) -> Result<Self> {
        let mut shapes = HashMap::new();
        for (name, shape) in tensors {
            if shape.is_empty() || shape.contains(&0) {
                bail!("random tensor `{name}`: shape {shape:?} holds no values");
            }
            if shapes.insert(name.clone(), shape).is_some() {
                bail!("random tensor `{name}` is listed twice");
            }
        }
        Ok(Self { shapes, seed })
    }

    pub fn contains(&self, name: &str) -> bool {
        self.shapes.contains_key(name)
    }

    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.shapes.keys().map(String::as_str)
    }

    /// Values of all tensors together.
    pub fn values(&self) -> u64 {
        self.shapes.values().map(|s| s.iter().product::<usize>() as u64).sum()
    }

    /// The values of `name`, which must have shape `shape`, made on all cores.
    pub fn f32(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>> {
        let mut out = vec![0.0f32; shape.iter().product()];
        self.rows(name, shape, 0, &mut out)?;
        Ok(out)
    }

    /// Rows `row0..` of `name` (shape `shape`, rows along its first dimension) into `out`,
    /// whose length is a whole number of rows: the values [`RandomWeights::f32`] holds there,
    /// made on all cores. Value `i` of a tensor is draw `i % CHUNK` of the generator seeded
    /// for chunk `i / CHUNK`, so any range can be made on its own.
    pub fn rows(&self, name: &str, shape: &[usize], row0: usize, out: &mut [f32]) -> Result<()> {
        let stored =
            self.shapes.get(name).ok_or_else(|| anyhow!("tensor `{name}` is missing from the random model"))?;
        if stored != shape {
            bail!("random tensor `{name}` has shape {stored:?}, expected {shape:?}");
        }
        super::whole_rows(&format!("random tensor `{name}`"), shape, row0, out.len())?;
        let start = row0 * shape[1..].iter().product::<usize>();
        let (center, half_width) = match shape {
            [_] => (1.0, 0.1),
            [_, rest @ ..] => (0.0, (3.0 / rest.iter().product::<usize>() as f64).sqrt()),
            [] => unreachable!("shapes are checked non-empty"),
        };
        // FNV-1a of the name: the per-tensor part of the seed.
        let seed = self.seed ^ fnv1a64(name.as_bytes());
        // `out` cut where the generator's chunks start: (value index, values).
        let mut pieces = Vec::new();
        let (mut at, mut rest) = (start, out);
        while !rest.is_empty() {
            let len = (CHUNK - at % CHUNK).min(rest.len());
            let (piece, tail) = rest.split_at_mut(len);
            pieces.push((at, piece));
            at += len;
            rest = tail;
        }
        let draw = |at: usize, values: &mut [f32]| {
            let c = (at / CHUNK) as u64;
            let mut rng = SplitMix64::new(seed.wrapping_add(c).wrapping_mul(0x9E37_79B9_7F4A_7C15));
            rng.skip((at % CHUNK) as u64);
            for v in values {
                *v = (center + half_width * (2.0 * rng.uniform() - 1.0)) as f32;
            }
        };
        let threads = std::thread::available_parallelism().map_or(1, |t| t.get());
        if pieces.len() == 1 || threads == 1 {
            pieces.into_iter().for_each(|(at, values)| draw(at, values));
            return Ok(());
        }
        let per_thread = pieces.len().div_ceil(threads);
        let mut pieces = pieces.into_iter();
        let draw = &draw;
        std::thread::scope(|s| loop {
            let mine: Vec<(usize, &mut [f32])> = pieces.by_ref().take(per_thread).collect();
            if mine.is_empty() {
                break;
            }
            s.spawn(move || mine.into_iter().for_each(|(at, values)| draw(at, values)));
        });
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The values of a [rows, 7] matrix drawn in one pass per chunk, without skipping.
    fn drawn_in_order(seed: u64, name: &str, n: usize) -> Vec<f32> {
        let seed = seed ^ fnv1a64(name.as_bytes());
        let half_width = (3.0f64 / 7.0).sqrt();
        let mut out = Vec::with_capacity(n);
        for c in 0..n.div_ceil(CHUNK) {
            let mut rng = SplitMix64::new(seed.wrapping_add(c as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
            for _ in c * CHUNK..((c + 1) * CHUNK).min(n) {
                out.push((0.0 + half_width * (2.0 * rng.uniform() - 1.0)) as f32);
            }
        }
        out
    }

    /// Rows made in pieces that straddle the generator's chunks hold the values drawn for the
    /// whole tensor in order.
    #[test]
    fn row_ranges_match_the_whole_tensor() {
        // Rows of 7 values, 3 chunks and a bit: chunk starts fall inside rows.
        let shape = vec![3 * CHUNK / 7 + 5, 7];
        let weights = RandomWeights::new([("w".to_string(), shape.clone()), ("b".to_string(), vec![9])], 5).unwrap();
        let whole = weights.f32("w", &shape).unwrap();
        let reference = drawn_in_order(5, "w", shape[0] * 7);
        assert!(whole.iter().zip(&reference).all(|(a, b)| a.to_bits() == b.to_bits()), "whole tensor");
        // Runs of rows in pieces of 1000 and of a chunk and a bit, and single rows around
        // each chunk start.
        let mut ranges = Vec::new();
        for piece_rows in [1000, CHUNK / 7 + 3] {
            ranges.extend((0..shape[0]).step_by(piece_rows).map(|r| r..(r + piece_rows).min(shape[0])));
        }
        ranges.extend((1..=3).flat_map(|c| c * CHUNK / 7 - 1..c * CHUNK / 7 + 2).map(|r| r..r + 1));
        for rows in ranges {
            let mut part = vec![0.0; rows.len() * 7];
            weights.rows("w", &shape, rows.start, &mut part).unwrap();
            assert!(
                part.iter().zip(&whole[rows.start * 7..]).all(|(a, b)| a.to_bits() == b.to_bits()),
                "rows {rows:?}"
            );
        }
        let mut part = vec![0.0; 4];
        weights.rows("b", &[9], 5, &mut part).unwrap();
        assert_eq!(part, weights.f32("b", &[9]).unwrap()[5..]);
        let err = weights.rows("w", &shape, shape[0], &mut [0.0; 7]).unwrap_err();
        assert!(format!("{err:#}").contains("not whole rows"), "{err:#}");
    }
}
