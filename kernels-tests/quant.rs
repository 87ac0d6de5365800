//! The q8_0 / q4_0 quantiser against ggml's: the blocks gguf-py's port of
//! `quantize_row_q8_0_ref` / `quantize_row_q4_0_ref` makes of a small random matrix
//! (fixtures/quant, made by tools/fixtures_quant/generate.py), byte for byte; and the GPU
//! layout holding the same values ggml's blocks decode to.

use half::f16;
use ragdrive::gpu::texture::texture_bytes;
use ragdrive::gpu::{Recorder, WeightFormat, WeightStorage};
use ragdrive::kernels::matmul::linear_with;
use ragdrive::kernels::quant::{block_value, dequantize_rows, ggml_blocks, pack_rows, quant_bytes, BLOCK};
use ragdrive::kernels::{Matrix, Rows};
use safetensors::SafeTensors;

use crate::common::*;

const QUANTISED: [WeightFormat; 2] = [WeightFormat::Q8_0, WeightFormat::Q4_0];

/// (shape, bytes) of tensor `name` in the fixture.
fn tensor(file: &[u8], name: &str) -> (Vec<usize>, Vec<u8>) {
    let st = SafeTensors::deserialize(file).unwrap();
    let t = st.tensor(name).unwrap();
    (t.shape().to_vec(), t.data().to_vec())
}

fn fixture_matrix(file: &[u8]) -> (Vec<f32>, usize, usize) {
    let (shape, bytes) = tensor(file, "x");
    let x = bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
    (x, shape[0], shape[1])
}

#[test]
fn blocks_are_byte_identical_to_ggml() {
    let file = std::fs::read(fixture("quant/blocks.safetensors")).unwrap();
    let (x, rows, cols) = fixture_matrix(&file);
    for format in QUANTISED {
        let (shape, want) = tensor(&file, format.variant_name());
        let row_bytes = cols / BLOCK * (2 + quant_bytes(format));
        assert_eq!(shape, [rows, row_bytes]);
        for r in 0..rows {
            let got = ggml_blocks(format, &x[r * cols..(r + 1) * cols]).unwrap();
            let want = &want[r * row_bytes..(r + 1) * row_bytes];
            for (b, (g, w)) in got.chunks(2 + quant_bytes(format)).zip(want.chunks(2 + quant_bytes(format))).enumerate()
            {
                assert_eq!(g[..2], w[..2], "{format:?} row {r} block {b}: d bits");
                assert_eq!(g[2..], w[2..], "{format:?} row {r} block {b}: quants");
            }
        }
    }
}

/// The GPU layout holds exactly what ggml's blocks decode to (ggml's `dequantize_row_q*_0`).
#[test]
fn packed_rows_decode_to_ggml_values() {
    let file = std::fs::read(fixture("quant/blocks.safetensors")).unwrap();
    let (x, rows, cols) = fixture_matrix(&file);
    for format in QUANTISED {
        let (_, blocks) = tensor(&file, format.variant_name());
        let block_bytes = 2 + quant_bytes(format);
        let want: Vec<f32> = blocks
            .chunks(block_bytes)
            .flat_map(|b| {
                let d = f16::from_le_bytes([b[0], b[1]]);
                (0..BLOCK).map(move |j| block_value(format, d, &b[2..], j))
            })
            .collect();
        let got = dequantize_rows(format, &pack_rows(format, &x, rows, cols, 0).unwrap(), rows, cols);
        assert_eq!(got, want, "{format:?}");
    }
}

/// Quantised weights against the unquantised f32 weights, through the GPU: the error is the
/// quantisation's. Per weight it is at most half a step (amax / 254 for q8_0, amax / 16 for
/// q4_0 with the top code clipped); over K = 1024 uniform weights and inputs it averages
/// out to well under 1% (q8_0) and 10% (q4_0) of max |y|, the bounds stated here.
#[test]
fn quantised_against_f32_weights() {
    let (m, n, k) = (3, 64, 1024);
    let mut rng = Rng::new(60);
    let x = rng.vec(m * k, 1.0);
    let w = rng.vec(n * k, 1.0);
    let want = linear(&x, &w, None, m, n, k);
    let ctx = ctx();
    for (format, rel) in [(WeightFormat::Q8_0, 1e-2), (WeightFormat::Q4_0, 1e-1)] {
        let wm = Matrix::upload(ctx, &w, n, k, format).unwrap();
        let xb = ctx.upload(&x).unwrap();
        let y = ctx.scratch(m * n).unwrap();
        let mut rec = Recorder::new(ctx);
        linear_with(&mut rec, &ctx.policy, Rows::dense(&xb, m, k), &wm, None, Rows::dense(&y, m, n), false).unwrap();
        rec.submit().unwrap();
        assert_close(&format!("{format:?} vs f32 weights"), &ctx.read(&y, 0, m * n).unwrap(), &want, rel);
        // 8.5 / 4.5 bits per weight: rows of K = 1024 need no padding to 4 words, and a
        // texture adds only the rest of its last texture row.
        assert_eq!(wm.stride, format.row_words(k), "{format:?}");
        let words = n * wm.stride;
        let bytes = match wm.storage() {
            WeightStorage::Buffer => (words * 4) as u64,
            WeightStorage::Texture => texture_bytes(words),
        };
        assert_eq!(wm.bytes(), bytes, "{format:?} in {:?}: 8.5 / 4.5 bits per weight", wm.storage());
    }
}
