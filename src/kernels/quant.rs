//! ggml's q8_0 and q4_0 block quantisers (`quantize_row_q8_0_ref` / `quantize_row_q4_0_ref`
//! in ggml-quants.c, reproduced bit for bit) and the GPU layout the `weights_q*.wgsl`
//! loaders read: per row, the blocks' quants in ggml's byte order, then their f16 scales
//! two per word (docs/kernels.md). A row whose length is not a multiple of 32 is
//! zero-padded to whole blocks; zero is exact in both formats.

use anyhow::{bail, Result};
use half::f16;

use crate::gpu::WeightFormat;

/// Values per block (ggml's QK8_0 = QK4_0 = 32).
pub const BLOCK: usize = 32;

/// Bytes of quants per block: 32 i8 for q8_0, 32 nibbles for q4_0.
pub const fn quant_bytes(format: WeightFormat) -> usize {
    match format {
        WeightFormat::Q4_0 => BLOCK / 2,
        _ => BLOCK,
    }
}

/// Quantises one block of 32 values into `qs` (ggml's byte order) and returns the scale
/// `d`, exactly as ggml's reference quantisers do: q8_0 `d = amax / 127`,
/// `q = round(x / d)`; q4_0 `d = max / -8` (`max` the first value of largest magnitude),
/// `q = min(15, trunc(x / d + 8.5))`, value j in the low nibble and j + 16 in the high
/// nibble of byte j. The quants use the f32 `d`; the stored scale is `d` rounded to f16.
/// An all-zero block gets `d = 0` (q4_0: -0.0, from `0 / -8`, as in ggml) and zero quants
/// (q4_0: 8, its zero).
pub fn quantize_block(format: WeightFormat, x: &[f32; BLOCK], qs: &mut [u8]) -> f16 {
    match format {
        WeightFormat::Q8_0 => {
            let amax = x.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            let d = amax / 127.0;
            let id = if d != 0.0 { 1.0 / d } else { 0.0 };
            for (q, v) in qs.iter_mut().zip(x) {
                *q = (v * id).round() as i8 as u8;
            }
            f16::from_f32(d)
        }
        WeightFormat::Q4_0 => {
            let (mut amax, mut max) = (0.0f32, 0.0f32);
            for &v in x {
                if amax < v.abs() {
                    amax = v.abs();
                    max = v;
                }
            }
            let d = max / -8.0;
            let id = if d != 0.0 { 1.0 / d } else { 0.0 };
            let nibble = |v: f32| ((v * id + 8.5) as i8).min(15) as u8;
            for (j, q) in qs.iter_mut().enumerate().take(BLOCK / 2) {
                *q = nibble(x[j]) | (nibble(x[j + BLOCK / 2]) << 4);
            }
            f16::from_f32(d)
        }
        WeightFormat::F32 | WeightFormat::F16 => unreachable!("quantize_block takes a quantised format"),
    }
}

/// Value j of a block from its scale and quants (ggml's `dequantize_row_q*_0`).
pub fn block_value(format: WeightFormat, d: f16, qs: &[u8], j: usize) -> f32 {
    let q = match format {
        WeightFormat::Q8_0 => qs[j] as i8 as i32,
        _ if j < BLOCK / 2 => (qs[j] & 15) as i32 - 8,
        _ => (qs[j - BLOCK / 2] >> 4) as i32 - 8,
    };
    q as f32 * d.to_f32()
}

/// One row quantised as ggml stores it: per block the f16 scale (little-endian), then the
/// quants (34 bytes a block for q8_0, 18 for q4_0). Fails on a non-finite value or a scale
/// that overflows f16, naming the column.
pub fn ggml_blocks(format: WeightFormat, row: &[f32]) -> Result<Vec<u8>> {
    let qb = quant_bytes(format);
    let mut out = Vec::with_capacity(row.len().div_ceil(BLOCK) * (2 + qb));
    let mut qs = vec![0u8; qb];
    for (b, block) in padded_blocks(row).enumerate() {
        let d = checked_block(format, &block?, &mut qs).map_err(|e| e.context(format!("block {b}")))?;
        out.extend_from_slice(&d.to_le_bytes());
        out.extend_from_slice(&qs);
    }
    Ok(out)
}

/// The row's blocks of 32 values, the last zero-padded; a non-finite value is an error.
fn padded_blocks(row: &[f32]) -> impl Iterator<Item = Result<[f32; BLOCK]>> + '_ {
    row.chunks(BLOCK).enumerate().map(|(b, chunk)| {
        let mut block = [0.0f32; BLOCK];
        block[..chunk.len()].copy_from_slice(chunk);
        if let Some(j) = chunk.iter().position(|v| !v.is_finite()) {
            bail!("value {} at column {} is not finite", chunk[j], b * BLOCK + j);
        }
        Ok(block)
    })
}

/// [`quantize_block`], failing where the scale overflows f16 (|x| beyond 65504 * 127 for
/// q8_0, 65504 * 8 for q4_0).
fn checked_block(format: WeightFormat, block: &[f32; BLOCK], qs: &mut [u8]) -> Result<f16> {
    let d = quantize_block(format, block, qs);
    if d.is_infinite() {
        let amax = block.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        bail!("its largest magnitude {amax} makes a scale that overflows f16; use --weights f32");
    }
    Ok(d)
}

/// Packs row-major [rows, cols] values in the GPU layout of `format` (q8_0 or q4_0):
/// `format.row_words(cols)` words per row, the quants of its blocks (little-endian bytes in
/// ggml's order), then the f16 scales, block b in the low half of word b / 2 for even b.
/// Errors number the rows from `first_row` (the chunk's place in its matrix).
pub fn pack_rows(format: WeightFormat, data: &[f32], rows: usize, cols: usize, first_row: usize) -> Result<Vec<u32>> {
    let stride = format.row_words(cols);
    let blocks = cols.div_ceil(BLOCK);
    let qb = quant_bytes(format);
    let quant_words = blocks * qb / 4;
    let mut out = vec![0u32; rows * stride];
    let mut qs = vec![0u8; qb];
    for (r, row) in data.chunks_exact(cols).take(rows).enumerate() {
        let words = &mut out[r * stride..(r + 1) * stride];
        for (b, block) in padded_blocks(row).enumerate() {
            let context = || format!("row {}, block {b}", first_row + r);
            let block = block.map_err(|e| e.context(context()))?;
            let d = checked_block(format, &block, &mut qs).map_err(|e| e.context(context()))?;
            for (i, q) in qs.chunks_exact(4).enumerate() {
                words[b * qb / 4 + i] = u32::from_le_bytes([q[0], q[1], q[2], q[3]]);
            }
            words[quant_words + b / 2] |= (d.to_bits() as u32) << (16 * (b % 2));
        }
    }
    Ok(out)
}

/// The [rows, cols] values `words` (from [`pack_rows`]) hold, read back on the CPU: the
/// reference the kernel tests compare the loaders with.
pub fn dequantize_rows(format: WeightFormat, words: &[u32], rows: usize, cols: usize) -> Vec<f32> {
    let stride = format.row_words(cols);
    let qb = quant_bytes(format);
    let quant_words = cols.div_ceil(BLOCK) * qb / 4;
    let mut out = Vec::with_capacity(rows * cols);
    for r in 0..rows {
        let words = &words[r * stride..(r + 1) * stride];
        let bytes: Vec<u8> = words[..quant_words].iter().flat_map(|w| w.to_le_bytes()).collect();
        for c in 0..cols {
            let b = c / BLOCK;
            let d = f16::from_bits((words[quant_words + b / 2] >> (16 * (b % 2))) as u16);
            out.push(block_value(format, d, &bytes[b * qb..(b + 1) * qb], c % BLOCK));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const FORMATS: [WeightFormat; 2] = [WeightFormat::Q8_0, WeightFormat::Q4_0];

    fn values(n: usize) -> Vec<f32> {
        (0..n).map(|i| ((i * 7919 % 263) as f32 / 131.0 - 1.0) * (1.0 + (i % 5) as f32)).collect()
    }

    #[test]
    fn packed_rows_round_trip_within_a_step() {
        for format in FORMATS {
            for cols in [1, 31, 32, 33, 65, 96] {
                let rows = 3;
                let x = values(rows * cols);
                let words = pack_rows(format, &x, rows, cols, 0).unwrap();
                assert_eq!(words.len(), rows * format.row_words(cols));
                let y = dequantize_rows(format, &words, rows, cols);
                for (r, (xr, yr)) in x.chunks(cols).zip(y.chunks(cols)).enumerate() {
                    for (b, (xb, yb)) in xr.chunks(BLOCK).zip(yr.chunks(BLOCK)).enumerate() {
                        let amax = xb.iter().fold(0.0f32, |m, v| m.max(v.abs()));
                        // Half a step of amax / 127 for q8_0; for q4_0 a whole step of
                        // amax / 8, as the code for +8 steps is clipped to 7 (values of
                        // the sign opposite to `max` near amax); plus the f16 rounding of d.
                        let bound = match format {
                            WeightFormat::Q8_0 => amax / 127.0 * 0.5,
                            _ => amax / 8.0,
                        };
                        for (j, (a, b2)) in xb.iter().zip(yb).enumerate() {
                            assert!(
                                (a - b2).abs() <= bound + amax * 2e-3,
                                "{format:?} cols {cols} row {r} block {b} value {j}: {a} -> {b2}"
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn zero_blocks_and_padding_are_exact() {
        for format in FORMATS {
            let words = pack_rows(format, &[0.0; 40], 1, 40, 0).unwrap();
            assert!(dequantize_rows(format, &words, 1, 40).iter().all(|&v| v == 0.0));
            let blocks = ggml_blocks(format, &[0.0; 32]).unwrap();
            // q4_0's d = max / -8 is -0.0 for max = 0, as in ggml.
            let d = if format == WeightFormat::Q8_0 { [0, 0] } else { [0, 0x80] };
            assert_eq!(&blocks[..2], &d, "{format:?}: d = 0");
            let zero_quant = if format == WeightFormat::Q8_0 { 0 } else { 0x88 };
            assert!(blocks[2..].iter().all(|&q| q == zero_quant), "{format:?}: {blocks:?}");
        }
    }

    #[test]
    fn q4_0_takes_the_first_value_of_largest_magnitude_as_max() {
        let mut x = [0.0f32; BLOCK];
        x[3] = -2.0;
        x[20] = 2.0;
        let mut qs = [0u8; 16];
        let d = quantize_block(WeightFormat::Q4_0, &x, &mut qs);
        assert_eq!(d.to_f32(), 0.25, "d = max / -8 with max = x[3] = -2");
        assert_eq!(block_value(WeightFormat::Q4_0, d, &qs, 3), -2.0);
        // 2 / 0.25 = 8 over the zero: q = min(15, 16) = 15, so +2 comes back as 1.75.
        assert_eq!(block_value(WeightFormat::Q4_0, d, &qs, 20), 1.75);
    }

    #[test]
    fn bad_values_name_their_place() {
        let mut x = values(70);
        x[66] = f32::NAN;
        let err = pack_rows(WeightFormat::Q8_0, &x, 1, 70, 5).unwrap_err();
        assert!(format!("{err:#}").contains("row 5, block 2: value NaN at column 66"), "{err:#}");
        let err = ggml_blocks(WeightFormat::Q4_0, &[1e9; 32]).unwrap_err();
        assert!(format!("{err:#}").contains("overflows f16"), "{err:#}");
    }
}
