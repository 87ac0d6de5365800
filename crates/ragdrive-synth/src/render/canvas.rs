//! A square floating-point RGB image (rendered supersampled) and its reduction to the
//! output bytes.

use crate::domain::Rgb;

pub struct Canvas {
    pub size: usize,
    pub pixels: Vec<Rgb>,
}

impl Canvas {
    pub fn new(size: usize) -> Self {
        Canvas { size, pixels: vec![[0.0; 3]; size * size] }
    }

    pub fn at(&mut self, u: usize, v: usize) -> &mut Rgb {
        &mut self.pixels[v * self.size + u]
    }

    /// Adds light to pixel (u, v).
    pub fn add(&mut self, u: usize, v: usize, colour: Rgb, amount: f32) {
        let p = self.at(u, v);
        for c in 0..3 {
            p[c] += colour[c] * amount;
        }
    }

    /// Box-filters `factor` x `factor` blocks into RGB8 bytes (row-major), optionally
    /// mirrored left to right.
    pub fn downsample(&self, factor: usize, mirror: bool) -> Vec<u8> {
        let out = self.size / factor;
        let norm = 1.0 / (factor * factor) as f32;
        let mut bytes = Vec::with_capacity(out * out * 3);
        for oy in 0..out {
            for ox in 0..out {
                let sx = if mirror { out - 1 - ox } else { ox };
                let mut sum = [0.0f32; 3];
                for y in oy * factor..(oy + 1) * factor {
                    let row = &self.pixels[y * self.size + sx * factor..y * self.size + (sx + 1) * factor];
                    for p in row {
                        for c in 0..3 {
                            sum[c] += p[c].clamp(0.0, 1.0);
                        }
                    }
                }
                for c in sum {
                    bytes.push((c * norm * 255.0).round() as u8);
                }
            }
        }
        bytes
    }
}

pub fn mix(a: Rgb, b: Rgb, t: f32) -> Rgb {
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t]
}

pub fn scale(a: Rgb, k: f32) -> Rgb {
    [a[0] * k, a[1] * k, a[2] * k]
}

/// `x` modulo `period` in [0, period), for positive periods; much faster than
/// `rem_euclid`, which calls `fmodf`.
pub fn wrap(x: f32, period: f32) -> f32 {
    x - (x / period).floor() * period
}
