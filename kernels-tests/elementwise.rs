use ragdrive::gpu::Recorder;
use ragdrive::kernels::elementwise::{add, add_broadcast_inplace, add_inplace, scale, silu_mul, unary};
use ragdrive::kernels::{Activation, Span};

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

#[test]
fn binary_ops_match_reference() {
    let ctx = ctx();
    let mut rng = Rng::new(11);
    for n in SIZES {
        let a = rng.vec(n + 2, 4.0);
        let b = rng.vec(n, 4.0);
        let (ab, bb) = (ctx.upload(&a).unwrap(), ctx.upload(&b).unwrap());
        let out = ctx.scratch(n).unwrap();
        // views with offsets: a[2..]
        run(|r| silu_mul(r, n, Span::at(&ab, 2), Span::of(&bb), Span::of(&out)).unwrap());
        let want: Vec<f32> = (0..n)
            .map(|i| {
                let g = a[i + 2] as f64;
                (g / (1.0 + (-g).exp()) * b[i] as f64) as f32
            })
            .collect();
        assert_close(&format!("silu_mul n={n}"), &ctx.read(&out, 0, n).unwrap(), &want, 1e-6);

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
