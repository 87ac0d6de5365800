use ragdrive::gpu::Recorder;
use ragdrive::kernels::norm::{layer_norm, rms_norm, softmax};
use ragdrive::kernels::Rows;

use crate::common::*;

const SHAPES: [(usize, usize); 5] = [(1, 1), (3, 7), (2, 63), (5, 65), (3, 4096)];

#[test]
fn rms_norm_matches_reference() {
    let ctx = ctx();
    let mut rng = Rng::new(20);
    for (rows, width) in SHAPES {
        let stride = width + 3;
        let x = rng.vec(rows * stride, 3.0);
        let g = rng.vec(width, 1.0);
        let (xb, gb) = (ctx.upload(&x).unwrap(), ctx.upload(&g).unwrap());
        let out = ctx.scratch(rows * width).unwrap();
        let mut rec = Recorder::new(ctx);
        rms_norm(&mut rec, Rows { buf: &xb, offset: 1, rows, stride }, width, &gb, 1e-6, &out).unwrap();
        rec.submit().unwrap();
        let mut want = Vec::new();
        for r in 0..rows {
            let row = &x[1 + r * stride..1 + r * stride + width];
            let ms = row.iter().map(|v| (*v as f64).powi(2)).sum::<f64>() / width as f64;
            let inv = 1.0 / (ms + 1e-6).sqrt();
            want.extend(row.iter().zip(&g).map(|(v, g)| (*v as f64 * inv * *g as f64) as f32));
        }
        assert_close(&format!("rms_norm {rows}x{width}"), &ctx.read(&out, 0, rows * width).unwrap(), &want, 1e-5);
    }
}

#[test]
fn layer_norm_matches_reference() {
    let ctx = ctx();
    let mut rng = Rng::new(21);
    for (rows, width) in SHAPES {
        let x: Vec<f32> = rng.vec(rows * width, 3.0).iter().map(|v| v + 10.0).collect(); // offset mean
        let g = rng.vec(width, 1.0);
        let b = rng.vec(width, 1.0);
        let (xb, gb, bb) = (ctx.upload(&x).unwrap(), ctx.upload(&g).unwrap(), ctx.upload(&b).unwrap());
        let out = ctx.scratch(rows * width).unwrap();
        let mut rec = Recorder::new(ctx);
        layer_norm(&mut rec, Rows::dense(&xb, rows, width), width, &gb, &bb, 1e-5, &out).unwrap();
        rec.submit().unwrap();
        let mut want = Vec::new();
        for r in 0..rows {
            let row = &x[r * width..(r + 1) * width];
            let mean = row.iter().map(|v| *v as f64).sum::<f64>() / width as f64;
            let var = row.iter().map(|v| (*v as f64 - mean).powi(2)).sum::<f64>() / width as f64;
            let inv = 1.0 / (var + 1e-5).sqrt();
            want.extend((0..width).map(|c| ((row[c] as f64 - mean) * inv * g[c] as f64 + b[c] as f64) as f32));
        }
        assert_close(&format!("layer_norm {rows}x{width}"), &ctx.read(&out, 0, rows * width).unwrap(), &want, 1e-5);
    }
}

#[test]
fn softmax_matches_reference() {
    let ctx = ctx();
    let mut rng = Rng::new(22);
    for (rows, width) in SHAPES.iter().copied().chain([(2, 32000)]) {
        let x = rng.vec(rows * width, 20.0);
        let xb = ctx.upload(&x).unwrap();
        let out = ctx.scratch(rows * width).unwrap();
        let mut rec = Recorder::new(ctx);
        softmax(&mut rec, Rows::dense(&xb, rows, width), width, 0.5, &out).unwrap();
        rec.submit().unwrap();
        let mut want = Vec::new();
        for r in 0..rows {
            let row = &x[r * width..(r + 1) * width];
            let m = row.iter().fold(f64::MIN, |m, v| m.max(*v as f64 * 0.5));
            let s: f64 = row.iter().map(|v| (*v as f64 * 0.5 - m).exp()).sum();
            want.extend(row.iter().map(|v| ((*v as f64 * 0.5 - m).exp() / s) as f32));
        }
        assert_close(&format!("softmax {rows}x{width}"), &ctx.read(&out, 0, rows * width).unwrap(), &want, 1e-5);
    }
}
