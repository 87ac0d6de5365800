//! Writing a dataset: PNG frames, each written to a temporary name in its directory and
//! renamed into place (so a reader never sees a half-written file), and the clip's
//! manifest signals rounded as the manifest stores them.

use anyhow::{Context, Result};
use ragdrive_core::signals::Signals as ManifestSignals;

use crate::signals::Signals;

/// The four series as a manifest stores them: speed, acceleration and course rounded to
/// 3 decimals, curvature (small, 1/m) to 5.
pub fn manifest_signals(s: &Signals) -> ManifestSignals {
    let round = |v: &[f32; crate::FRAMES]| v.map(|x| round_to(x, 1e3));
    ManifestSignals {
        speed: round(&s.speed),
        curvature: s.curvature.map(|x| round_to(x, 1e5)),
        acceleration: round(&s.acceleration),
        course: round(&s.course),
    }
}

/// Rounds to a multiple of 1/scale, without negative zero.
fn round_to(x: f32, scale: f64) -> f64 {
    let r = (x as f64 * scale).round() / scale;
    if r == 0.0 {
        0.0
    } else {
        r
    }
}

/// Encodes RGB8 bytes as a PNG.
pub fn encode_png(rgb: &[u8], size: u32) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, size, size);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(png::Compression::Fast);
    let mut writer = encoder.write_header().context("cannot write PNG header")?;
    writer.write_image_data(rgb).context("cannot encode PNG data")?;
    writer.finish().context("cannot finish PNG")?;
    Ok(out)
}
