//! The sky and the far background above the horizon, indexed by world azimuth so that
//! it turns with the ego car: tree-covered hills and clouds by day, a skyline with lit
//! windows at night.

use super::canvas::mix;
use crate::domain::{Rgb, Roadside, Style};
use crate::rng::{hash_unit, Rng};
use std::f32::consts::PI;

const HILLS: Rgb = [0.42, 0.55, 0.50];
const SKYLINE: Rgb = [0.05, 0.05, 0.07];
const FAR_WINDOW: Rgb = [0.55, 0.45, 0.25];
const CLOUD: Rgb = [0.98, 0.98, 0.99];
const CLOUD_BASE: Rgb = [0.78, 0.81, 0.87];

/// One round puff of a cloud, in azimuth (radians) and elevation (tangent).
pub struct Puff {
    az: f32,
    elev: f32,
    radius: f32,
    /// Flat cloud bottom.
    base: f32,
}

/// The clouds of a clip (daytime domains only): a few clusters of puffs.
pub fn clouds(style: &Style, seed: u64) -> Vec<Puff> {
    if style.night {
        return Vec::new();
    }
    let mut rng = Rng::new(seed ^ 0xC10D);
    let mut puffs = Vec::new();
    for _ in 0..9 {
        let (az, elev) = (rng.range(-PI, PI), rng.range(0.1, 0.4));
        let base = elev - rng.range(0.0, 0.01);
        for _ in 0..3 + rng.below(5) {
            let radius = rng.range(0.03, 0.07) * (1.0 + elev);
            puffs.push(Puff { az: az + rng.range(-0.12, 0.12), elev: elev + rng.range(0.0, 0.025), radius, base });
        }
    }
    puffs
}

/// The part of the background that depends only on the azimuth of a pixel column.
pub struct Column {
    /// Elevation (tangent) of the top of the hills or skyline.
    horizon_top: f32,
    /// Elevation spans (low, high) covered by cloud puffs.
    cloud_spans: Vec<(f32, f32)>,
    /// Index of the far-window column (city skyline).
    window_col: i64,
    window_gap: bool,
}

/// Precomputes the background of the column at world azimuth `az` (radians).
pub fn column(style: &Style, seed: u64, clouds: &[Puff], az: f32) -> Column {
    let phase = (seed % 1000) as f32;
    let horizon_top = match style.roadside {
        Roadside::Houses => {
            0.03 + 0.015 * (3.0 * az + phase).sin() + 0.008 * (7.0 * az + 2.0 * phase).sin() + 0.004 * (19.0 * az).sin()
        }
        Roadside::Buildings => 0.04 + 0.22 * hash_unit(seed, (az / 0.05).floor() as i64, 0).powi(2),
    };
    let cloud_spans = clouds
        .iter()
        .filter_map(|p| {
            let da = (az - p.az + PI).rem_euclid(2.0 * PI) - PI;
            let half2 = p.radius * p.radius - da * da;
            (half2 > 0.0).then(|| {
                let half = half2.sqrt();
                ((p.elev - half).max(p.base), p.elev + half)
            })
        })
        .collect();
    Column {
        horizon_top,
        cloud_spans,
        window_col: (az / 0.007).floor() as i64,
        window_gap: (az / 0.007).fract() <= 0.35,
    }
}

/// Colour of column `col` at elevation `elev` (tangent above the horizon, > 0).
pub fn shade(style: &Style, seed: u64, col: &Column, elev: f32) -> Rgb {
    let sky = mix(style.sky_horizon, style.sky_top, (elev / 0.5).clamp(0.0, 1.0).sqrt());
    if elev < col.horizon_top {
        return match style.roadside {
            Roadside::Houses => mix(HILLS, style.haze, 0.35),
            Roadside::Buildings => {
                let row = (elev / 0.012).floor() as i64;
                let lit =
                    !col.window_gap && (elev / 0.012).fract() > 0.4 && hash_unit(seed ^ 7, col.window_col, row) > 0.82;
                if lit {
                    FAR_WINDOW
                } else {
                    SKYLINE
                }
            }
        };
    }
    // Clouds: whiter towards the top of the highest puff covering this point.
    let cover = col
        .cloud_spans
        .iter()
        .filter(|(lo, hi)| elev >= *lo && elev <= *hi)
        .map(|(lo, hi)| (elev - lo) / (hi - lo))
        .fold(None, |best: Option<f32>, t| Some(best.map_or(t, |b| b.max(t))));
    match cover {
        Some(t) => mix(CLOUD_BASE, CLOUD, t.sqrt()),
        None => sky,
    }
}
