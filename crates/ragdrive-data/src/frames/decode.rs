//! Decoding frame image files into RGB pixels, and reading their headers alone.
//!
//! Before any pixel is decoded, the header's size must be within [`MAX_FRAME_SIDE`] and
//! [`MAX_FRAME_PIXELS`] and the file complete (see [`super::structure`]), so a damaged
//! or oversized frame is an error naming the file instead of grey rows or gigabytes of
//! allocation. Decoding then holds at most about 11 bytes per pixel at once (a 16-bit
//! RGBA PNG and its RGB copy).

use super::structure::{jpeg_problem, png_problem, webp_problem};
use anyhow::{bail, Context, Result};
use image::{DynamicImage, ImageDecoder, ImageFormat, ImageReader};
use std::io::Cursor;
use std::path::Path;

/// The widest or tallest frame accepted, in pixels.
pub const MAX_FRAME_SIDE: u32 = 8192;
/// The most pixels a frame may have: 16.8 million (4096 x 4096; 4K UHD is 8.3 million).
pub const MAX_FRAME_PIXELS: u64 = 1 << 24;

/// One decoded frame: interleaved RGB bytes, `height * width * 3`.
#[derive(Debug, Clone, PartialEq)]
pub struct RgbFrame {
    pub height: usize,
    pub width: usize,
    pub rgb: Vec<u8>,
}

/// The image formats frames may have.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameFormat {
    Png,
    Jpeg,
    WebP,
}

/// What a frame's header says, read without decoding pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameInfo {
    pub format: FrameFormat,
    pub width: u32,
    pub height: u32,
}

/// Reads a frame's format and size and checks that the file is complete and within the
/// size limits, without decoding pixels. The format is taken from the content, or from
/// the extension where the content is not recognised.
pub fn probe_frame(path: &Path) -> Result<FrameInfo> {
    let bytes = read(path)?;
    let (info, _) = open(&bytes, path)?;
    Ok(info)
}

/// Decodes a PNG, JPEG or WebP file (format as [`probe_frame`] finds it) into RGB.
/// Grey frames are expanded to RGB, alpha is dropped and 16-bit samples are reduced to
/// 8 bits, as PIL's `convert("RGB")` does.
pub fn decode_frame(path: &Path) -> Result<RgbFrame> {
    let bytes = read(path)?;
    let (info, decoder) = open(&bytes, path)?;
    let image = DynamicImage::from_decoder(decoder)
        .with_context(|| format!("frame {} is corrupt or unsupported", path.display()))?;
    Ok(RgbFrame { height: info.height as usize, width: info.width as usize, rgb: image.into_rgb8().into_raw() })
}

fn read(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).with_context(|| format!("cannot open frame {}", path.display()))
}

/// The checked header and a decoder ready to decode the pixels.
fn open<'a>(bytes: &'a [u8], path: &Path) -> Result<(FrameInfo, impl ImageDecoder + 'a)> {
    let image_format = image::guess_format(bytes).or_else(|_| ImageFormat::from_path(path));
    let (format, image_format, problem) = match image_format {
        Ok(f @ ImageFormat::Png) => (FrameFormat::Png, f, png_problem(bytes)),
        Ok(f @ ImageFormat::Jpeg) => (FrameFormat::Jpeg, f, jpeg_problem(bytes)),
        Ok(f @ ImageFormat::WebP) => (FrameFormat::WebP, f, webp_problem(bytes)),
        _ => bail!("frame {} is not a PNG, JPEG or WebP image", path.display()),
    };
    let decoder = ImageReader::with_format(Cursor::new(bytes), image_format)
        .into_decoder()
        .with_context(|| format!("frame {} is corrupt or unsupported", path.display()))?;
    let (width, height) = decoder.dimensions();
    if width == 0 || height == 0 {
        bail!("frame {} has zero size ({width}x{height})", path.display());
    }
    if width > MAX_FRAME_SIDE || height > MAX_FRAME_SIDE || width as u64 * height as u64 > MAX_FRAME_PIXELS {
        bail!(
            "frame {} is {width}x{height}; frames may be at most {MAX_FRAME_SIDE} px per side and {MAX_FRAME_PIXELS} \
             pixels: scale it down (e.g. `ffmpeg -i IN -vf scale=1280:-2 OUT`)",
            path.display()
        );
    }
    if let Some(problem) = problem {
        bail!(
            "frame {} is corrupt or unsupported: {problem} (truncated or damaged?); extract or copy it again",
            path.display()
        );
    }
    Ok((FrameInfo { format, width, height }, decoder))
}
