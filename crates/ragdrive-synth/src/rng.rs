//! A small, fully specified pseudo-random generator (SplitMix64), so that the same seed
//! gives byte-identical output on every platform and with every dependency version.

use ragdrive_core::rng::{mix64, SplitMix64, GOLDEN_GAMMA};

/// SplitMix64 with the draws the synthetic world uses (f32 units, multiply-shift ranges).
#[derive(Debug, Clone)]
pub struct Rng(SplitMix64);

/// Derives an independent stream seed from a parent seed and a label (e.g. a clip index).
pub fn derive_seed(parent: u64, label: u64) -> u64 {
    mix64(parent ^ mix64(label.wrapping_add(GOLDEN_GAMMA)))
}

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(SplitMix64::new(seed))
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform integer in [0, n); `n` must be positive.
    pub fn below(&mut self, n: usize) -> usize {
        debug_assert!(n > 0);
        (((self.next_u64() >> 32) * n as u64) >> 32) as usize
    }

    pub fn chance(&mut self, p: f32) -> bool {
        self.unit() < p
    }

    /// A uniformly chosen element of a non-empty slice.
    pub fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }

    /// A new generator whose stream is independent of the rest of this one's.
    pub fn fork(&mut self) -> Rng {
        Rng::new(mix64(self.next_u64()))
    }
}

/// A stateless hash of integer coordinates to [0, 1), for textures that must stay fixed
/// to the world (asphalt grain, lit windows) from frame to frame.
pub fn hash_unit(seed: u64, a: i64, b: i64) -> f32 {
    let h = mix64(seed ^ mix64((a as u64).wrapping_mul(0x1000_0000_01B3) ^ (b as u64).rotate_left(32)));
    (h >> 40) as f32 / (1u64 << 24) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream_and_ranges_hold() {
        let mut a = Rng::new(7);
        let mut b = Rng::new(7);
        for _ in 0..1000 {
            let x = a.unit();
            assert_eq!(x, b.unit());
            assert!((0.0..1.0).contains(&x));
            assert!(a.below(5) < 5);
            b.below(5);
        }
        assert_ne!(derive_seed(1, 0), derive_seed(1, 1));
    }
}
