// The operands of Y = X W^T + b (PyTorch Linear), shared by matmul.wgsl and matvec.wgsl:
// X [M, K] f32 row-major (element i through `x_at` of the X source composed after this
// file: x_storage.wgsl, or x_uniform.wgsl for the matrix-vector kernels), W [N, K] (in any weight format, see weights_*.wgsl, composed in
// front), b [N], Y [M, N] f32. `y_offset` / `bias_offset` let one dispatch cover a
// row-chunk of a split weight (its output columns start at y_offset) or write straight into
// a KV-cache slot; with `accumulate` the result is added to Y (a residual add fused into the
// store).
struct Params {
    m: u32,
    n: u32,
    k: u32,
    has_bias: u32,
    x_stride: u32,
    w_stride: u32,
    y_stride: u32,
    y_offset: u32,
    bias_offset: u32,
    x_offset: u32,
    accumulate: u32,
    _pad0: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(3) var<storage, read> bias: array<f32>;
@group(0) @binding(4) var<storage, read_write> y: array<f32>;

fn x4(row: u32, k: u32) -> vec4<f32> {
    let i = p.x_offset + row * p.x_stride + k;
    return vec4<f32>(x_at(i), x_at(i + 1u), x_at(i + 2u), x_at(i + 3u));
}

fn x1(row: u32, k: u32) -> f32 {
    return x_at(p.x_offset + row * p.x_stride + k);
}

fn store(row: u32, col: u32, acc: f32) {
    if (row < p.m && col < p.n) {
        var v = acc;
        if (p.has_bias != 0u) {
            v = v + bias[p.bias_offset + col];
        }
        let i = p.y_offset + row * p.y_stride + col;
        if (p.accumulate != 0u) {
            v = y[i] + v;
        }
        y[i] = v;
    }
}

