use ragdrive::gpu::Recorder;
use ragdrive::kernels::elementwise::{add, add_broadcast_inplace, add_inplace, scale, silu_mul_rows, unary};
use ragdrive::kernels::{Activation, Rows, Span};

use crate::common::*;

const SIZES: [usize; 5] = [1, 7, 255, 257, 70_001];

fn run(f: impl FnOnce(&mut Recorder)) {
    let mut rec = Recorder::new(ctx());
    f(&mut rec);
    rec.submit().unwrap();
}

#[test]
fn activations_match_reference() {
    let ctx = ctx();
    let mut rng = Rng::new(10);
    for n in SIZES {
        let mut a = rng.vec(n, 6.0);
        a[0] = -9.0; // deep negative tail
        let ab = ctx.upload(&a).unwrap();
        for (act, f) in [
            (Activation::Gelu, gelu as fn(f32) -> f32),
            (Activation::QuickGelu, |x: f32| (x as f64 / (1.0 + (-1.702 * x as f64).exp())) as f32),
        ] {
            let out = ctx.scratch(n + 3).unwrap();
            run(|r| unary(r, act, n, Span::of(&ab), Span::at(&out, 3)).unwrap());
            let got = ctx.read(&out, 3, n).unwrap();
            let want: Vec<f32> = a.iter().map(|x| f(*x)).collect();
            // erf approximation: absolute error < 1.5e-7 per value times |x|/2.
            assert_close(&format!("{act:?} n={n}"), &got, &want, 1e-6);
        }
    }
}

/// SwiGLU over rows of a stacked [gate | up] projection, with offsets and padded strides in
/// and out, one row to many, widths around the workgroup size.
#[test]
fn silu_mul_rows_matches_reference() {
    let ctx = ctx();
    let mut rng = Rng::new(12);
    for (rows, width, pad_in, pad_out) in
        [(1, 1, 0, 0), (1, 70_001, 0, 0), (3, 7, 2, 0), (5, 255, 0, 3), (17, 257, 5, 1)]
    {
        let (in_stride, out_stride) = (2 * width + pad_in, width + pad_out);
        let gu = rng.vec(3 + rows * in_stride, 6.0);
        let gub = ctx.upload(&gu).unwrap();
        let out = ctx.upload(&vec![-7.0f32; 1 + rows * out_stride]).unwrap();
        let input = Rows { buf: &gub, offset: 3, rows, stride: in_stride };
        run(|r| silu_mul_rows(r, input, width, Rows { buf: &out, offset: 1, rows, stride: out_stride }).unwrap());
        let mut want = vec![-7.0f32; 1 + rows * out_stride];
        for r in 0..rows {
            for c in 0..width {
                let (g, u) = (gu[3 + r * in_stride + c] as f64, gu[3 + r * in_stride + width + c] as f64);
                want[1 + r * out_stride + c] = (g / (1.0 + (-g).exp()) * u) as f32;
            }
        }
        // the padding between output rows stays untouched
        assert_close(&format!("silu_mul {rows}x{width}"), &ctx.read(&out, 0, want.len()).unwrap(), &want, 1e-6);
    }
    let buf = ctx.scratch(16).unwrap();
    let mut rec = Recorder::new(ctx);
    assert!(
        silu_mul_rows(&mut rec, Rows::dense(&buf, 2, 8), 4, Rows::dense(&buf, 3, 4)).is_err(),
        "row counts must agree"
    );
    assert!(
        silu_mul_rows(&mut rec, Rows::dense(&buf, 2, 6), 4, Rows::dense(&buf, 2, 4)).is_err(),
        "a row holds 2 x width"
    );
}

#[test]
fn binary_ops_match_reference() {
    let ctx = ctx();
    let mut rng = Rng::new(11);
    for n in SIZES {
        let a = rng.vec(n + 2, 4.0);
        let b = rng.vec(n, 4.0);
        let (ab, bb) = (ctx.upload(&a).unwrap(), ctx.upload(&b).unwrap());
        let out = ctx.scratch(n).unwrap();
        run(|r| add(r, n, Span::at(&ab, 2), Span::of(&bb), Span::of(&out)).unwrap());
        let want: Vec<f32> = (0..n).map(|i| a[i + 2] + b[i]).collect();
        assert_close(&format!("add n={n}"), &ctx.read(&out, 0, n).unwrap(), &want, 0.0);

        run(|r| scale(r, n, Span::of(&bb), -0.37, Span::of(&out)).unwrap());
        let want: Vec<f32> = b.iter().map(|x| x * -0.37).collect();
        assert_close(&format!("scale n={n}"), &ctx.read(&out, 0, n).unwrap(), &want, 0.0);

        let acc = ctx.upload(&b).unwrap();
        run(|r| add_inplace(r, n, Span::at(&ab, 1), Span::of(&acc)).unwrap());
        let want: Vec<f32> = (0..n).map(|i| b[i] + a[i + 1]).collect();
        assert_close(&format!("add_inplace n={n}"), &ctx.read(&acc, 0, n).unwrap(), &want, 0.0);
    }
}

#[test]
fn broadcast_add() {
    let ctx = ctx();
    let mut rng = Rng::new(12);
    let (rows, width) = (13, 37);
    let base = rng.vec(rows * width, 1.0);
    let row = rng.vec(width, 1.0);
    let out = ctx.upload(&base).unwrap();
    let rb = ctx.upload(&row).unwrap();
    run(|r| add_broadcast_inplace(r, rows * width, width, Span::of(&rb), Span::of(&out)).unwrap());
    let want: Vec<f32> = (0..rows * width).map(|i| base[i] + row[i % width]).collect();
    assert_close("broadcast add", &ctx.read(&out, 0, rows * width).unwrap(), &want, 0.0);
    let mut rec = Recorder::new(ctx);
    assert!(
        add_broadcast_inplace(&mut rec, 10, 3, Span::of(&rb), Span::of(&out)).is_err(),
        "partial rows are an error"
    );
}
