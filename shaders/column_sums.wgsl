// Column sums over the rows of a dense [rows, width] block: out[c] = sum_r a[r, c], or with
// `has_b` the sum of products sum_r a[r, c] * b[r, c]. Bias gradients (sum of the output
// gradient over the batch) and LayerNorm weight gradients (sum of dy * x_hat) are these.
// One invocation per column sums the rows in order (deterministic).
struct Params {
    rows: u32,
    width: u32,
    has_b: u32,
    _pad0: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> a: array<f32>;
@group(0) @binding(2) var<storage, read> b: array<f32>;
@group(0) @binding(3) var<storage, read_write> out: array<f32>;

@compute @workgroup_size(64, 1, 1)
fn column_sums(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let col = gid.x + gid.y * nwg.x * 64u;
    if (col >= p.width) {
        return;
    }
    var s = 0.0;
    if (p.has_b != 0u) {
        for (var r = 0u; r < p.rows; r++) {
            s += a[r * p.width + col] * b[r * p.width + col];
        }
    } else {
        for (var r = 0u; r < p.rows; r++) {
            s += a[r * p.width + col];
        }
    }
    out[col] = s;
}
