// Weight loader for f32 storage: rows of `stride` f32 values, read as words from the word
// source composed in front (words_buffer.wgsl or words_texture.wgsl). Composed in front of
// a kernel that reads weights through w1 / w4 / w8 / w_block_dot (`WEIGHT_VARIANTS` in
// src/gpu/shaders.rs; such a kernel declares the binding `w` at slot 1, which the word
// source binds).

fn w1(row: u32, stride: u32, k: u32) -> f32 {
    return bitcast<f32>(w_word(row * stride + k));
}

// Four consecutive values starting at k, a multiple of 4 (k + 3 must be inside the row).
fn w4(row: u32, stride: u32, k: u32) -> vec4<f32> {
    return bitcast<vec4<f32>>(w_words4(row * stride + k));
}

// Eight consecutive values starting at k, a multiple of 8 (k + 7 must be inside the row).
fn w8(row: u32, stride: u32, k: u32) -> array<vec4<f32>, 2> {
    let i = row * stride + k;
    return array<vec4<f32>, 2>(bitcast<vec4<f32>>(w_words4(i)), bitcast<vec4<f32>>(w_words4(i + 4u)));
}
