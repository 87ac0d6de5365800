//! Shared helpers for the kernel tests: one GPU context, a deterministic RNG, plain-Rust
//! reference implementations and tolerance checks.

use ragdrive::gpu::WeightFormat;
use ragdrive::kernels::quant;

#[path = "../tests/common/mod.rs"]
mod shared;
pub use shared::{assert_close, ctx, fixture};

/// xorshift64*: deterministic test data without a dependency.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed.wrapping_mul(0x9E3779B97F4A7C15) | 1)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545F4914F6CDD1D)
    }

    /// Uniform in [-1, 1).
    pub fn uniform(&mut self) -> f32 {
        ((self.next_u64() >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }

    pub fn vec(&mut self, n: usize, scale: f32) -> Vec<f32> {
        (0..n).map(|_| self.uniform() * scale).collect()
    }

    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
}

/// Values as the f16 weight path stores them (round to nearest f16).
pub fn round_f16(v: &[f32]) -> Vec<f32> {
    v.iter().map(|x| half::f16::from_f32(*x).to_f32()).collect()
}

/// The values a [rows, cols] matrix holds once stored in `format`, computed on the CPU: f16
/// rounding, or the quantised blocks dequantised (`kernels::quant`).
pub fn stored(format: WeightFormat, w: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    match format {
        WeightFormat::F32 => w.to_vec(),
        WeightFormat::F16 => round_f16(w),
        WeightFormat::Q8_0 | WeightFormat::Q4_0 => {
            quant::dequantize_rows(format, &quant::pack_rows(format, w, rows, cols, 0).unwrap(), rows, cols)
        }
    }
}

/// y [m, n] = x [m, k] w[n, k]^T + b, accumulated in f64.
pub fn linear(x: &[f32], w: &[f32], b: Option<&[f32]>, m: usize, n: usize, k: usize) -> Vec<f32> {
    let mut y = vec![0.0f32; m * n];
    for i in 0..m {
        for j in 0..n {
            let mut s = b.map_or(0.0, |b| b[j] as f64);
            for t in 0..k {
                s += x[i * k + t] as f64 * w[j * k + t] as f64;
            }
            y[i * n + j] = s as f32;
        }
    }
    y
}

/// erf in f64: Taylor series below 3, continued fraction for erfc above.
pub fn erf(x: f64) -> f64 {
    let a = x.abs();
    let r = if a < 3.0 {
        let (mut term, mut sum, mut n) = (a, a, 0.0f64);
        loop {
            n += 1.0;
            term *= -a * a / n;
            let add = term / (2.0 * n + 1.0);
            sum += add;
            if add.abs() < 1e-17 {
                break;
            }
        }
        sum * 2.0 / std::f64::consts::PI.sqrt()
    } else {
        let mut f = 0.0f64;
        for k in (1..60).rev() {
            f = (k as f64 / 2.0) / (a + f);
        }
        1.0 - (-a * a).exp() / std::f64::consts::PI.sqrt() / (a + f)
    };
    r.copysign(x)
}

pub fn gelu(x: f32) -> f32 {
    let x = x as f64;
    (0.5 * x * (1.0 + erf(x / std::f64::consts::SQRT_2))) as f32
}
