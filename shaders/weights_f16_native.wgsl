// Weight loader for f16 storage read as f16 (WGSL `enable f16;`, composed first by the
// variant: the device needs SHADER_F16). The bytes are weights_f16.wgsl's: each 4-byte
// element holds two values, low half first (value k of a row in element k / 2, component
// k % 2), so a row of K values is `stride` = ceil(K / 2) elements and results are the same
// bit for bit as through `unpack2x16float`.
@group(0) @binding(1) var<storage, read> w: array<vec2<f16>>;

fn w1(row: u32, stride: u32, k: u32) -> f32 {
    return f32(w[row * stride + k / 2u][k & 1u]);
}

// Four consecutive values starting at an even k (k + 3 must be inside the row).
fn w4(row: u32, stride: u32, k: u32) -> vec4<f32> {
    let i = row * stride + k / 2u;
    return vec4<f32>(vec2<f32>(w[i]), vec2<f32>(w[i + 1u]));
}

// Eight consecutive values starting at k, a multiple of 8 (k + 7 must be inside the row).
fn w8(row: u32, stride: u32, k: u32) -> array<vec4<f32>, 2> {
    let i = row * stride + k / 2u;
    return array<vec4<f32>, 2>(
        vec4<f32>(vec2<f32>(w[i]), vec2<f32>(w[i + 1u])),
        vec4<f32>(vec2<f32>(w[i + 2u]), vec2<f32>(w[i + 3u])),
    );
}
