use ragdrive::gpu::WeightFormat;
use ragdrive::kernels::topk::topk;
use ragdrive::kernels::Matrix;

use crate::common::*;

fn normalise(v: &mut [f32], dim: usize) {
    for row in v.chunks_mut(dim) {
        let n = row.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt().max(1e-12);
        row.iter_mut().for_each(|x| *x = (*x as f64 / n) as f32);
    }
}

/// Checks `got` against a float64 brute force over `db` (rows of `dim` values): the same
/// indices in the same order, except where f64 scores are within `tie` of each other (then
/// either order/choice is accepted).
fn check((db, dim): (&[f32], usize), q: &[f32], k: usize, got: &[usize], excluded: &[usize], tie: f64, what: &str) {
    let n = db.len() / dim;
    let mut scored: Vec<(f64, usize)> = (0..n)
        .filter(|i| !excluded.contains(i))
        .map(|i| ((0..dim).map(|c| db[i * dim + c] as f64 * q[c] as f64).sum(), i))
        .collect();
    scored.sort_by(|a, b| b.0.partial_cmp(&a.0).unwrap().then(a.1.cmp(&b.1)));
    let want: Vec<usize> = scored.iter().take(k).map(|s| s.1).collect();
    assert_eq!(got.len(), want.len(), "{what}: number of hits");
    let score_of = |i: usize| scored.iter().find(|s| s.1 == i).map(|s| s.0).unwrap();
    for (r, (g, w)) in got.iter().zip(&want).enumerate() {
        if g != w {
            assert!(
                (score_of(*g) - score_of(*w)).abs() <= tie,
                "{what}: rank {r} got {g} want {w} (scores {} vs {})",
                score_of(*g),
                score_of(*w)
            );
        }
    }
}

#[test]
fn topk_exact_against_f64_brute_force() {
    let ctx = ctx();
    let mut rng = Rng::new(50);
    for n in [1, 7, 1000, 100_003] {
        for dim in [3, 64, 1024] {
            if n * dim > 30_000_000 {
                continue; // 100k x 1024 runs in topk_large
            }
            let mut db = rng.vec(n * dim, 1.0);
            normalise(&mut db, dim);
            let mut q = rng.vec(3 * dim, 1.0);
            normalise(&mut q, dim);
            // The kernel reads rows through every weight loader (the memory stores f32).
            let formats = if n * dim <= 1_000_000 { WeightFormat::ALL } else { &WeightFormat::ALL[..1] };
            for (&format, storage) in
                formats.iter().flat_map(|f| ctx.weight_storages().into_iter().map(move |s| (f, s)))
            {
                let m = Matrix::upload_split(ctx, &db, n, dim, format, storage, ctx.max_binding_bytes()).unwrap();
                let rows = stored(format, &db, n, dim);
                let k = 5.min(n);
                let hits = topk(ctx, &m, &q, k, &[]).unwrap();
                for (qi, h) in hits.iter().enumerate() {
                    let idx: Vec<usize> = h.iter().map(|x| x.index).collect();
                    check(
                        (&rows, dim),
                        &q[qi * dim..(qi + 1) * dim],
                        k,
                        &idx,
                        &[],
                        1e-6,
                        &format!("topk n={n} d={dim} {format:?} in {storage:?} q={qi}"),
                    );
                }
            }
        }
    }
}

#[test]
fn topk_large_split_f16_exclusions() {
    let ctx = ctx();
    let mut rng = Rng::new(51);
    let (n, dim) = (100_003, 1024);
    let mut db = rng.vec(n * dim, 1.0);
    normalise(&mut db, dim);
    let mut q = rng.vec(2 * dim, 1.0);
    normalise(&mut q, dim);
    // make query 0 equal to row 77 and exclude it: the self-match must not be returned
    q[..dim].copy_from_slice(&db[77 * dim..78 * dim]);
    let storage = ctx.policy.weight_storage;
    for (format, chunk) in [(WeightFormat::F32, u64::MAX), (WeightFormat::F32, 40 << 20), (WeightFormat::F16, 16 << 20)]
    {
        let m = Matrix::upload_split(ctx, &db, n, dim, format, storage, chunk).unwrap();
        let stored = if format == WeightFormat::F16 { round_f16(&db) } else { db.clone() };
        let hits = topk(ctx, &m, &q, 4, &[vec![77], vec![]]).unwrap();
        for (qi, h) in hits.iter().enumerate() {
            let idx: Vec<usize> = h.iter().map(|x| x.index).collect();
            let excl = if qi == 0 { vec![77] } else { vec![] };
            check(
                (&stored, dim),
                &q[qi * dim..(qi + 1) * dim],
                4,
                &idx,
                &excl,
                1e-6,
                &format!("topk 100k {format:?} chunks={} q={qi}", m.chunks.len()),
            );
        }
    }
}

#[test]
fn topk_ties_prefer_lower_index() {
    let ctx = ctx();
    let dim = 4;
    // rows 3, 10, 500 are identical and best; duplicates of the runner-up at 1 and 700
    let mut db = vec![0.0f32; 1000 * dim];
    for i in 0..1000 {
        db[i * dim + (i % 3) + 1] = 1.0;
    }
    for i in [3, 10, 500] {
        db[i * dim..(i + 1) * dim].copy_from_slice(&[1.0, 0.0, 0.0, 0.0]);
    }
    for i in [1, 700] {
        db[i * dim..(i + 1) * dim].copy_from_slice(&[0.6, 0.8, 0.0, 0.0]);
    }
    let m = Matrix::upload_split(ctx, &db, 1000, dim, WeightFormat::F32, ctx.policy.weight_storage, 100 * 16).unwrap();
    let hits = topk(ctx, &m, &[1.0, 0.0, 0.0, 0.0], 5, &[]).unwrap();
    let idx: Vec<usize> = hits[0].iter().map(|h| h.index).collect();
    assert_eq!(idx, vec![3, 10, 500, 1, 700]);
    assert!(topk(ctx, &m, &[1.0, 0.0, 0.0, 0.0], 0, &[]).is_err());
    assert!(topk(ctx, &m, &[1.0, 0.0, 0.0], 1, &[]).is_err());
}
