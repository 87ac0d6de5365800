//! Training kernels (strided gemm, GELU gradient, column sums, L2 normalisation and its
//! gradient, triplet margin loss, Adam) against plain-Rust f64 references.

use ragdrive::gpu::Recorder;
use ragdrive::kernels::l2norm::{l2_normalize, l2_normalize_backward, NORMALIZE_EPS};
use ragdrive::kernels::train::adam::{adam_step, Adam, AdamBuffers};
use ragdrive::kernels::train::column_sums::column_sums;
use ragdrive::kernels::train::gelu_grad::gelu_backward;
use ragdrive::kernels::train::gemm::{gemm, MatView};
use ragdrive::kernels::train::triplet::{triplet_margin, DISTANCE_EPS};
use ragdrive::kernels::{Rows, Span};

use crate::common::*;

/// c [m, n] = a(i, t) b(t, j) in f64, with the same strided addressing as the kernel.
fn gemm_ref(
    m: usize,
    n: usize,
    k: usize,
    a: &[f32],
    (ao, ar, ac): (usize, usize, usize),
    b: &[f32],
    (bo, br, bc): (usize, usize, usize),
) -> Vec<f32> {
    let mut c = vec![0.0f32; m * n];
    for i in 0..m {
        for j in 0..n {
            let s: f64 = (0..k).map(|t| a[ao + i * ar + t * ac] as f64 * b[bo + t * br + j * bc] as f64).sum();
            c[i * n + j] = s as f32;
        }
    }
    c
}

#[test]
fn gemm_matches_reference_for_plain_and_transposed_operands() {
    let ctx = ctx();
    let mut rng = Rng::new(50);
    for (m, n, k) in [(1, 1, 1), (5, 7, 3), (33, 65, 17), (70, 31, 129), (4, 130, 1)] {
        for (transpose_a, transpose_b) in [(false, false), (true, false), (false, true)] {
            // Row-major storage with padded strides and a leading offset.
            let (a_rows, a_cols) = if transpose_a { (k, m) } else { (m, k) };
            let (b_rows, b_cols) = if transpose_b { (n, k) } else { (k, n) };
            let (a_stride, b_stride) = (a_cols + 2, b_cols + 1);
            let a = rng.vec(3 + a_rows * a_stride, 1.0);
            let b = rng.vec(1 + b_rows * b_stride, 1.0);
            let (ab, bb) = (ctx.upload(&a).unwrap(), ctx.upload(&b).unwrap());
            let av =
                if transpose_a { MatView::transposed(&ab, 3, a_stride) } else { MatView::row_major(&ab, 3, a_stride) };
            let bv =
                if transpose_b { MatView::transposed(&bb, 1, b_stride) } else { MatView::row_major(&bb, 1, b_stride) };
            let c_stride = n + 3;
            let c = ctx.zeros(2 + m * c_stride).unwrap();
            let mut rec = Recorder::new(ctx);
            gemm(&mut rec, m, n, k, av, bv, Rows { buf: &c, offset: 2, rows: m, stride: c_stride }).unwrap();
            rec.submit().unwrap();
            let got = ctx.read::<f32>(&c, 0, c.len).unwrap();
            let got: Vec<f32> = (0..m).flat_map(|i| got[2 + i * c_stride..2 + i * c_stride + n].to_vec()).collect();
            let want = gemm_ref(m, n, k, &a, (3, av.row, av.col), &b, (1, bv.row, bv.col));
            assert_close(&format!("gemm {m}x{n}x{k} ta={transpose_a} tb={transpose_b}"), &got, &want, 1e-5);
        }
    }
}

#[test]
fn gemm_rejects_views_past_the_buffer() {
    let ctx = ctx();
    let a = ctx.zeros(6).unwrap();
    let c = ctx.zeros(4).unwrap();
    let mut rec = Recorder::new(ctx);
    let err =
        gemm(&mut rec, 2, 2, 4, MatView::row_major(&a, 0, 4), MatView::row_major(&a, 0, 2), Rows::dense(&c, 2, 2))
            .unwrap_err();
    assert!(err.to_string().contains("left operand"), "{err}");
}

#[test]
fn gelu_backward_matches_erf_derivative() {
    let ctx = ctx();
    let mut rng = Rng::new(51);
    for n in [1, 255, 257, 70_000] {
        let x = rng.vec(n + 1, 6.0);
        let dy = rng.vec(n + 2, 2.0);
        let (xb, db) = (ctx.upload(&x).unwrap(), ctx.upload(&dy).unwrap());
        let out = ctx.zeros(n).unwrap();
        let mut rec = Recorder::new(ctx);
        gelu_backward(&mut rec, n, Span::at(&xb, 1), Span::at(&db, 2), Span::of(&out)).unwrap();
        rec.submit().unwrap();
        let want: Vec<f32> = (0..n)
            .map(|i| {
                let v = x[i + 1] as f64;
                let cdf = 0.5 * (1.0 + erf(v / std::f64::consts::SQRT_2));
                let pdf = (-0.5 * v * v).exp() / (2.0 * std::f64::consts::PI).sqrt();
                (dy[i + 2] as f64 * (cdf + v * pdf)) as f32
            })
            .collect();
        assert_close(&format!("gelu_backward n={n}"), &ctx.read(&out, 0, n).unwrap(), &want, 1e-6);
    }
}

#[test]
fn column_sums_match_reference() {
    let ctx = ctx();
    let mut rng = Rng::new(52);
    for (rows, width) in [(1, 1), (7, 65), (300, 33), (3, 5000)] {
        let a = rng.vec(rows * width, 1.0);
        let b = rng.vec(rows * width, 1.0);
        let (abuf, bbuf) = (ctx.upload(&a).unwrap(), ctx.upload(&b).unwrap());
        let (plain, product) = (ctx.zeros(width).unwrap(), ctx.zeros(width).unwrap());
        let mut rec = Recorder::new(ctx);
        column_sums(&mut rec, &abuf, None, rows, width, &plain).unwrap();
        column_sums(&mut rec, &abuf, Some(&bbuf), rows, width, &product).unwrap();
        rec.submit().unwrap();
        let want_plain: Vec<f32> =
            (0..width).map(|c| (0..rows).map(|r| a[r * width + c] as f64).sum::<f64>() as f32).collect();
        let want_product: Vec<f32> = (0..width)
            .map(|c| (0..rows).map(|r| a[r * width + c] as f64 * b[r * width + c] as f64).sum::<f64>() as f32)
            .collect();
        assert_close(&format!("column sums {rows}x{width}"), &ctx.read(&plain, 0, width).unwrap(), &want_plain, 1e-5);
        assert_close(
            &format!("column product sums {rows}x{width}"),
            &ctx.read(&product, 0, width).unwrap(),
            &want_product,
            1e-5,
        );
    }
}

#[test]
fn l2_normalize_and_its_gradient_match_reference() {
    let ctx = ctx();
    let mut rng = Rng::new(53);
    for (rows, width) in [(1, 1), (4, 12), (3, 65), (2, 1000)] {
        let mut x = rng.vec(rows * width, 3.0);
        // The last row is zero: the eps branch of F.normalize (out 0, gradient dy / eps).
        x[(rows - 1) * width..].fill(0.0);
        let dy = rng.vec(rows * width, 1.0);
        let (xb, db) = (ctx.upload(&x).unwrap(), ctx.upload(&dy).unwrap());
        let (y, dx) = (ctx.zeros(rows * width).unwrap(), ctx.zeros(rows * width).unwrap());
        let mut rec = Recorder::new(ctx);
        l2_normalize(&mut rec, &xb, rows, width, &y).unwrap();
        l2_normalize_backward(&mut rec, &xb, &db, rows, width, &dx).unwrap();
        rec.submit().unwrap();
        let eps = NORMALIZE_EPS as f64;
        let (mut want_y, mut want_dx) = (Vec::new(), Vec::new());
        for r in 0..rows {
            let row: Vec<f64> = x[r * width..(r + 1) * width].iter().map(|&v| v as f64).collect();
            let g: Vec<f64> = dy[r * width..(r + 1) * width].iter().map(|&v| v as f64).collect();
            let norm = row.iter().map(|v| v * v).sum::<f64>().sqrt();
            let denom = norm.max(eps);
            want_y.extend(row.iter().map(|v| (v / denom) as f32));
            if norm > eps {
                let u_dot: f64 = row.iter().zip(&g).map(|(v, g)| v / norm * g).sum();
                want_dx.extend(row.iter().zip(&g).map(|(v, g)| ((g - v / norm * u_dot) / norm) as f32));
            } else {
                want_dx.extend(g.iter().map(|g| (g / eps) as f32));
            }
        }
        let live = (rows - 1) * width;
        assert_close(&format!("l2_normalize {rows}x{width}"), &ctx.read(&y, 0, rows * width).unwrap(), &want_y, 1e-6);
        let got_dx = ctx.read(&dx, 0, rows * width).unwrap();
        assert_close(&format!("l2_normalize_backward {rows}x{width}"), &got_dx[..live], &want_dx[..live], 1e-5);
        assert_close(&format!("l2_normalize_backward zero row {width}"), &got_dx[live..], &want_dx[live..], 1e-6);
    }
}

#[test]
fn triplet_margin_matches_reference() {
    let ctx = ctx();
    let mut rng = Rng::new(54);
    let (mut active, mut inactive) = (0, 0);
    for (triplets, width, margin) in [(1, 1, 1.0f32), (9, 12, 1.0), (5, 200, 0.5), (3, 7, 0.0)] {
        let e = rng.vec(3 * triplets * width, 1.0);
        let eb = ctx.upload(&e).unwrap();
        let (loss, grad) = (ctx.zeros(triplets).unwrap(), ctx.zeros(3 * triplets * width).unwrap());
        let scale = 1.0 / triplets as f32;
        let mut rec = Recorder::new(ctx);
        triplet_margin(&mut rec, &eb, triplets, width, margin, &loss, &grad).unwrap();
        rec.submit().unwrap();
        let (mut want_loss, mut want_grad) = (vec![0.0f32; triplets], vec![0.0f32; e.len()]);
        let at = |block: usize, i: usize, c: usize| (block * triplets + i) * width + c;
        for i in 0..triplets {
            let diff = |block: usize| -> Vec<f64> {
                (0..width).map(|c| e[at(0, i, c)] as f64 - e[at(block, i, c)] as f64 + DISTANCE_EPS as f64).collect()
            };
            let (dp, dn) = (diff(1), diff(2));
            let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
            let (np, nn) = (norm(&dp), norm(&dn));
            let hinge = np - nn + margin as f64;
            want_loss[i] = hinge.max(0.0) as f32;
            if hinge > 0.0 {
                active += 1;
                for c in 0..width {
                    let (gp, gn) = (dp[c] / np * scale as f64, dn[c] / nn * scale as f64);
                    want_grad[at(0, i, c)] = (gp - gn) as f32;
                    want_grad[at(1, i, c)] = -gp as f32;
                    want_grad[at(2, i, c)] = gn as f32;
                }
            } else {
                inactive += 1;
            }
        }
        assert_close(
            &format!("triplet loss {triplets}x{width}"),
            &ctx.read(&loss, 0, triplets).unwrap(),
            &want_loss,
            1e-5,
        );
        assert_close(
            &format!("triplet grad {triplets}x{width}"),
            &ctx.read(&grad, 0, e.len()).unwrap(),
            &want_grad,
            1e-5,
        );
    }
    assert!(
        active > 0 && inactive > 0,
        "both branches of the hinge are exercised ({active} active, {inactive} inactive)"
    );
}

#[test]
fn adam_matches_pytorch_formula_over_three_steps() {
    let ctx = ctx();
    let mut rng = Rng::new(55);
    let adam = Adam { lr: 3e-3, ..Adam::default() };
    for n in [1, 300, 70_000] {
        let mut want_p: Vec<f64> = rng.vec(n, 1.0).iter().map(|&v| v as f64).collect();
        let p = ctx.upload(&want_p.iter().map(|&v| v as f32).collect::<Vec<_>>()).unwrap();
        let (m, v, g) = (ctx.zeros(n).unwrap(), ctx.zeros(n).unwrap(), ctx.zeros(n).unwrap());
        let (mut want_m, mut want_v) = (vec![0.0f64; n], vec![0.0f64; n]);
        for t in 1..=3u64 {
            let grad = rng.vec(n, 0.1);
            ctx.write(&g, 0, &grad).unwrap();
            let mut rec = Recorder::new(ctx);
            adam_step(&mut rec, &adam, t, n, AdamBuffers { param: &p, grad: &g, m: &m, v: &v }).unwrap();
            rec.submit().unwrap();
            let (bc1, bc2) = (1.0 - adam.beta1.powi(t as i32), 1.0 - adam.beta2.powi(t as i32));
            for i in 0..n {
                let gi = grad[i] as f64;
                want_m[i] = adam.beta1 * want_m[i] + (1.0 - adam.beta1) * gi;
                want_v[i] = adam.beta2 * want_v[i] + (1.0 - adam.beta2) * gi * gi;
                want_p[i] -= adam.lr / bc1 * want_m[i] / (want_v[i].sqrt() / bc2.sqrt() + adam.eps);
            }
            let as_f32 = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<_>>();
            assert_close(&format!("adam m n={n} t={t}"), &ctx.read(&m, 0, n).unwrap(), &as_f32(&want_m), 1e-6);
            assert_close(&format!("adam v n={n} t={t}"), &ctx.read(&v, 0, n).unwrap(), &as_f32(&want_v), 1e-5);
            assert_close(&format!("adam param n={n} t={t}"), &ctx.read(&p, 0, n).unwrap(), &as_f32(&want_p), 1e-6);
        }
    }
}
