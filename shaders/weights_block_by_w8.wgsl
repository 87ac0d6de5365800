// `w_block` for loaders without blocks of their own (f32, f16): values k .. k + 31 of a row
// (k a multiple of 32) as 8 groups of 4 through four `w8`. Composed after such a loader
// (`WEIGHT_VARIANTS` and `MATMUL_WEIGHT_VARIANTS` in src/gpu/shaders.rs).
fn w_block(row: u32, stride: u32, k: u32) -> array<vec4<f32>, 8> {
    var out: array<vec4<f32>, 8>;
    for (var g = 0u; g < 4u; g++) {
        let v = w8(row, stride, k + 8u * g);
        out[2u * g] = v[0];
        out[2u * g + 1u] = v[1];
    }
    return out;
}
