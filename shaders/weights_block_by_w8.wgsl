// `w_block_dot` for loaders without blocks of their own (f32, f16): the dot product of values
// k .. k + 31 of a row (k a multiple of 32) with `a`, 8 groups of 4 in the same order, through
// four `w8`. Composed after such a loader (`WEIGHT_VARIANTS` and `MATMUL_WEIGHT_VARIANTS` in
// src/gpu/shaders.rs).
fn w_block_dot(row: u32, stride: u32, k: u32, a: array<vec4<f32>, 8>) -> f32 {
    var sum = 0.0;
    for (var g = 0u; g < 4u; g++) {
        let v = w8(row, stride, k + 8u * g);
        sum += dot(a[2u * g], v[0]) + dot(a[2u * g + 1u], v[1]);
    }
    return sum;
}
