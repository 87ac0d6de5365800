//! The sky and the far background above the horizon, indexed by world azimuth so that
//! it turns with the ego car: tree-covered hills and clouds by day, a skyline with lit
//! windows at night.

use super::canvas::mix;
use crate::domain::{Rgb, Roadside, Style};
use crate::rng::hash_unit;

const HILLS: Rgb = [0.42, 0.55, 0.50];
const SKYLINE: Rgb = [0.05, 0.05, 0.07];
const FAR_WINDOW: Rgb = [0.55, 0.45, 0.25];
const CLOUD: Rgb = [0.97, 0.97, 0.98];

/// Colour at world azimuth `az` (radians) and elevation `elev` (tangent above the
/// horizon, > 0).
pub fn shade(style: &Style, seed: u64, az: f32, elev: f32) -> Rgb {
    let sky = mix(
        style.sky_horizon,
        style.sky_top,
        (elev / 0.5).clamp(0.0, 1.0).sqrt(),
    );
    match style.roadside {
        Roadside::Houses => {
            let phase = (seed % 1000) as f32;
            let hill = 0.03
                + 0.015 * (3.0 * az + phase).sin()
                + 0.008 * (7.0 * az + 2.0 * phase).sin()
                + 0.004 * (19.0 * az).sin();
            if elev < hill {
                return mix(HILLS, style.haze, 0.35);
            }
            let cloud = ((5.0 * az + phase).sin() * (11.0 * az - phase).sin()
                + (elev * 14.0 - 2.5).sin()
                - 0.9)
                .max(0.0);
            mix(sky, CLOUD, (cloud * 1.5).min(0.8) * (elev / 0.08).min(1.0))
        }
        Roadside::Buildings => {
            let bin = (az / 0.05).floor() as i64;
            let height = 0.04 + 0.22 * hash_unit(seed, bin, 0).powi(2);
            if elev < height {
                let col = (az / 0.007).floor() as i64;
                let row = (elev / 0.012).floor() as i64;
                let lit = hash_unit(seed ^ 7, col, row) > 0.82
                    && (az / 0.007).fract() > 0.35
                    && (elev / 0.012).fract() > 0.4;
                return if lit { FAR_WINDOW } else { SKYLINE };
            }
            sky
        }
    }
}
