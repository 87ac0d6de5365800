//! YUV 4:2:0 to RGB as ffmpeg converts a decoded frame for `ffmpeg -i V %05d.png`
//! (docs/video.md#colour-conversion): swscale's unscaled yuv420p -> rgb24 path, whose x86
//! SIMD version works in 16-bit fixed point: luma and chroma are scaled by 8, multiplied
//! by coefficients in 1/8192 units keeping the high 16 bits of each product (`pmulhw`,
//! i.e. floor), summed and saturated to 0..255. Each chroma sample serves its 2x2 luma
//! block (no interpolation). The coefficients are swscale's: limited range unless the
//! stream says full range, the matrix the stream names (BT.601 when it names none).

/// Coefficients of one conversion, in swscale's units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct YuvToRgb {
    y_coeff: i32,
    y_offset: i32,
    v2r: i32,
    u2g: i32,
    v2g: i32,
    u2b: i32,
}

impl YuvToRgb {
    /// The conversion for a stream's VUI `video_full_range_flag` and
    /// `matrix_coefficients` (H.264 table E-5).
    pub fn new(full_range: bool, matrix_coefficients: u8) -> Self {
        // (Kr, Kb) of the matrices swscale knows; others, and "unspecified", are BT.601.
        let (kr, kb) = match matrix_coefficients {
            1 => (0.2126, 0.0722),      // BT.709
            4 => (0.30, 0.11),          // FCC
            7 => (0.212, 0.087),        // SMPTE 240M
            9 | 10 => (0.2627, 0.0593), // BT.2020
            _ => (0.299, 0.114),        // BT.601 (BT.470BG, SMPTE 170M)
        };
        let kg = 1.0 - kr - kb;
        // swscale's inverse table: chroma coefficients in 1/65536, for limited-range chroma
        // (scaled by 255/224), rounded.
        let table = |c: f64| (c * 255.0 / 224.0 * 65536.0).round() as i64;
        let mut crv = table(2.0 * (1.0 - kr));
        let mut cbu = table(2.0 * (1.0 - kb));
        let mut cgu = -table(2.0 * kb * (1.0 - kb) / kg);
        let mut cgv = -table(2.0 * kr * (1.0 - kr) / kg);
        let (cy, oy) = if full_range {
            for c in [&mut crv, &mut cbu, &mut cgu, &mut cgv] {
                *c = *c * 224 / 255;
            }
            (1i64 << 16, 0i64)
        } else {
            ((1i64 << 16) * 255 / 219, 16i64 << 16)
        };
        // roundToInt16(x * 8192) of 16.16 values: (x * 8192 + 0x8000) >> 16.
        let q = |x: i64| ((x * 8192 + 0x8000) >> 16) as i32;
        YuvToRgb {
            y_coeff: q(cy),
            y_offset: ((oy * 8 + 0x8000) >> 16) as i32,
            v2r: q(crv),
            u2g: q(cgu),
            v2g: q(cgv),
            u2b: q(cbu),
        }
    }

    /// Converts one frame: planes with their row strides, `width x height` pixels, into
    /// `height * width * 3` interleaved RGB bytes.
    pub fn convert(&self, planes: [&[u8]; 3], strides: [usize; 3], width: usize, height: usize) -> Vec<u8> {
        let [y_plane, u_plane, v_plane] = planes;
        let mut out = Vec::with_capacity(width * height * 3);
        let high = |a: i32, b: i32| (a * b) >> 16;
        for row in 0..height {
            let y_row = &y_plane[row * strides[0]..][..width];
            let u_row = &u_plane[row / 2 * strides[1]..];
            let v_row = &v_plane[row / 2 * strides[2]..];
            for (x, &luma) in y_row.iter().enumerate() {
                let y = high(luma as i32 * 8 - self.y_offset, self.y_coeff);
                let u = u_row[x / 2] as i32 * 8 - 1024;
                let v = v_row[x / 2] as i32 * 8 - 1024;
                let r = y + high(v, self.v2r);
                let g = y + high(u, self.u2g) + high(v, self.v2g);
                let b = y + high(u, self.u2b);
                out.extend([r, g, b].map(|c| c.clamp(0, 255) as u8));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coefficients_are_swscales() {
        // libswscale's ff_yuv2rgb_coeffs for BT.601 and BT.709 (1/65536 units) after
        // roundToInt16(c * 8192), and its luma scale 255/219.
        let bt601 = YuvToRgb::new(false, 2);
        assert_eq!(
            [bt601.y_coeff, bt601.y_offset, bt601.v2r, bt601.u2g, bt601.v2g, bt601.u2b],
            [9539, 128, 13075, -3209, -6660, 16525]
        );
        let q = |c: i64| ((c * 8192 + 0x8000) >> 16) as i32;
        let bt709 = YuvToRgb::new(false, 1);
        assert_eq!([bt709.v2r, bt709.u2g, bt709.v2g, bt709.u2b], [q(117489), q(-13975), q(-34925), q(138438)]);
        let full = YuvToRgb::new(true, 6);
        assert_eq!([full.y_coeff, full.y_offset], [8192, 0]);
    }

    #[test]
    fn black_white_and_grey_map_to_their_rgb() {
        let c = YuvToRgb::new(false, 2);
        let rgb = c.convert([&[16, 235, 126, 0], &[128, 128], &[128, 128]], [4, 2, 2], 4, 1);
        assert_eq!(rgb, [0, 0, 0, 255, 255, 255, 128, 128, 128, 0, 0, 0]);
    }
}
