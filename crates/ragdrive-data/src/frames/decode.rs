//! Decoding frame image files into RGB pixels.

use anyhow::{bail, Context, Result};
use std::path::Path;

/// One decoded frame: interleaved RGB bytes, `height * width * 3`.
#[derive(Debug, Clone, PartialEq)]
pub struct RgbFrame {
    pub height: usize,
    pub width: usize,
    pub rgb: Vec<u8>,
}

/// Decodes a PNG or JPEG file (format from the content, not the extension) into RGB.
/// Grey frames are expanded to RGB, alpha is dropped and 16-bit samples are reduced to
/// 8 bits, as PIL's `convert("RGB")` does.
pub fn decode_frame(path: &Path) -> Result<RgbFrame> {
    let reader = image::ImageReader::open(path)
        .with_context(|| format!("cannot open frame {}", path.display()))?
        .with_guessed_format()
        .with_context(|| format!("cannot read frame {}", path.display()))?;
    if reader.format().is_none() {
        bail!("frame {} is not a PNG or JPEG image", path.display());
    }
    let image = reader.decode().with_context(|| format!("frame {} is corrupt or unsupported", path.display()))?;
    let (width, height) = (image.width() as usize, image.height() as usize);
    if width == 0 || height == 0 {
        bail!("frame {} has zero size ({width}x{height})", path.display());
    }
    Ok(RgbFrame { height, width, rgb: image.into_rgb8().into_raw() })
}
