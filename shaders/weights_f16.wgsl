// Weight loader for f16 storage packed two per u32 (`unpack2x16float`, core WGSL, so no
// SHADER_F16 feature is needed). A row of K values occupies `stride` = ceil(K / 2) words;
// the value at k lives in word k / 2, low half for even k.
@group(0) @binding(1) var<storage, read> w: array<u32>;

fn w1(row: u32, stride: u32, k: u32) -> f32 {
    let pair = unpack2x16float(w[row * stride + k / 2u]);
    return select(pair.x, pair.y, (k & 1u) == 1u);
}

// Four consecutive values starting at an even k (k + 3 must be inside the row).
fn w4(row: u32, stride: u32, k: u32) -> vec4<f32> {
    let i = row * stride + k / 2u;
    return vec4<f32>(unpack2x16float(w[i]), unpack2x16float(w[i + 1u]));
}
