//! Plain multi-threaded Rust baselines doing the same work as the GPU kernels.

pub fn threads() -> usize {
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
}

/// Splits `out` into contiguous chunks of whole rows of `row_len`, one per thread.
fn par_rows(out: &mut [f32], row_len: usize, f: impl Fn(usize, &mut [f32]) + Sync) {
    let rows = out.len() / row_len;
    let per = rows.div_ceil(threads()).max(1);
    std::thread::scope(|s| {
        for (c, chunk) in out.chunks_mut(per * row_len).enumerate() {
            let f = &f;
            s.spawn(move || {
                for (r, row) in chunk.chunks_mut(row_len).enumerate() {
                    f(c * per + r, row);
                }
            });
        }
    });
}

/// y [m, n] = x [m, k] w [n, k]^T, threads over output columns for m = 1, rows otherwise.
pub fn linear(x: &[f32], w: &[f32], m: usize, n: usize, k: usize) -> Vec<f32> {
    let dot = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(p, q)| p * q).sum::<f32>();
    let mut y = vec![0.0f32; m * n];
    if m == 1 {
        par_rows(&mut y, 1, |j, out| out[0] = dot(x, &w[j * k..(j + 1) * k]));
    } else {
        par_rows(&mut y, n, |i, row| {
            for (j, v) in row.iter_mut().enumerate() {
                *v = dot(&x[i * k..(i + 1) * k], &w[j * k..(j + 1) * k]);
            }
        });
    }
    y
}

fn par_map(a: &[f32], b: &[f32], f: impl Fn(f32, f32) -> f32 + Sync) -> Vec<f32> {
    let mut out = vec![0.0f32; a.len()];
    par_rows(&mut out, 4096, |r, row| {
        for (i, v) in row.iter_mut().enumerate() {
            *v = f(a[r * 4096 + i], b[r * 4096 + i]);
        }
    });
    out
}

pub fn add(a: &[f32], b: &[f32]) -> Vec<f32> {
    par_map(a, b, |x, y| x + y)
}

pub fn silu_mul(a: &[f32], b: &[f32]) -> Vec<f32> {
    par_map(a, b, |g, u| g / (1.0 + (-g).exp()) * u)
}

pub fn rms_norm(a: &[f32], width: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; a.len()];
    par_rows(&mut out, width, |r, row| {
        let x = &a[r * width..(r + 1) * width];
        let inv = 1.0 / (x.iter().map(|v| v * v).sum::<f32>() / width as f32 + 1e-5).sqrt();
        for (o, v) in row.iter_mut().zip(x) {
            *o = v * inv;
        }
    });
    out
}

pub fn normalised(mut v: Vec<f32>, dim: usize) -> Vec<f32> {
    for row in v.chunks_mut(dim) {
        let n = row.iter().map(|x| x * x).sum::<f32>().sqrt().max(1e-12);
        row.iter_mut().for_each(|x| *x /= n);
    }
    v
}

/// Brute-force top-k per query over all rows, threads over row ranges, then a merge.
pub fn topk(db: &[f32], queries: &[f32], dim: usize, k: usize) -> Vec<Vec<(usize, f32)>> {
    let n = db.len() / dim;
    let per = n.div_ceil(threads());
    queries
        .chunks(dim)
        .map(|q| {
            let parts: Vec<Vec<(usize, f32)>> = std::thread::scope(|s| {
                let handles: Vec<_> = (0..threads())
                    .map(|t| {
                        s.spawn(move || {
                            let mut best: Vec<(usize, f32)> = Vec::new();
                            for i in t * per..((t + 1) * per).min(n) {
                                let sc: f32 = db[i * dim..(i + 1) * dim].iter().zip(q).map(|(a, b)| a * b).sum();
                                if best.len() < k || sc > best[k - 1].1 {
                                    best.push((i, sc));
                                    best.sort_by(|a, b| b.1.partial_cmp(&a.1).unwrap().then(a.0.cmp(&b.0)));
                                    best.truncate(k);
                                }
                            }
                            best
                        })
                    })
                    .collect();
                handles.into_iter().map(|h| h.join().unwrap()).collect()
            });
            let mut all: Vec<(usize, f32)> = parts.into_iter().flatten().collect();
            all.sort_by(|a, b| b.1.partial_cmp(&a.1).unwrap().then(a.0.cmp(&b.0)));
            all.truncate(k);
            all
        })
        .collect()
}
