//! Short-side bilinear scaling and centre crop, matching the reference video transform.
//!
//! Reference (LanguageBind video processor, decord backend): pytorchvideo's
//! `ShortSideScale(S)` = `short_side_scale`, which computes the scaled size as
//! `new_short = S`, `new_long = floor(long / short * S)` (float64) and calls
//! `torch.nn.functional.interpolate(mode="bilinear", align_corners=False)` (no
//! antialiasing), then torchvision's `CenterCropVideo(S)` with offsets
//! `int(round((scaled - S) / 2))` (Python's round: ties to even).
//!
//! Bilinear with `align_corners=False` and an explicit output size, as PyTorch's CPU
//! kernel computes it in float32: `scale = in / out`,
//! `src = max(scale * (dst + 0.5) - 0.5, 0)`, `i0 = floor(src)`,
//! `i1 = min(i0 + 1, in - 1)`, `w1 = src - i0`, `w0 = 1 - w1`, and
//! `out = wh0 * (ww0 * p00 + ww1 * p01) + wh1 * (ww0 * p10 + ww1 * p11)`.
//! Only the pixels inside the crop window are computed.

/// Where the crop window lies in the scaled image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ScaleCrop {
    pub scaled_height: usize,
    pub scaled_width: usize,
    pub top: usize,
    pub left: usize,
    pub size: usize,
}

impl ScaleCrop {
    /// Geometry for an image of `height` x `width` (both > 0) scaled so its short side is
    /// `size`, then centre-cropped to `size` x `size`.
    pub fn new(height: usize, width: usize, size: usize) -> Self {
        let scaled_long = |long: usize, short: usize| ((long as f64 / short as f64) * size as f64).floor() as usize;
        let (scaled_height, scaled_width) =
            if width < height { (scaled_long(height, width), size) } else { (size, scaled_long(width, height)) };
        ScaleCrop {
            scaled_height,
            scaled_width,
            top: centre_offset(scaled_height, size),
            left: centre_offset(scaled_width, size),
            size,
        }
    }
}

/// `int(round((len - size) / 2.0))` with Python's round-half-to-even.
fn centre_offset(len: usize, size: usize) -> usize {
    let diff = len - size;
    let half = diff / 2;
    if diff % 2 == 1 && half % 2 == 1 {
        half + 1 // x.5 with odd x rounds up to the even neighbour
    } else {
        half
    }
}

/// One output coordinate's two source taps and weights.
#[derive(Debug, Clone, Copy)]
struct Tap {
    i0: usize,
    i1: usize,
    w0: f32,
    w1: f32,
}

fn axis_taps(in_len: usize, out_len: usize, offset: usize, count: usize) -> Vec<Tap> {
    let scale = in_len as f32 / out_len as f32;
    (offset..offset + count)
        .map(|dst| {
            let src = (scale * (dst as f32 + 0.5) - 0.5).max(0.0);
            let i0 = (src as usize).min(in_len - 1);
            let i1 = if i0 < in_len - 1 { i0 + 1 } else { i0 };
            let w1 = src - i0 as f32;
            Tap { i0, i1, w0: 1.0 - w1, w1 }
        })
        .collect()
}

/// Scales and crops an interleaved RGB image (`height * width * 3` bytes) and returns the
/// crop as interleaved RGB float32 values on the 0..255 scale, `[size, size, 3]`.
pub fn scale_and_crop(rgb: &[u8], height: usize, width: usize, geometry: &ScaleCrop) -> Vec<f32> {
    debug_assert_eq!(rgb.len(), height * width * 3);
    let rows = axis_taps(height, geometry.scaled_height, geometry.top, geometry.size);
    let cols = axis_taps(width, geometry.scaled_width, geometry.left, geometry.size);
    let pixel = |y: usize, x: usize, c: usize| rgb[(y * width + x) * 3 + c] as f32;
    let mut out = Vec::with_capacity(geometry.size * geometry.size * 3);
    for r in &rows {
        for q in &cols {
            for c in 0..3 {
                let top = q.w0 * pixel(r.i0, q.i0, c) + q.w1 * pixel(r.i0, q.i1, c);
                let bottom = q.w0 * pixel(r.i1, q.i0, c) + q.w1 * pixel(r.i1, q.i1, c);
                out.push(r.w0 * top + r.w1 * bottom);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn geometry_matches_short_side_scale_and_centre_crop() {
        // 1280x720 -> 398x224, crop at x = 87
        assert_eq!(
            ScaleCrop::new(720, 1280, 224),
            ScaleCrop { scaled_height: 224, scaled_width: 398, top: 0, left: 87, size: 224 }
        );
        // 300 wide x 500 high -> 224x373; (373 - 224) / 2 = 74.5 rounds to 74 (even)
        assert_eq!(ScaleCrop::new(500, 300, 224).top, 74);
        // (227 - 224) / 2 = 1.5 rounds to 2
        assert_eq!(centre_offset(227, 224), 2);
        assert_eq!(centre_offset(225, 224), 0);
        assert_eq!(ScaleCrop::new(224, 224, 224).left, 0);
    }

    #[test]
    fn identity_size_copies_pixels_and_constant_images_stay_constant() {
        let rgb: Vec<u8> = (0..4 * 4 * 3).map(|v| v as u8).collect();
        let g = ScaleCrop::new(4, 4, 4);
        let out = scale_and_crop(&rgb, 4, 4, &g);
        assert!(out.iter().zip(&rgb).all(|(a, b)| *a == *b as f32));
        let flat = vec![77u8; 7 * 13 * 3];
        let out = scale_and_crop(&flat, 7, 13, &ScaleCrop::new(7, 13, 5));
        assert!(out.iter().all(|v| (*v - 77.0).abs() < 1e-4));
    }

    #[test]
    fn downscale_by_two_averages_pixel_pairs() {
        // 1 row x 4 columns, one channel pattern repeated: halving averages pairs.
        let rgb = [0u8, 0, 0, 10, 10, 10, 20, 20, 20, 30, 30, 30];
        let taps = axis_taps(4, 2, 0, 2);
        assert_eq!((taps[0].i0, taps[0].i1), (0, 1));
        let g = ScaleCrop { scaled_height: 1, scaled_width: 2, top: 0, left: 0, size: 1 };
        let out = scale_and_crop(&rgb, 1, 4, &g);
        assert_eq!(out, [5.0, 5.0, 5.0]);
    }
}
