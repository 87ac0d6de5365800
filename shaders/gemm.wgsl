// General matrix product with strided operands, for backpropagation:
// C [M, N] = A [M, K] B [K, N], element A(i, t) at a_offset + i * a_row + t * a_col and
// B(t, j) at b_offset + t * b_row + j * b_col, so a transposed operand is a stride swap:
// dX = dY W (W [N, K] not transposed) and dW = dY^T X both run here. C is written at
// c_offset + i * c_stride + j. Register-blocked: 8x8 invocations, each a 4x4 block of C,
// no workgroup memory (the variant that is fastest on lavapipe, docs/lavapipe.md).
struct Params {
    m: u32,
    n: u32,
    k: u32,
    a_offset: u32,
    a_row: u32,
    a_col: u32,
    b_offset: u32,
    b_row: u32,
    b_col: u32,
    c_offset: u32,
    c_stride: u32,
    _pad0: u32,
}

@group(0) @binding(0) var<uniform> p: Params;
@group(0) @binding(1) var<storage, read> a: array<f32>;
@group(0) @binding(2) var<storage, read> b: array<f32>;
@group(0) @binding(3) var<storage, read_write> c: array<f32>;

@compute @workgroup_size(8, 8, 1)
fn gemm_register(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let row0 = (wg.y * 8u + lid.y) * 4u;
    let col0 = (wg.x * 8u + lid.x) * 4u;
    if (row0 >= p.m || col0 >= p.n) {
        return;
    }
    // Rows/cols past the edge read a clamped (valid) row or column and are not stored.
    var ra: array<u32, 4>;
    var cb: array<u32, 4>;
    for (var i = 0u; i < 4u; i++) {
        ra[i] = p.a_offset + min(row0 + i, p.m - 1u) * p.a_row;
        cb[i] = p.b_offset + min(col0 + i, p.n - 1u) * p.b_col;
    }
    var acc: array<vec4<f32>, 4>;
    for (var t = 0u; t < p.k; t++) {
        let at = t * p.a_col;
        let bt = t * p.b_row;
        let bv = vec4<f32>(b[cb[0] + bt], b[cb[1] + bt], b[cb[2] + bt], b[cb[3] + bt]);
        for (var i = 0u; i < 4u; i++) {
            acc[i] += a[ra[i] + at] * bv;
        }
    }
    for (var i = 0u; i < 4u; i++) {
        for (var j = 0u; j < 4u; j++) {
            if (row0 + i < p.m && col0 + j < p.n) {
                c[p.c_offset + (row0 + i) * p.c_stride + col0 + j] = acc[i][j];
            }
        }
    }
}
