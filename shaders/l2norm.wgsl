// Row-wise L2 normalisation (PyTorch F.normalize(x, p=2, dim=-1, eps)) and its gradient.
// x, dy, out: dense [rows, width]; one workgroup of 64 invocations per row.
struct Params {
    rows: u32,
    width: u32,
    eps: f32,
    _pad0: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> dy: array<f32>;
@group(0) @binding(3) var<storage, read_write> out: array<f32>;

fn row_norm(tid: u32, base: u32) -> f32 {
    var ss = 0.0;
    for (var c = tid; c < p.width; c += 64u) {
        let v = x[base + c];
        ss += v * v;
    }
    return sqrt(reduce_sum(tid, ss));
}

// out = x / max(||x||, eps)
@compute @workgroup_size(64, 1, 1)
fn l2_normalize(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) tid: u32) {
    let row = wg.x + wg.y * nwg.x;
    if (row >= p.rows) {
        return;
    }
    let base = row * p.width;
    let inv = 1.0 / max(row_norm(tid, base), p.eps);
    for (var c = tid; c < p.width; c += 64u) {
        out[base + c] = x[base + c] * inv;
    }
}

// Gradient with respect to x of y = x / max(||x||, eps), given dy:
// ||x|| > eps: dx = (dy - u (u . dy)) / ||x|| with u = x / ||x||; else dx = dy / eps
// (the clamp passes no gradient to the norm).
@compute @workgroup_size(64, 1, 1)
fn l2_normalize_backward(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) tid: u32) {
    let row = wg.x + wg.y * nwg.x;
    if (row >= p.rows) {
        return;
    }
    let base = row * p.width;
    let norm = row_norm(tid, base);
    var d = 0.0;
    for (var c = tid; c < p.width; c += 64u) {
        d += x[base + c] * dy[base + c];
    }
    let x_dot_dy = reduce_sum(tid, d);
    for (var c = tid; c < p.width; c += 64u) {
        if (norm > p.eps) {
            let inv = 1.0 / norm;
            out[base + c] = (dy[base + c] - x[base + c] * (x_dot_dy * inv * inv)) * inv;
        } else {
            out[base + c] = dy[base + c] / p.eps;
        }
    }
}
