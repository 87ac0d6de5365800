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
        let stored =
            self.shapes.get(name).ok_or_else(|| anyhow!("tensor `{name}` is missing from the random model"))?;
        if stored != shape {
            bail!("random tensor `{name}` has shape {stored:?}, expected {shape:?}");
        }
        let n: usize = shape.iter().product();
        let (center, half_width) = match shape {
            [_] => (1.0, 0.1),
            [_, rest @ ..] => (0.0, (3.0 / rest.iter().product::<usize>() as f64).sqrt()),
            [] => unreachable!("shapes are checked non-empty"),
        };
        // FNV-1a of the name: the per-tensor part of the seed.
        let seed = self.seed ^ fnv1a64(name.as_bytes());
        let mut out = vec![0.0f32; n];
        let threads = std::thread::available_parallelism().map_or(1, |t| t.get());
        let chunks: Vec<(usize, &mut [f32])> = out.chunks_mut(CHUNK).enumerate().collect();
        let per_thread = chunks.len().div_ceil(threads);
        let mut chunks = chunks.into_iter();
        std::thread::scope(|s| loop {
            let mine: Vec<(usize, &mut [f32])> = chunks.by_ref().take(per_thread).collect();
            if mine.is_empty() {
                break;
            }
            s.spawn(move || {
                for (c, values) in mine {
                    let mut rng = SplitMix64::new(seed.wrapping_add(c as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
                    for v in values {
                        *v = (center + half_width * (2.0 * rng.uniform() - 1.0)) as f32;
                    }
                }
            });
        });
        Ok(out)
    }
}
