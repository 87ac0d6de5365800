// Row-wise normalisations and softmax; one workgroup of 64 invocations per row
// (reductions from reduce.wgsl, composed in front).
// x [rows, width] at x_offset with row stride `stride`; out is dense [rows, width].
struct Params {
    rows: u32,
    width: u32,
    stride: u32,
    x_offset: u32,
    eps: f32,
    // softmax: multiply inputs by this before exponentiating (1 / temperature).
    scale: f32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> gamma: array<f32>;
@group(0) @binding(3) var<storage, read> beta: array<f32>;
@group(0) @binding(4) var<storage, read_write> out: array<f32>;

fn row_of(wg: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return wg.x + wg.y * nwg.x;
}

// LLaMA RMSNorm (HF LlamaRMSNorm): x * rsqrt(mean(x^2) + eps) * gamma, in f32.
@compute @workgroup_size(64, 1, 1)
fn rms_norm(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) tid: u32) {
    let row = row_of(wg, nwg);
    if (row >= p.rows) {
        return;
    }
    let base = p.x_offset + row * p.stride;
    var ss = 0.0;
    for (var c = tid; c < p.width; c += 64u) {
        let v = x[base + c];
        ss += v * v;
    }
    let inv = inverseSqrt(reduce_sum(tid, ss) / f32(p.width) + p.eps);
    for (var c = tid; c < p.width; c += 64u) {
        out[row * p.width + c] = x[base + c] * inv * gamma[c];
    }
}

// LayerNorm (PyTorch nn.LayerNorm): two-pass mean and biased variance, then affine.
@compute @workgroup_size(64, 1, 1)
fn layer_norm(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) tid: u32) {
    let row = row_of(wg, nwg);
    if (row >= p.rows) {
        return;
    }
    let base = p.x_offset + row * p.stride;
    var s = 0.0;
    for (var c = tid; c < p.width; c += 64u) {
        s += x[base + c];
    }
    let mean = reduce_sum(tid, s) / f32(p.width);
    var sq = 0.0;
    for (var c = tid; c < p.width; c += 64u) {
        let d = x[base + c] - mean;
        sq += d * d;
    }
    let inv = inverseSqrt(reduce_sum(tid, sq) / f32(p.width) + p.eps);
    for (var c = tid; c < p.width; c += 64u) {
        out[row * p.width + c] = (x[base + c] - mean) * inv * gamma[c] + beta[c];
    }
}

// Numerically stable softmax of scale * x along each row.
@compute @workgroup_size(64, 1, 1)
fn softmax(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>, @builtin(local_invocation_index) tid: u32) {
    let row = row_of(wg, nwg);
    if (row >= p.rows) {
        return;
    }
    let base = p.x_offset + row * p.stride;
    var m = -3.0e38;
    for (var c = tid; c < p.width; c += 64u) {
        m = max(m, x[base + c] * p.scale);
    }
    let row_max = reduce_max(tid, m);
    var s = 0.0;
    for (var c = tid; c < p.width; c += 64u) {
        s += exp(x[base + c] * p.scale - row_max);
    }
    let inv = 1.0 / reduce_sum(tid, s);
    for (var c = tid; c < p.width; c += 64u) {
        out[row * p.width + c] = exp(x[base + c] * p.scale - row_max) * inv;
    }
}
